"""Experiments: a noisy record through the project's estimators, beside its limits.

:class:`ForcedExperiment` (open-loop, mode-matched forced mode) and :class:`FreeExperiment`
(free oscillation, rate and angle modes) define a record and the theoretical limits of its
estimates (:mod:`vibrogyro_ros.core.limits`); :func:`run_forced` and :func:`run_free`
simulate it (:func:`~vibrogyro_ros.core.noise.record.simulate_record`) and return the
estimator's outputs.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from vibrogyro_ros.core.estimators import (
    Estimates,
    ForcedEstimatorConfig,
    ForcedOscillationEstimator,
    FreeEstimatorConfig,
    FreeOscillationEstimator,
)
from vibrogyro_ros.core.gaussian import NoiseWorker
from vibrogyro_ros.core.limits import (
    forced_crb_arw,
    free_angle_crb,
    free_rate_crb,
    thermal_arw,
    thermal_correlation_time,
)
from vibrogyro_ros.core.noise.common import check_generator
from vibrogyro_ros.core.noise.models import NoiseConfig
from vibrogyro_ros.core.noise.record import measure, simulate_record
from vibrogyro_ros.core.noise.stationary import (
    forced_steady_state,
    steady_amplitudes,
    thermal_state,
)
from vibrogyro_ros.core.params import Drive, ResonatorParams, check_int
from vibrogyro_ros.core.params import check_finite as _finite
from vibrogyro_ros.core.params import check_nonneg as _nonneg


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
    check_generator(rng)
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
    check_generator(rng)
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
