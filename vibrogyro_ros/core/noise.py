"""Measurement, drive and temperature error sources of the simulated gyroscope (issue 5).

The thermomechanical (Brownian) force noise lives in the propagator itself
(:class:`vibrogyro_ros.core.params.ThermalNoise`, exact discrete covariance over each step).
This module adds everything that acts *outside* the resonator dynamics, each a frozen,
validated, keyword-only dataclass that is off by default, plus pure functions that take an
injected :class:`numpy.random.Generator` (no hidden seeds, no global state):

:class:`PickoffNoise`
    White measurement noise on the four pick-offs x, y, ẋ, ẏ, given as a noise *density*
    (m/√Hz, m/s/√Hz). Convention (the same as the IEEE 952 angle-random-walk coefficient and
    as the ROS/Gazebo/Kalibr IMU noise densities): the density ``n`` is the square root of
    the **two-sided** white PSD, so a sample taken every ``dt`` (sample rate ``fs = 1/dt``,
    the noise band-limited to the Nyquist band by the ideal anti-alias filter) has
    ``σ = n √fs = n / √dt``, and the average of ``M`` samples has variance ``n² / (M dt)``.
    (With a one-sided density ``n₁`` the same noise is ``n = n₁ / √2``.)
:class:`Quantizer`
    The ADC of the measured state: mid-tread rounding to a step (LSB) and saturation at a
    full-scale value, per channel kind (positions, velocities).
:class:`DriveNoise`
    Amplitude and phase noise of the drive ``F/m = f (1 + α) sin(ω t + p + β)``. To first
    order this is the force noise ``f α sin(ωt + p) + f β cos(ωt + p)``: a white α (β)
    modulates the drive carrier, so its force PSD sits at ±ω around the carrier, in phase
    (in quadrature) with the drive. α and β are held over ``hold`` samples (a zero-order
    hold: white up to ``1/(2·hold·dt)``, same two-sided density; ``hold = 1`` is every
    sample) and reach the propagator as per-sample drive errors
    ``g = (1 + α) e^{iβ} − 1`` (:meth:`Propagator.step`), exact over each step.
:class:`TemperatureModel`
    The paper (section 5) names temperature as the main accuracy driver but gives no model.
    Here ``ωn(T) = ωn(T0) (1 + a_ω (T − T0))`` (every stiffness term scales by the square,
    so the relative frequency split is kept) and ``ε(T) = ε(T0) (1 + a_ε (T − T0))`` (every
    damping term scaled): documented linear coefficients, :meth:`TemperatureModel.params_at`.
    Typical silicon values: a_ω ≈ −30 ppm/K (Young's-modulus TCE ≈ −60 ppm/K; Hopcroft,
    Nix & Kenny, "What is the Young's modulus of silicon?", JMEMS 19(2) 2010), and a damping
    coefficient of the order of +1e-3/K for gas/anchor damping (Q falling with T).

:class:`NoiseConfig` groups them with the thermal source, :func:`simulate_record` runs a
noisy record (true and measured state), and :func:`bench` measures the throughput with all
sources on against the noise-free simulator.
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field, fields, replace
from functools import lru_cache

import numpy as np
import scipy.linalg
from numpy.typing import ArrayLike, NDArray

from vibrogyro_ros.core.estimators import (
    Estimates,
    ForcedEstimatorConfig,
    ForcedOscillationEstimator,
    FreeEstimatorConfig,
    FreeOscillationEstimator,
)
from vibrogyro_ros.core.gaussian import (
    STREAM_CHUNK,
    NoiseWorker,
    NormalSource,
    NormalStream,
    check_source,
    draw_normal,
    standard_normal,
)
from vibrogyro_ros.core.limits import (
    forced_crb_arw,
    free_angle_crb,
    free_rate_crb,
    thermal_arw,
    thermal_correlation_time,
)
from vibrogyro_ros.core.params import Drive, ResonatorParams, ThermalNoise, check_int, check_state
from vibrogyro_ros.core.params import check_finite as _finite
from vibrogyro_ros.core.params import check_nonneg as _nonneg
from vibrogyro_ros.core.propagator import Propagator, unit_turn

FloatArray = NDArray[np.float64]

__all__ = [
    "DriveNoise",
    "ForcedExperiment",
    "FreeExperiment",
    "NoiseConfig",
    "NoiseStreams",
    "NoisyRecord",
    "PickoffNoise",
    "Quantizer",
    "TemperatureModel",
    "add_pickoff_noise",
    "bench",
    "drive_gains",
    "drive_perturbations",
    "forced_steady_state",
    "measure",
    "noise_worker",
    "quantize",
    "run_forced",
    "run_free",
    "simulate_record",
    "steady_amplitudes",
    "thermal_covariance",
    "thermal_state",
]


def _positive_or_inf(name: str, value: float) -> float:
    v = float(value)
    if math.isnan(v) or v <= 0.0:
        raise ValueError(f"{name}: must be > 0 (inf = no saturation), got {value!r}")
    return v


def _check_generator(rng: object) -> np.random.Generator:
    if not isinstance(rng, np.random.Generator):
        raise ValueError(f"rng: must be a numpy.random.Generator, got {type(rng).__name__}")
    return rng


def _check_dt(dt: float) -> float:
    v = _finite("dt", dt)
    if v <= 0.0:
        raise ValueError(f"dt: must be > 0, got {dt!r}")
    return v


def _as_states(state: ArrayLike) -> FloatArray:
    s = np.asarray(state, dtype=np.float64)
    if s.ndim != 2 or s.shape[1] != 4:
        raise ValueError(f"state: must have shape (N, 4) (x, y, vx, vy), got {s.shape}")
    return s


# --- pick-off noise ---------------------------------------------------------------------


@dataclass(frozen=True, kw_only=True)
class PickoffNoise:
    """White pick-off (measurement) noise on the case-frame state, as two-sided densities.

    Parameters
    ----------
    position_density
        Density on x and y (m/√Hz; model units/√Hz); 0 = off.
    velocity_density
        Density on ẋ and ẏ (m/s/√Hz); 0 = off.
    y_position_density, y_velocity_density
        Optional different densities for the y channels (``None``: same as x).
    """

    position_density: float = 0.0
    velocity_density: float = 0.0
    y_position_density: float | None = None
    y_velocity_density: float | None = None

    def __post_init__(self) -> None:
        _nonneg("position_density", self.position_density)
        _nonneg("velocity_density", self.velocity_density)
        if self.y_position_density is not None:
            _nonneg("y_position_density", self.y_position_density)
        if self.y_velocity_density is not None:
            _nonneg("y_velocity_density", self.y_velocity_density)

    @property
    def densities(self) -> FloatArray:
        """Densities of (x, y, ẋ, ẏ), shape (4,)."""
        py = self.position_density if self.y_position_density is None else self.y_position_density
        vy = self.velocity_density if self.y_velocity_density is None else self.y_velocity_density
        return np.array([self.position_density, py, self.velocity_density, vy])

    @property
    def is_zero(self) -> bool:
        """True when every channel is noise-free."""
        # Asked per block by the stream core: plain comparisons, no array (the densities
        # are validated >= 0, and a y density of None is the x one).
        return (
            self.position_density == 0.0
            and self.velocity_density == 0.0
            and not self.y_position_density
            and not self.y_velocity_density
        )

    def sigmas(self, *, dt: float) -> FloatArray:
        """Per-sample standard deviations ``n √fs = n / √dt`` of (x, y, ẋ, ẏ), shape (4,)."""
        return self.densities / math.sqrt(_check_dt(dt))


def _scale_columns(a: FloatArray, factors: tuple[float, ...]) -> None:
    """``a *= factors`` for a C-contiguous (N, 4) ``a``, as one flat pass.

    Broadcasting a (4,) row over (N, 4) runs numpy's inner loop four elements at a time
    (about 6 ns a row here); the flat product with the factors tiled costs 1 ns a row.
    """
    if a.flags.c_contiguous and a.shape[0] > 1:
        flat = a.reshape(-1)
        np.multiply(flat, _tiled(factors, a.shape[0]), out=flat)
    else:
        a *= np.array(factors)


@lru_cache(maxsize=16)
def _tiled(factors: tuple[float, ...], rows: int) -> FloatArray:
    out = np.tile(np.array(factors), rows)
    out.setflags(write=False)
    return out


def add_pickoff_noise(
    state: ArrayLike,
    noise: PickoffNoise,
    *,
    dt: float,
    rng: NormalSource,
    out: FloatArray | None = None,
) -> FloatArray:
    """Measured state: ``state`` (N, 4) plus white pick-off noise of the given densities.

    Only the noisy channels draw random numbers (a channel at density 0 is copied exactly).
    ``out`` (C-contiguous (N, 4) float64, not ``state``) receives the result. A stream
    whose draws carry a scale already (``pair_scale``) must carry these densities' σ
    (x like y, ẋ like ẏ); its draws are then used as they are.
    """
    s = _as_states(state)
    check_source(rng)
    sig = noise.sigmas(dt=dt)
    cols = [j for j in range(4) if sig[j] > 0.0]
    if out is not None and (out.shape != s.shape or not out.flags.c_contiguous):
        raise ValueError(f"out: must be a C-contiguous array of shape {s.shape}")
    if isinstance(rng, NormalStream) and rng.pair_scale is not None and not _folds(rng, sig):
        raise ValueError(
            f"rng: a stream scaled by {rng.pair_scale} cannot give pick-off noise of σ "
            f"{tuple(float(f) for f in sig)}"
        )
    if len(cols) == 4 and s.shape[0]:
        # All four channels: one draw, scaled, plus the state (no scatter copy).
        res = _scaled_draws(rng, s.shape, sig, out=out)
        if out is not None and res is not out:
            return np.add(res, s, out=out)
        res += s
        return res
    res = np.array(s, dtype=np.float64, copy=True) if out is None else out
    if out is not None:
        res[:] = s
    if cols and s.shape[0]:
        g = draw_normal(rng, (s.shape[0], len(cols)))
        g *= sig[cols]
        res[:, cols] += g
    return res


def _scaled_draws(
    rng: NormalSource,
    shape: tuple[int, ...],
    sig: FloatArray,
    *,
    out: FloatArray | None = None,
) -> FloatArray:
    """N(0, sig²) draws (N, 4), ``sig`` per column, in ``out`` or (a stream's) its own array.

    With x, y (ẋ, ẏ) alike the scale rides in the Box–Muller radius (the pairs are (x, y)
    and (ẋ, ẏ)) instead of a pass of its own: drawn so from a Generator, or already so in
    a stream made with that ``pair_scale``.
    """
    if isinstance(rng, np.random.Generator) and sig[0] == sig[1] and sig[2] == sig[3]:
        return standard_normal(rng, shape, out=out, pair_scale=(float(sig[0]), float(sig[2])))
    if isinstance(rng, NormalStream) and rng.pair_scale is not None:
        return rng.normal(shape)  # (σ checked by the caller)
    factors = tuple(float(f) for f in sig)
    if out is not None and isinstance(rng, NormalStream) and shape[0] > 1:
        # A stream hands out a view of its chunk: scaled straight into ``out``, one pass
        # fewer than a copy then a product in place.
        g = rng.normal(shape)
        np.multiply(g.reshape(-1), _tiled(factors, shape[0]), out=out.reshape(-1))
        return out
    res = draw_normal(rng, shape, out=out)
    _scale_columns(res, factors)
    return res


def _folds(stream: NormalStream, sig: FloatArray) -> bool:
    """Whether ``stream``'s draws carry the pick-off σ ``sig`` (all four, pairs alike)."""
    return bool(
        np.all(sig > 0.0)
        and sig[0] == sig[1]
        and sig[2] == sig[3]
        and stream.pair_scale == (float(sig[0]), float(sig[2]))
    )


# --- ADC quantization ------------------------------------------------------------------------


@dataclass(frozen=True, kw_only=True)
class Quantizer:
    """ADC of the measured state: mid-tread rounding to ``lsb`` and saturation at ±full scale.

    Parameters
    ----------
    position_lsb, velocity_lsb
        Quantization step of x, y (m) and of ẋ, ẏ (m/s); 0 = not quantized. A step ``q``
        adds (for a busy signal) a uniform error of variance ``q²/12`` (Widrow).
    position_full_scale, velocity_full_scale
        Saturation levels (the ADC clips to ±full scale); ``inf`` = none.
    """

    position_lsb: float = 0.0
    velocity_lsb: float = 0.0
    position_full_scale: float = math.inf
    velocity_full_scale: float = math.inf

    def __post_init__(self) -> None:
        _nonneg("position_lsb", self.position_lsb)
        _nonneg("velocity_lsb", self.velocity_lsb)
        _positive_or_inf("position_full_scale", self.position_full_scale)
        _positive_or_inf("velocity_full_scale", self.velocity_full_scale)
        for kind in ("position", "velocity"):
            lsb = getattr(self, f"{kind}_lsb")
            fs = getattr(self, f"{kind}_full_scale")
            if lsb > 0.0 and lsb > fs:
                raise ValueError(f"{kind}_lsb: larger than {kind}_full_scale ({lsb!r} > {fs!r})")

    @property
    def is_identity(self) -> bool:
        """True when the ADC neither rounds nor clips."""
        return (
            self.position_lsb == 0.0
            and self.velocity_lsb == 0.0
            and math.isinf(self.position_full_scale)
            and math.isinf(self.velocity_full_scale)
        )


def quantize(state: ArrayLike, adc: Quantizer, *, in_place: bool = False) -> FloatArray:
    """The ADC output for an analog state (N, 4): rounded to the LSB, clipped to full scale.

    With ``in_place`` a float64 array argument is overwritten (no copy).
    """
    s = _as_states(state)
    out = s if in_place and s.flags.writeable else np.array(s, dtype=np.float64, copy=True)
    pos, vel = adc.position_lsb, adc.velocity_lsb
    if pos > 0.0 and vel > 0.0 and out.flags.c_contiguous:
        # Both groups rounded: three contiguous passes with per-column factors (column
        # slices of an (N, 4) array are strided and cost 3× as much).
        _scale_columns(out, (1.0 / pos, 1.0 / pos, 1.0 / vel, 1.0 / vel))
        np.rint(out, out=out)
        _scale_columns(out, (pos, pos, vel, vel))
    else:
        for cols, lsb in ((slice(0, 2), pos), (slice(2, 4), vel)):
            if lsb > 0.0:
                v = out[:, cols]
                np.rint(v / lsb, out=v)
                v *= lsb
    pfs, vfs = adc.position_full_scale, adc.velocity_full_scale
    if math.isfinite(pfs) or math.isfinite(vfs):
        limit = np.array([pfs, pfs, vfs, vfs])
        np.clip(out, -limit, limit, out=out)
    return out


# --- drive amplitude / phase noise ------------------------------------------------------------


@dataclass(frozen=True, kw_only=True)
class DriveNoise:
    """Relative amplitude and phase noise of the drive, as two-sided white densities.

    ``F/m = f (1 + α(t)) sin(ω t + p + β(t))`` with α (1/√Hz) and β (rad/√Hz) white,
    held over ``hold`` samples (zero-order hold: per-hold σ = density / √(hold·dt)).

    Parameters
    ----------
    amplitude_density
        Density of α (1/√Hz); 0 = off.
    phase_density
        Density of β (rad/√Hz); 0 = off.
    hold
        Samples per hold interval (≥ 1); the noise is white up to ``1/(2·hold·dt)`` Hz.
    """

    amplitude_density: float = 0.0
    phase_density: float = 0.0
    hold: int = 256

    def __post_init__(self) -> None:
        _nonneg("amplitude_density", self.amplitude_density)
        _nonneg("phase_density", self.phase_density)
        if isinstance(self.hold, bool) or not isinstance(self.hold, int) or self.hold < 1:
            raise ValueError(f"hold: must be an integer >= 1, got {self.hold!r}")

    @property
    def is_zero(self) -> bool:
        """True when the drive is noise-free."""
        return self.amplitude_density == 0.0 and self.phase_density == 0.0


def drive_perturbations(
    noise: DriveNoise, *, n_holds: int, dt: float, rng: np.random.Generator
) -> tuple[FloatArray, FloatArray]:
    """Held relative amplitude errors α and phase errors β (rad), each of shape (n_holds,)."""
    _check_generator(rng)
    if n_holds < 0:
        raise ValueError(f"n_holds: must be >= 0, got {n_holds!r}")
    scale = 1.0 / math.sqrt(noise.hold * _check_dt(dt))
    alpha = np.zeros(n_holds)
    beta = np.zeros(n_holds)
    if noise.is_zero or n_holds == 0:
        return alpha, beta
    # One Box–Muller pair per hold (α from one branch, β from the other): every hold takes
    # exactly one random word, so the values do not depend on how many holds a call draws.
    pair = standard_normal(rng, (n_holds, 2))
    if noise.amplitude_density > 0.0:
        alpha = noise.amplitude_density * scale * pair[:, 0]
    if noise.phase_density > 0.0:
        beta = noise.phase_density * scale * pair[:, 1]
    return alpha, beta


def drive_gains(alpha: FloatArray, beta: FloatArray) -> NDArray[np.complex128]:
    """``g = (1 + α) e^{iβ} − 1``: the drive errors as :meth:`Propagator.step` takes them."""
    g: NDArray[np.complex128] = np.conj(unit_turn(beta))
    g *= 1.0 + alpha
    g -= 1.0
    return g


# --- temperature -----------------------------------------------------------------------------


@dataclass(frozen=True, kw_only=True)
class TemperatureModel:
    """Linear temperature dependence of the natural frequency and of the damping.

    Parameters
    ----------
    reference_temperature
        T0 (K) at which the nominal :class:`ResonatorParams` hold.
    omega_n_coefficient
        a_ω (1/K): ``ωn(T) = ωn(T0) (1 + a_ω (T − T0))``; silicon ≈ −30e-6.
    eps_coefficient
        a_ε (1/K): ``ε(T) = ε(T0) (1 + a_ε (T − T0))``.
    """

    reference_temperature: float = 300.0
    omega_n_coefficient: float = 0.0
    eps_coefficient: float = 0.0

    def __post_init__(self) -> None:
        t0 = _finite("reference_temperature", self.reference_temperature)
        if t0 <= 0.0:
            raise ValueError(f"reference_temperature: must be > 0 K, got {t0!r}")
        _finite("omega_n_coefficient", self.omega_n_coefficient)
        _finite("eps_coefficient", self.eps_coefficient)

    def factors(self, temperature: float) -> tuple[float, float]:
        """(ωn(T)/ωn(T0), ε(T)/ε(T0)); both must stay positive."""
        t = _finite("temperature", temperature)
        if t <= 0.0:
            raise ValueError(f"temperature: must be > 0 K, got {temperature!r}")
        d = t - self.reference_temperature
        fw = 1.0 + self.omega_n_coefficient * d
        fe = 1.0 + self.eps_coefficient * d
        if fw <= 0.0:
            raise ValueError(f"temperature: {t!r} K drives ωn to <= 0 with this coefficient")
        if fe < 0.0:
            raise ValueError(f"temperature: {t!r} K drives the damping below 0")
        return fw, fe

    def params_at(self, params: ResonatorParams, *, temperature: float) -> ResonatorParams:
        """The resonator at ``temperature``: stiffness × (ωn ratio)², damping × ε ratio."""
        fw, fe = self.factors(temperature)
        k = fw * fw
        return replace(
            params,
            k_xx=params.k_xx * k,
            k_yy=params.k_yy * k,
            k_xy=params.k_xy * k,
            c_xx=params.c_xx * fe,
            c_yy=params.c_yy * fe,
            c_xy=params.c_xy * fe,
        )


# --- stationary starts (no settling transient) ---------------------------------------------


def _case_matrices(params: ResonatorParams, omega_z: float) -> tuple[FloatArray, FloatArray]:
    """Stiffness and damping-plus-gyroscopic matrices of eq. (1) at constant Ωz (Ω̇z = 0)."""
    p = params
    # below the lowest natural frequency and finite, as for every simulated rate
    w = float(p.check_rate(float(omega_z)))
    cross = p.k_xy + p.omega_x * p.omega_y
    k = np.array([[p.k_xx - p.omega_y**2 - w * w, cross], [cross, p.k_yy - p.omega_x**2 - w * w]])
    g = np.array([[p.c_xx, p.c_xy - 2.0 * w], [p.c_xy + 2.0 * w, p.c_yy]])
    return k, g


def steady_amplitudes(
    params: ResonatorParams, *, drive: Drive, omega_z: float
) -> tuple[complex, complex]:
    """Complex amplitudes (X, Y) of the periodic steady state ``x = Re(X e^{iωt})``, ...

    Constant Ωz, no W: ``(K − ω² I + iω G) Z = F`` (eq. (1), G the damping plus gyroscopic
    matrix). With the forced mode's y drive, Y includes the Coriolis back-reaction of x:
    at resonance ``|Y| = A / (1 + (2Ωz/ε)²)`` for the drive that gives A at rest.
    """
    if params.accel_x != 0.0 or params.accel_y != 0.0:
        raise ValueError("params: W must be zero for a periodic steady state")
    k, g = _case_matrices(params, omega_z)
    w = drive.omega
    m = k.astype(np.complex128) - w * w * np.eye(2) + 1j * w * g
    # a sin(ωt + p) = Re(−i a e^{ip} e^{iωt})
    f = np.array(
        [
            -1j * drive.amp_x * np.exp(1j * drive.phase_x),
            -1j * drive.amp_y * np.exp(1j * drive.phase_y),
        ]
    )
    z = np.linalg.solve(m, f)
    return complex(z[0]), complex(z[1])


def forced_steady_state(
    params: ResonatorParams, *, drive: Drive, omega_z: float, t: float = 0.0
) -> FloatArray:
    """The exact periodic steady state ``(x, y, ẋ, ẏ)`` at time ``t`` under ``drive``.

    From :func:`steady_amplitudes` (with ω = ωn and isotropic damping this is (4) with the
    drive-axis back-reaction included). Starting a forced record there removes the
    settling transient ``(1 + εt/2) e^{−εt/2}`` of the estimator's docstring.
    """
    zx, zy = steady_amplitudes(params, drive=drive, omega_z=omega_z)
    w = drive.omega
    rot = complex(math.cos(w * float(t)), math.sin(w * float(t)))
    pos = (zx * rot, zy * rot)
    vel = (1j * w * pos[0], 1j * w * pos[1])
    return np.array([pos[0].real, pos[1].real, vel[0].real, vel[1].real])


def thermal_covariance(
    params: ResonatorParams, *, omega_z: float, thermal: ThermalNoise
) -> FloatArray:
    """Stationary covariance (4×4) of the thermal motion about the deterministic motion.

    Solves the Lyapunov equation ``A P + P Aᵀ + B D Bᵀ = 0`` of the case-frame system at
    constant Ωz, with the two-sided force density ``D = 2 k_B T C / m`` (FDT). At Ωz = 0
    and isotropic damping it is equipartition: ``⟨x²⟩ = k_B T/(m ωn²)``, ``⟨ẋ²⟩ = k_B T/m``.
    """
    if params.c_xx <= 0.0 or params.c_yy <= 0.0:
        raise ValueError("params: a thermal covariance needs damping on both axes (c > 0)")
    k, g = _case_matrices(params, omega_z)
    a = np.zeros((4, 4))
    a[0, 2] = a[1, 3] = 1.0
    a[2:, :2] = -k
    a[2:, 2:] = -g
    damping = np.array([[params.c_xx, params.c_xy], [params.c_xy, params.c_yy]])
    q = np.zeros((4, 4))
    q[2:, 2:] = thermal.two_sided_density(1.0) * damping
    p = scipy.linalg.solve_continuous_lyapunov(a, -q)
    return np.asarray(0.5 * (p + p.T), dtype=np.float64)


def thermal_state(
    params: ResonatorParams,
    *,
    omega_z: float,
    thermal: ThermalNoise,
    rng: np.random.Generator,
) -> FloatArray:
    """A random thermal displacement (4,) drawn from :func:`thermal_covariance`.

    Added to a deterministic start (e.g. :func:`forced_steady_state`), it makes a record
    stationary from its first sample.
    """
    _check_generator(rng)
    cov = thermal_covariance(params, omega_z=omega_z, thermal=thermal)
    vals, vecs = np.linalg.eigh(cov)
    root = vecs * np.sqrt(np.maximum(vals, 0.0))
    return np.asarray(root @ rng.standard_normal(4), dtype=np.float64)


# --- a noisy record ---------------------------------------------------------------------------


@dataclass(frozen=True, kw_only=True)
class NoiseConfig:
    """Every error source of a simulated record (all off by default).

    Parameters
    ----------
    thermal
        Thermomechanical force noise at ``temperature`` for ``mass`` (in the propagator).
    temperature
        Device temperature (K): sets the thermal noise and, through ``temperature_model``,
        ωn and ε.
    mass
        Proof mass (kg), > 0; only the thermal noise needs it.
    pickoff, adc, drive
        Pick-off noise, ADC, drive amplitude/phase noise.
    temperature_model
        Linear ωn(T), ε(T).
    temperature_ramp
        dT/dt (K/s): the temperature input ``T(t) = temperature + temperature_ramp · t``;
        ωn, ε and k_B T follow it, updated every ``temperature_hold`` samples (a chain of
        propagators, as for the drive noise; with drive noise on, every drive hold).
    temperature_hold
        Samples per temperature update.
    """

    thermal: bool = False
    temperature: float = 300.0
    mass: float = 1e-9
    pickoff: PickoffNoise = field(default_factory=PickoffNoise)
    adc: Quantizer = field(default_factory=Quantizer)
    drive: DriveNoise = field(default_factory=DriveNoise)
    temperature_model: TemperatureModel = field(default_factory=TemperatureModel)
    temperature_ramp: float = 0.0
    temperature_hold: int = 4096

    def __post_init__(self) -> None:
        _finite("temperature_ramp", self.temperature_ramp)
        if (
            isinstance(self.temperature_hold, bool)
            or not isinstance(self.temperature_hold, int)
            or self.temperature_hold < 1
        ):
            raise ValueError(
                f"temperature_hold: must be an integer >= 1, got {self.temperature_hold!r}"
            )
        t = _finite("temperature", self.temperature)
        if t <= 0.0:
            raise ValueError(f"temperature: must be > 0 K, got {self.temperature!r}")
        m = _finite("mass", self.mass)
        if m <= 0.0:
            raise ValueError(f"mass: must be > 0 kg, got {self.mass!r}")
        for name, kind in (
            ("pickoff", PickoffNoise),
            ("adc", Quantizer),
            ("drive", DriveNoise),
            ("temperature_model", TemperatureModel),
        ):
            if not isinstance(getattr(self, name), kind):
                raise ValueError(f"{name}: must be a {kind.__name__}")

    @property
    def thermal_noise(self) -> ThermalNoise | None:
        """The propagator's thermal source, or ``None`` when off."""
        return ThermalNoise(temperature=self.temperature, mass=self.mass) if self.thermal else None

    def temperature_at(self, t: float) -> float:
        """Device temperature (K) at time ``t`` (s): ``temperature + temperature_ramp · t``."""
        temp = self.temperature + self.temperature_ramp * float(t)
        if not temp > 0.0:
            raise ValueError(f"temperature_ramp: the temperature reaches {temp!r} K at t = {t!r} s")
        return temp

    def params_at_temperature(self, params: ResonatorParams) -> ResonatorParams:
        """``params`` moved to :attr:`temperature` by :attr:`temperature_model`."""
        return self.temperature_model.params_at(params, temperature=self.temperature)

    def describe(self) -> dict[str, object]:
        """Flat JSON-able description (for reports and recordings)."""
        out: dict[str, object] = {
            "thermal": self.thermal,
            "temperature": self.temperature,
            "mass": self.mass,
            "temperature_ramp": self.temperature_ramp,
            "temperature_hold": self.temperature_hold,
        }
        for name in ("pickoff", "adc", "drive", "temperature_model"):
            obj = getattr(self, name)
            out[name] = {f.name: getattr(obj, f.name) for f in fields(obj)}
        return out


@dataclass(frozen=True, kw_only=True)
class NoisyRecord:
    """A simulated record: the true motion and what the pick-offs and ADC deliver.

    Attributes
    ----------
    t
        Sample times (s), (N,).
    state
        True case-frame state (N, 4) (with thermal motion, without measurement errors).
    measured
        Measured state (N, 4): ``quantize(state + pick-off noise)``.
    force
        Drive force per unit mass actually applied (N, 2) (with drive noise).
    omega_z, phi
        True rate and angle (N,).
    params
        The resonator actually simulated (at the record's temperature).
    """

    t: FloatArray
    state: FloatArray
    measured: FloatArray
    force: FloatArray
    omega_z: FloatArray
    phi: FloatArray
    params: ResonatorParams


@dataclass(frozen=True, kw_only=True)
class NoiseStreams:
    """The random streams of one simulated run: thermal force, pick-offs, drive errors.

    Three independent children of one ``SeedSequence`` (numpy's way to split one seed into
    streams that do not overlap), so no source's draws depend on how many another took:
    switching a source on or off, or changing a block size, leaves the others' noise as it
    was (a paired comparison of one thermal realization with and without pick-off noise).
    The thermal and pick-off normals come from :class:`NormalStream` buffers (drawn on
    ``worker`` ahead of use when one is given; the same values either way); the drive
    errors, one pair per hold interval, straight from their Generator.
    """

    thermal: NormalStream
    pickoff: NormalStream
    drive: np.random.Generator

    @classmethod
    def from_seed(
        cls,
        seed: int | Sequence[int],
        *,
        chunk: int = STREAM_CHUNK,
        worker: NoiseWorker | None = None,
        thermal_total: int | None = None,
        pickoff_total: int | None = None,
        pickoff_scale: tuple[float, float] | None = None,
    ) -> NoiseStreams:
        """The streams of ``SeedSequence(seed)``'s three children.

        ``worker`` draws both normal streams' chunks ahead; ``thermal_total``,
        ``pickoff_total``: the draws each will be asked for, where known; ``pickoff_scale``
        (σ of x and y, σ of ẋ and ẏ) makes the pick-off draws N(0, σ²) for rows of four
        (:class:`NormalStream`'s ``pair_scale``).
        """
        thermal, pickoff, drive = (
            np.random.default_rng(child) for child in np.random.SeedSequence(seed).spawn(3)
        )
        return cls(
            thermal=NormalStream(thermal, chunk=chunk, worker=worker, total=thermal_total),
            pickoff=NormalStream(
                pickoff, chunk=chunk, worker=worker, total=pickoff_total, pair_scale=pickoff_scale
            ),
            drive=drive,
        )


@contextmanager
def noise_worker(enabled: bool | None = None) -> Iterator[NoiseWorker | None]:
    """A :class:`NoiseWorker` for a record's draws, shut down on exit.

    ``enabled=None`` takes one where this process may run on two or more CPUs (on one it
    would only add thread switches); ``False`` gives ``None``, drawing in the caller's
    thread. The draws are the same values either way. On exit, draws not yet started are
    cancelled (their Generators belong to streams that end with the caller's run).
    """
    if enabled is None:
        enabled = available_cpus() >= 2
    if not enabled:
        yield None
        return
    pool = NoiseWorker()
    try:
        yield pool
    finally:
        pool.shutdown()


def available_cpus() -> int:
    """CPUs this process may run on (its affinity mask where the OS has one)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not on Linux
        return os.cpu_count() or 1


#: Rows per piece in :func:`measure` (64 k draws, 512 kB: resident in L2).
_MEASURE_ROWS = 1 << 14


def measure(
    state: ArrayLike,
    noise: NoiseConfig,
    *,
    dt: float,
    rng: NormalSource,
) -> FloatArray:
    """What the instrument reads for a true state (N, 4): pick-off noise, then the ADC."""
    s = _as_states(state)
    if noise.pickoff.is_zero:
        return quantize(s, noise.adc) if not noise.adc.is_identity else np.array(s, copy=True)
    out = np.empty(s.shape)
    # In row pieces that stay in cache; the draws do not depend on the split (even sizes).
    for lo in range(0, s.shape[0], _MEASURE_ROWS):
        piece = out[lo : lo + _MEASURE_ROWS]
        add_pickoff_noise(s[lo : lo + _MEASURE_ROWS], noise.pickoff, dt=dt, rng=rng, out=piece)
        if not noise.adc.is_identity:
            quantize(piece, noise.adc, in_place=True)
    return out


def simulate_record(
    params: ResonatorParams,
    *,
    dt: float,
    omega_z: ArrayLike,
    state0: ArrayLike,
    noise: NoiseConfig,
    rng: np.random.Generator,
    drive: Drive | None = None,
    omega_z0: float | None = None,
    block: int = 1 << 18,
    worker: NoiseWorker | None = None,
) -> NoisyRecord:
    """Simulate ``len(omega_z)`` samples after ``state0`` with every configured error source.

    Parameters
    ----------
    params
        Nominal resonator at the temperature model's reference temperature.
    dt
        Sample step (s).
    omega_z
        Ωz at the samples ``t = (k+1) dt``, k = 0..N−1 (rad/s).
    state0
        Initial case-frame state at t = 0 (true, not measured).
    noise
        The error sources.
    rng
        Seeds the run's random streams (:class:`NoiseStreams`, from four words of it, the
        same four whatever the sources): thermal noise, pick-offs and drive errors each
        draw from their own stream.
    drive
        Nominal drive (``None``: free oscillation).
    omega_z0
        Ωz at t = 0 (default: the first sample, so a constant profile stays constant).
    block
        Samples per propagator step (a multiple of the drive hold when drive noise is on).
    worker
        A :class:`NoiseWorker` (:func:`noise_worker`) that draws the thermal and pick-off
        normals a block ahead while this thread integrates, adds the pick-offs and applies
        the ADC: the same record, sooner on a second core. Nothing of the record is left on
        it when this returns or raises.
    """
    _check_generator(rng)
    step = _check_dt(dt)
    w = np.asarray(omega_z, dtype=np.float64).reshape(-1)
    n = int(w.shape[0])
    if block < 1:
        raise ValueError(f"block: must be >= 1, got {block!r}")
    p = noise.params_at_temperature(params)
    w0 = (float(w[0]) if n else 0.0) if omega_z0 is None else float(omega_z0)
    noisy_drive = drive is not None and not drive.is_zero and not noise.drive.is_zero
    ramp = noise.temperature_ramp != 0.0
    # Blocks start on a drive hold and on a temperature hold, so both stay on the global
    # sample grid whatever the block size.
    unit = math.lcm(noise.drive.hold if noisy_drive else 1, noise.temperature_hold if ramp else 1)
    per = max(1, block // unit) * unit
    # The first block is an eighth of the others (on the unit), whatever the sources, so
    # that the partition, and with it every rounding, is the same with a source on or off:
    # with a worker, this thread then waits for the first block's draws alone.
    first_block = max(unit, per // 8 // unit * unit)
    thermal_on = noise.thermal_noise is not None and (p.c_xx > 0.0 or p.c_yy > 0.0)
    sig = noise.pickoff.sigmas(dt=step)
    noisy_channels = int(np.count_nonzero(sig > 0.0))
    # All four pick-offs, x like y and ẋ like ẏ (the usual case): their σ rides in the
    # Box–Muller radius (on the worker, if any), and a block's reading here is one sum and
    # the ADC. Otherwise measure() scales the draws here.
    folded = noisy_channels == 4 and sig[0] == sig[1] and sig[2] == sig[3]
    # A block's requests are whole chunks (views, no copies), and each stream draws what
    # it will be asked for, no more.
    streams = NoiseStreams.from_seed(
        rng.bit_generator.random_raw(4).tolist(),
        chunk=4 * per,
        worker=worker,
        thermal_total=4 * n if thermal_on else 0,
        pickoff_total=noisy_channels * n,
        pickoff_scale=(float(sig[0]), float(sig[2])) if folded else None,
    )
    prop = Propagator(
        p,
        dt=step,
        state0=check_state(state0),
        omega_z0=w0,
        drive=drive,
        thermal=noise.thermal_noise,
        rng=streams.thermal,
    )
    # The worker begins at once on the first block's draws, in the order they are needed.
    first_draws = 4 * min(first_block, max(n, 1))
    if thermal_on:
        streams.thermal.start(first=first_draws)
    if folded:
        streams.pickoff.start(first=first_draws)
    parts_t, parts_s, parts_f, parts_w, parts_p = [], [], [], [], []
    parts_m: list[FloatArray] = []
    k = 0
    try:
        while k < n:
            kk = min(per if k else first_block, n - k)
            held = None
            hold = noise.drive.hold
            if noisy_drive:
                # Drive errors: one draw per hold, held over its samples (hold = 1: white
                # up to Nyquist), applied as an input of the linear system. The block
                # starts on a hold.
                n_h = -(-kk // hold)
                alpha, beta = drive_perturbations(
                    noise.drive, n_holds=n_h, dt=step, rng=streams.drive
                )
                held = drive_gains(alpha, beta)
            if not ramp:
                blocks = [prop.step(w[k : k + kk], drive_error=held, drive_error_hold=hold)]
            else:
                thold = noise.temperature_hold
                blocks = []
                for lo in range(k, k + kk, thold):
                    hi = min(lo + thold, k + kk)
                    # The temperature of the segment's middle sets ωn, ε and k_B T.
                    temp = noise.temperature_at(0.5 * (lo + hi + 1) * step)
                    seg_p = noise.temperature_model.params_at(params, temperature=temp)
                    seg_th = noise.thermal_noise
                    if seg_th is not None:
                        seg_th = ThermalNoise(temperature=temp, mass=noise.mass)
                    # A new propagator per segment continues the previous one exactly
                    # (state, time, Ωz, φ); only the resonator's parameters change.
                    prop = Propagator(
                        seg_p,
                        dt=step,
                        state0=prop.state,
                        t0=prop.t,
                        omega_z0=prop.omega_z,
                        phi0=prop.phi,
                        drive=drive,
                        thermal=seg_th,
                        rng=streams.thermal,
                    )
                    # A segment need not start on a drive hold: its holds, and the offset
                    # into the first (the block starts on one).
                    first_hold, offset = divmod(lo - k, hold)
                    seg_gain = None if held is None else held[first_hold : (hi - k - 1) // hold + 1]
                    blocks.append(
                        prop.step(
                            w[lo:hi],
                            drive_error=seg_gain,
                            drive_error_hold=hold,
                            drive_error_offset=offset,
                        )
                    )
            for blk in blocks:
                parts_t.append(blk.t)
                parts_s.append(blk.state)
                parts_m.append(measure(blk.state, noise, dt=step, rng=streams.pickoff))
                parts_f.append(blk.force)
                parts_w.append(blk.omega_z)
                parts_p.append(blk.phi)
            k += kk
    finally:
        # On an error (a bad rate sample, say) nothing of this record stays on the worker.
        streams.thermal.close()
        streams.pickoff.close()
    if n:
        t = np.concatenate(parts_t)
        state = np.concatenate(parts_s)
        measured = np.concatenate(parts_m)
        force = np.concatenate(parts_f)
        wz = np.concatenate(parts_w)
        phi = np.concatenate(parts_p)
    else:
        t, state, measured = np.empty(0), np.empty((0, 4)), np.empty((0, 4))
        force, wz, phi = np.empty((0, 2)), np.empty(0), np.empty(0)
    return NoisyRecord(
        t=t, state=state, measured=measured, force=force, omega_z=wz, phi=phi, params=p
    )


# --- experiments: a record through an estimator, beside its limits -----------------------


@dataclass(frozen=True, kw_only=True)
class ForcedExperiment:
    """An open-loop, mode-matched forced-mode record (eqs. (3)–(5)) at constant Ωz.

    y is driven at the nominal ωn with ``f = A ε ωn`` so that its displacement amplitude is
    A at resonance; the estimator is configured with the *nominal* parameters (an
    uncompensated instrument: a temperature offset shows up as an error, section 5).

    Parameters
    ----------
    params
        Nominal isotropic resonator (ε > 0), at the temperature model's reference.
    amplitude
        Drive-axis displacement amplitude A (m) at rest (Ωz = 0); the limits use the actual
        amplitude :attr:`y_amplitude` at ``rate``.
    rate
        Constant Ωz (rad/s); keep ``|Ωz| ≪ ε/2`` for the small-rate limits.
    samples_per_period
        Samples per resonance period (≥ 8).
    periods
        Record length in resonance periods.
    decimation
        Samples per estimator output (default: one period).
    stationary
        Start on the exact steady state plus a thermal-equilibrium draw (when thermal
        noise is on), so no settling transient and no noise build-up is in the record.
    """

    params: ResonatorParams
    amplitude: float
    rate: float
    samples_per_period: int = 8
    periods: int = 20000
    decimation: int | None = None
    stationary: bool = True

    def __post_init__(self) -> None:
        if not isinstance(self.params, ResonatorParams):
            raise ValueError("params: must be a ResonatorParams")
        if not (self.params.is_isotropic_stiffness and self.params.c_xx > 0.0):
            raise ValueError("params: the forced experiment needs k_xx = k_yy, k_xy = 0, ε > 0")
        a = _finite("amplitude", self.amplitude)
        if a <= 0.0:
            raise ValueError(f"amplitude: must be > 0, got {self.amplitude!r}")
        _finite("rate", self.rate)
        check_int("samples_per_period", self.samples_per_period, 8)
        check_int("periods", self.periods, 4)
        if self.decimation is not None:
            check_int("decimation", self.decimation, self.samples_per_period)

    @property
    def omega(self) -> float:
        """Drive frequency = nominal ωn (rad/s)."""
        return self.params.omega_n

    @property
    def eps(self) -> float:
        """Nominal damping ε (1/s)."""
        return 0.5 * (self.params.c_xx + self.params.c_yy)

    @property
    def quality(self) -> float:
        """Q = ωn/ε."""
        return self.omega / self.eps

    @property
    def dt(self) -> float:
        """Sample step (s)."""
        return 2.0 * math.pi / self.omega / self.samples_per_period

    @property
    def n_samples(self) -> int:
        """Samples in the record."""
        return self.periods * self.samples_per_period

    @property
    def output_step(self) -> int:
        """Samples per estimator output."""
        return self.samples_per_period if self.decimation is None else self.decimation

    @property
    def drive(self) -> Drive:
        """The y drive ``f sin ωt`` with ``f = A ε ω``."""
        return Drive.forced_y(omega=self.omega, f=self.amplitude * self.eps * self.omega)

    @property
    def y_amplitude(self) -> float:
        """Actual drive-axis amplitude |Y| at ``rate`` (the A of the limits), nominal device.

        ``amplitude`` is the amplitude at rest; the Coriolis back-reaction lowers it by
        ``1/(1 + (2Ωz/ε)²)`` (:func:`steady_amplitudes`).
        """
        return abs(steady_amplitudes(self.params, drive=self.drive, omega_z=self.rate)[1])

    def limits(self, noise: NoiseConfig) -> dict[str, float]:
        """Theoretical ARW (rad/√s) of each configured source and their root sum square.

        ``thermal_arw`` (module docstring of :mod:`~vibrogyro_ros.core.limits`), ``crb_arw``
        of the x/y pick-offs (ADC rounding counted as white noise of variance LSB²/12 per
        sample), ``correlation_time`` 2/ε of the thermal part, ``total_arw``.
        """
        out: dict[str, float] = {"thermal_arw": 0.0, "crb_arw": 0.0}
        amp = self.y_amplitude
        out["y_amplitude"] = amp
        if noise.thermal:
            out["thermal_arw"] = thermal_arw(
                temperature=noise.temperature,
                mass=noise.mass,
                amplitude=amp,
                omega=self.omega,
                quality=self.quality,
            )
        dens = noise.pickoff.densities
        q2 = noise.adc.position_lsb**2 * self.dt / 12.0  # white-equivalent density²
        nx = math.sqrt(dens[0] ** 2 + q2)
        ny = math.sqrt(dens[1] ** 2 + q2)
        if nx > 0.0 or ny > 0.0:
            out["crb_arw"] = forced_crb_arw(
                omega_n=self.params.omega_n,
                eps=self.eps,
                amplitude=amp,
                position_density=nx,
                y_position_density=ny,
                rate=self.rate,
            )
        out["total_arw"] = math.hypot(out["thermal_arw"], out["crb_arw"])
        out["correlation_time"] = thermal_correlation_time(eps=self.eps)
        return out


def run_forced(
    exp: ForcedExperiment,
    noise: NoiseConfig,
    rng: np.random.Generator,
    *,
    worker: NoiseWorker | None = None,
) -> Estimates:
    """Simulate ``exp`` with ``noise`` and return the forced estimator's outputs.

    ``worker``: as in :func:`simulate_record` (where the draws are made, not what they are).
    """
    _check_generator(rng)
    p_true = noise.params_at_temperature(exp.params)
    drive = exp.drive
    s0 = np.zeros(4)
    if exp.stationary:
        s0 = forced_steady_state(p_true, drive=drive, omega_z=exp.rate)
        th = noise.thermal_noise
        if th is not None:
            s0 = s0 + thermal_state(p_true, omega_z=exp.rate, thermal=th, rng=rng)
    rec = simulate_record(
        exp.params,
        dt=exp.dt,
        omega_z=np.full(exp.n_samples, exp.rate),
        state0=s0,
        noise=noise,
        rng=rng,
        drive=drive,
        worker=worker,
    )
    cfg = ForcedEstimatorConfig(
        params=exp.params,
        dt=exp.dt,
        decimation=exp.output_step,
        settle_time=0.0 if exp.stationary else None,
    )
    return ForcedOscillationEstimator(cfg).update(rec.t, rec.measured, rec.force)


@dataclass(frozen=True, kw_only=True)
class FreeExperiment:
    """A free-oscillation record (rate and angle modes, eqs. (8), (22)) at constant Ωz.

    The base is still for ``still_periods`` (the estimator averages h0 and θ0 there), then
    turns at ``rate``. The pattern starts with semi-axes a (along x) and b.

    Parameters
    ----------
    params
        The resonator (any suspension; the estimator is given the same parameters).
    a, b
        Initial semi-axes (m), ``a > 0``, ``0 <= b``.
    rate
        Ωz after the still start (rad/s).
    samples_per_period, periods, still_periods
        Sampling and lengths (in periods of ωn).
    decimation, poly_degree
        Estimator interval (default one period) and polynomial degree of Ωz(t) within it.
    angle_average, rate_fusion
        The estimator's angle from every sample of the interval, and its rate combined with
        the pattern's turning (:class:`FreeEstimatorConfig`).
    """

    params: ResonatorParams
    a: float
    b: float = 0.0
    rate: float = 0.0
    samples_per_period: int = 32
    periods: int = 2000
    still_periods: int = 16
    decimation: int | None = None
    poly_degree: int = 0
    angle_average: bool = False
    rate_fusion: bool = False

    def __post_init__(self) -> None:
        if not isinstance(self.params, ResonatorParams):
            raise ValueError("params: must be a ResonatorParams")
        a = _finite("a", self.a)
        if a <= 0.0:
            raise ValueError(f"a: must be > 0, got {self.a!r}")
        _nonneg("b", self.b)
        _finite("rate", self.rate)
        check_int("samples_per_period", self.samples_per_period, 8)
        check_int("periods", self.periods, 4)
        check_int("still_periods", self.still_periods, 1)
        if self.still_periods >= self.periods:
            raise ValueError("still_periods: must be shorter than periods")

    @property
    def dt(self) -> float:
        """Sample step (s)."""
        return 2.0 * math.pi / self.params.omega_max / self.samples_per_period

    @property
    def output_step(self) -> int:
        """Samples per estimator output."""
        return self.samples_per_period if self.decimation is None else self.decimation

    def limits(self, noise: NoiseConfig) -> dict[str, float]:
        """Per-output Cramér–Rao bounds: ``rate_std`` (rad/s) and ``angle_std`` (rad).

        For the window of one output (``output_step`` samples), pick-off noise only (ADC
        rounding counted as white noise). Both the position and the velocity channels must
        be noisy (a noise-free channel would make the bound 0); otherwise both are 0.
        """
        dens = noise.pickoff.densities
        q2p = noise.adc.position_lsb**2 / 12.0
        q2v = noise.adc.velocity_lsb**2 / 12.0
        sp = math.sqrt(dens[0] ** 2 / self.dt + q2p)
        sv = math.sqrt(dens[2] ** 2 / self.dt + q2v)
        if sp == 0.0 or sv == 0.0:
            return {"rate_std": 0.0, "angle_std": 0.0}
        w = self.params.omega_n
        return {
            "rate_std": free_rate_crb(
                omega=w,
                a=self.a,
                b=self.b,
                n_samples=self.output_step,
                dt=self.dt,
                position_sigma=sp,
                velocity_sigma=sv,
                rate=self.rate,
            ),
            "angle_std": free_angle_crb(
                a=self.a,
                b=self.b,
                omega=w,
                n_samples=self.output_step,
                position_sigma=sp,
                velocity_sigma=sv,
            ),
        }


def run_free(
    exp: FreeExperiment,
    noise: NoiseConfig,
    rng: np.random.Generator,
    *,
    worker: NoiseWorker | None = None,
) -> Estimates:
    """Simulate ``exp`` with ``noise`` and return the free estimator's outputs.

    ``worker``: as in :func:`simulate_record`.
    """
    _check_generator(rng)
    n = exp.periods * exp.samples_per_period
    w = np.full(n, exp.rate)
    w[: exp.still_periods * exp.samples_per_period] = 0.0
    s0 = (exp.a, 0.0, 0.0, exp.b * exp.params.omega_n)
    rec = simulate_record(
        exp.params,
        dt=exp.dt,
        omega_z=w,
        state0=s0,
        noise=noise,
        rng=rng,
        omega_z0=0.0,
        worker=worker,
    )
    cfg = FreeEstimatorConfig(
        params=exp.params,  # the instrument's (nominal) knowledge
        dt=exp.dt,
        decimation=exp.output_step,
        poly_degree=exp.poly_degree,
        angle_average=exp.angle_average,
        rate_fusion=exp.rate_fusion,
        start_window=exp.still_periods * exp.samples_per_period - 1,
    )
    # The first sample (t = 0, the initial state) belongs to the record too.
    t = np.concatenate(([0.0], rec.t))
    meas0 = measure(np.asarray([s0], dtype=np.float64), noise, dt=exp.dt, rng=rng)
    m = np.concatenate((meas0, rec.measured))
    f = np.concatenate((np.zeros((1, 2)), rec.force))
    return FreeOscillationEstimator(cfg).update(t, m, f)


# --- benchmark -----------------------------------------------------------------------------


def bench_sources(*, omega_n: float) -> NoiseConfig:
    """Every error source on, as :func:`bench` (and ``pipeline.stream_bench``) run them."""
    return NoiseConfig(
        thermal=True,
        temperature=310.0,
        mass=2e-9,
        pickoff=PickoffNoise(position_density=1e-14, velocity_density=1e-14 * omega_n),
        adc=Quantizer(position_lsb=1e-12, velocity_lsb=1e-12 * omega_n),
        # Held over 16384 samples (Nyquist 10 Hz): white over the resonator's rate
        # bandwidth ε/(4π) ≈ 1 Hz, which is all the drive noise can reach.
        drive=DriveNoise(amplitude_density=1e-6, phase_density=1e-6, hold=16384),
        temperature_model=TemperatureModel(
            reference_temperature=300.0, omega_n_coefficient=-30e-6, eps_coefficient=1e-3
        ),
    )


def bench(
    *,
    n_samples: int = 1_000_000,
    repeats: int = 7,
    omega_n: float = 2.0 * math.pi * 10e3,
    quality: float = 5000.0,
    samples_per_period: int = 32,
    seed: int = 0,
    worker: bool | None = None,
) -> dict[str, float]:
    """Throughput of :func:`simulate_record`, all sources on vs none (medians of repeats).

    Throughput is samples per second of wall-clock time, as a user meets it. ``ratio`` is
    the all-noise throughput over the noise-free one (issue 5 target ≥ 0.5), the normals
    drawn on the second core where there is one (:func:`noise_worker`, ``worker`` as
    there; ``worker_threads`` says which); ``ratio_cpu`` is the same from the process's
    CPU time (both threads counted: the work, not its spread). ``ratio_one_thread`` is the
    CPU-time ratio with every draw in the integrating thread: what one core gives.
    ``ratio_repeat_min`` / ``ratio_repeat_max`` are the lowest and highest of the repeats'
    own ``ratio`` (the machine's phases within one run). ``ratio_drive_hold_1`` draws the
    drive errors every sample; ``ratio_varying_rate`` runs under a varying Ωz
    (``n_samples / 4`` samples), where the noise-free step is dearer.
    ``ratio_normals_only`` bounds ``ratio_one_thread`` from above: the noise-free time plus
    only the time to draw the eight standard normals a sample that run needs;
    ``ratio_without_normals`` is that ratio if the normals cost nothing.

    The forced mode of a 10 kHz device (drive on y, constant Ωz), ``n_samples`` per run.
    """
    if n_samples < 1 or repeats < 1:
        raise ValueError("n_samples: and repeats must be >= 1")
    eps = omega_n / quality
    p = ResonatorParams.isotropic(omega_n=omega_n, eps=eps)
    dt = 2.0 * math.pi / omega_n / samples_per_period
    amp = 1e-6
    drive = Drive.forced_y(omega=omega_n, f=amp * eps * omega_n)
    w = np.full(n_samples, 1.0)
    all_on = bench_sources(omega_n=omega_n)
    # The same with the drive errors drawn every sample (white up to Nyquist): two more
    # draws and a complex exponential per sample.
    per_sample = replace(all_on, drive=replace(all_on.drive, hold=1))
    # A varying rate (0.2 rad/s sine at 2 Hz about 1 rad/s): Magnus steps per sample instead
    # of one exponential per block, the case of a profile that never holds still.
    n_var = max(1, n_samples // 4)
    t_var = np.arange(1, n_var + 1) * dt
    w_var = 1.0 + 0.2 * np.sin(2.0 * math.pi * 2.0 * t_var)
    wall: dict[str, list[float]] = {}
    cpu: dict[str, list[float]] = {}
    # The floor: the eight standard normals a sample that thermal noise (four, the exact
    # rank-4 increment) and pick-offs (four channels) need, drawn and nothing else.
    floor: list[float] = []
    with noise_worker(worker) as pool:
        runs = (
            ("noise_free", NoiseConfig(), w, pool),
            ("all_noise", all_on, w, pool),
            ("all_noise_one_thread", all_on, w, None),
            ("all_noise_drive_hold_1", per_sample, w, pool),
            ("noise_free_varying_rate", NoiseConfig(), w_var, pool),
            ("all_noise_varying_rate", all_on, w_var, pool),
        )
        # Interleaved repeats (A B C A B C ...): a change of machine load between figures
        # then moves all of them alike, and the medians compare like with like. One
        # untimed round first: the first run of a process grows the heap and fills the
        # caches (its noise-free run measured ~1.6x slower), which would flatter its ratio.
        for r in range(-1, repeats):
            # (the warm-up round r = -1 draws from its own seed, seed + repeats)
            run_seed = seed + (r if r >= 0 else repeats)
            rng = np.random.default_rng(run_seed)
            c0 = time.process_time()
            standard_normal(rng, (n_samples, 4))
            standard_normal(rng, (n_samples, 4))
            if r >= 0:
                floor.append(max(time.process_time() - c0, 1e-9) / n_samples)
            for name, cfg, profile, wk in runs:
                t0, c0 = time.perf_counter(), time.process_time()
                simulate_record(
                    p,
                    dt=dt,
                    omega_z=profile,
                    state0=(0.0, -amp, 0.0, 0.0),
                    noise=cfg,
                    rng=np.random.default_rng(run_seed),
                    drive=drive,
                    worker=wk,
                )
                c1, t1 = time.process_time(), time.perf_counter()
                if r >= 0:
                    wall.setdefault(name, []).append(profile.shape[0] / max(t1 - t0, 1e-9))
                    cpu.setdefault(name, []).append(profile.shape[0] / max(c1 - c0, 1e-9))
        threads = 0.0 if pool is None else 1.0
    out: dict[str, float] = {}
    for name, values in wall.items():
        out[f"{name}_samples_per_s"] = float(np.median(values))
        out[f"{name}_samples_per_cpu_s"] = float(np.median(cpu[name]))
    free = out["noise_free_samples_per_s"]
    free_cpu = out["noise_free_samples_per_cpu_s"]
    out["ratio"] = out["all_noise_samples_per_s"] / free
    out["ratio_cpu"] = out["all_noise_samples_per_cpu_s"] / free_cpu
    out["ratio_one_thread"] = out["all_noise_one_thread_samples_per_cpu_s"] / free_cpu
    # The spread: each repeat's own ratio (its two runs seconds apart, so a phase of the
    # machine moves both), lowest and highest.
    paired = [a / f for a, f in zip(wall["all_noise"], wall["noise_free"], strict=True)]
    out["ratio_repeat_min"] = float(min(paired))
    out["ratio_repeat_max"] = float(max(paired))
    out["ratio_drive_hold_1"] = out["all_noise_drive_hold_1_samples_per_s"] / free
    out["ratio_varying_rate"] = (
        out["all_noise_varying_rate_samples_per_s"] / out["noise_free_varying_rate_samples_per_s"]
    )
    # Noise-free time plus the normals' time alone: the one-thread ratio if every other part
    # of the noise cost nothing.
    normals = float(np.median(floor))
    out["normals_cpu_s_per_sample"] = normals
    out["ratio_normals_only"] = (1.0 / free_cpu) / (1.0 / free_cpu + normals)
    # The other way round: the one-thread ratio if the normals cost nothing (its time less
    # the normals' time), the most a faster normal generator could reach on one core.
    one_s = 1.0 / out["all_noise_one_thread_samples_per_cpu_s"]
    out["ratio_without_normals"] = (1.0 / free_cpu) / max(one_s - normals, 1e-12)
    out["target_ratio"] = 0.5
    out["worker_threads"] = threads
    out["available_cpus"] = float(available_cpus())
    out["n_samples"] = float(n_samples)
    out["omega_n"] = omega_n
    out["samples_per_period"] = float(samples_per_period)
    return out
