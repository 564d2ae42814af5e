"""Measurement, drive and temperature error sources of the simulated gyroscope.

The thermomechanical (Brownian) force noise lives in the propagator itself
(:class:`vibrogyro_ros.core.params.ThermalNoise`, exact discrete covariance over each step).
This module holds everything that acts *outside* the resonator dynamics, each a frozen,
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

:class:`NoiseConfig` groups them with the thermal source; :func:`bench_sources` is the
configuration with every source on that the benchmarks run.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields, replace
from functools import lru_cache

import numpy as np
from numpy.typing import ArrayLike, NDArray

from vibrogyro_ros.core.arrays import FloatArray
from vibrogyro_ros.core.gaussian import (
    NormalSource,
    NormalStream,
    check_source,
    draw_normal,
    standard_normal,
)
from vibrogyro_ros.core.noise.common import as_states, check_dt, check_generator, positive_or_inf
from vibrogyro_ros.core.params import ResonatorParams, ThermalNoise
from vibrogyro_ros.core.params import check_finite as _finite
from vibrogyro_ros.core.params import check_nonneg as _nonneg
from vibrogyro_ros.core.propagator import unit_turn

# --- pick-off noise ---------------------------------------------------------------------------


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
        return self.densities / math.sqrt(check_dt(dt))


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
    s = as_states(state)
    check_source(rng)
    sig = noise.sigmas(dt=dt)
    cols = [j for j in range(4) if sig[j] > 0.0]
    if out is not None and (out.shape != s.shape or not out.flags.c_contiguous):
        raise ValueError(f"out: must be a C-contiguous array of shape {s.shape}")
    if (
        isinstance(rng, NormalStream)
        and rng.pair_scale is not None
        and not _carries_sigma(rng, sig)
    ):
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


def _carries_sigma(stream: NormalStream, sig: FloatArray) -> bool:
    """Whether ``stream``'s draws carry the pick-off σ ``sig`` (all four, pairs alike)."""
    return bool(
        np.all(sig > 0.0)
        and sig[0] == sig[1]
        and sig[2] == sig[3]
        and stream.pair_scale == (float(sig[0]), float(sig[2]))
    )


# --- ADC quantization -------------------------------------------------------------------------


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
        positive_or_inf("position_full_scale", self.position_full_scale)
        positive_or_inf("velocity_full_scale", self.velocity_full_scale)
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
    s = as_states(state)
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
    check_generator(rng)
    if n_holds < 0:
        raise ValueError(f"n_holds: must be >= 0, got {n_holds!r}")
    scale = 1.0 / math.sqrt(noise.hold * check_dt(dt))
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


# --- temperature ------------------------------------------------------------------------------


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


# --- every source of a record -----------------------------------------------------------------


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


# --- the benchmarks' sources ------------------------------------------------------------------


def bench_sources(*, omega_n: float) -> NoiseConfig:
    """Every error source on, as the noise and stream benchmarks (`vibrogyro_ros.bench`) run."""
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
