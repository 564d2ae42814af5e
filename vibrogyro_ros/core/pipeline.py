"""Configurations and stream logic of sim_node and estimator_node, free of rclpy.

sim_node is a thin shell around :class:`SimCore`: it feeds received profile knots and clock
ticks in, asks :meth:`SimCore.next_block` for the next integration block whenever one can be
computed, and publishes what comes out. Everything that decides *what* is simulated lives
here, so that it is unit-tested without DDS and the simulation is a pure function of the
parameters and of the accepted profile knots.

Time rules (see the README, "ROS 2 interface"):

* The simulation advances in fixed blocks of ``batch_samples`` samples of ``dt``; a block is
  computed only when Ωz is known over all of it: with ``rate_source="profile"`` the profile
  knots received must cover the block (no extrapolation), and when an external clock is
  followed the block must end at or before the latest clock time.
* The first published sample is the initial state at ``t0``; consecutive batches join with
  no gap (``next.t[0] == last.t[-1] + dt``).
* In ``identify`` mode the run is a sequence of tests (forcing (28) at each of
  ``identify_omegas``), each from the initial state, of a whole number of samples
  (:func:`identify_schedule`); the drive phase restarts at each test start as in the paper.
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from functools import cached_property
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from vibrogyro_ros.contract import MODES
from vibrogyro_ros.core.estimators import (
    Estimates,
    ForcedEstimatorConfig,
    ForcedOscillationEstimator,
    FreeEstimatorConfig,
    FreeOscillationEstimator,
    forced_settling_time,
)
from vibrogyro_ros.core.identification import (
    CandidateSet,
    PaperResult,
    candidates_from_state,
    common_triple,
)
from vibrogyro_ros.core.noise import (
    DriveNoise,
    ForcedExperiment,
    NoiseConfig,
    NoiseStreams,
    PickoffNoise,
    Quantizer,
    TemperatureModel,
    bench_sources,
    drive_gains,
    drive_perturbations,
    measure,
)
from vibrogyro_ros.core.params import (
    MAX_ABS_VALUE,
    Drive,
    ResonatorParams,
    ThermalNoise,
    check_bounded,
    check_field_types,
    check_ranges,
    check_state,
    check_time_steps,
)
from vibrogyro_ros.core.profile import FollowerConfig, ProfileFollower
from vibrogyro_ros.core.propagator import ComplexArray, Propagator

FloatArray = NDArray[np.float64]

#: The range of every numeric parameter of sim_node and estimator_node, checked by
#: SimConfig and EstimatorNodeConfig (so by the nodes' parameter callbacks and by the
#: offline commands that read parameter files and recordings) and declared in the nodes'
#: descriptors from here. Wide enough for every device in the presets and the paper, and
#: narrow enough that the model's squares and products stay finite in float64 (omega_n
#: of 1e200 overflowed in omega_n², eps of 1e308 turned the estimates into NaN).
PARAM_RANGES: dict[str, tuple[float, float]] = {
    "omega_n": (1e-3, 1e7),
    "h": (-1e14, 1e14),
    "k_xy": (-1e14, 1e14),
    "eps": (0.0, 1e7),
    "samples_per_period": (8, 100_000),
    "batch_samples": (2, 1_000_000),
    "initial_state": (-MAX_ABS_VALUE, MAX_ABS_VALUE),
    "omega_z": (-1e7, 1e7),
    "drive_amplitude": (-1e9, 1e9),
    "drive_omega": (0.0, 1e8),
    "drive_phase": (-100.0, 100.0),
    "identify_omegas": (0.0, 1e8),
    "identify_periods": (1.0, 1e6),
    "duration": (0.0, 1e9),
    "temperature": (1e-3, 1e4),
    "mass": (1e-30, 1e6),
    "noise_seed": (0, 2**31 - 1),
    "pickoff_position_density": (0.0, 1e6),
    "pickoff_velocity_density": (0.0, 1e9),
    "adc_position_lsb": (0.0, 1e6),
    "adc_velocity_lsb": (0.0, 1e9),
    "adc_position_full_scale": (0.0, 1e9),
    "adc_velocity_full_scale": (0.0, 1e12),
    "drive_amplitude_noise": (0.0, 1e3),
    "drive_phase_noise": (0.0, 1e3),
    "drive_noise_hold": (1, 100_000_000),
    "reference_temperature": (1e-3, 1e4),
    "temperature_coeff_omega_n": (-1.0, 1.0),
    "temperature_coeff_eps": (-1.0, 1.0),
    "decimation": (1, 10_000_000),
    "omega_z0": (-1e7, 1e7),
    "poly_degree": (0, 4),
}

#: Where sim_node takes Ωz from.
RATE_SOURCES = ("profile", "parameter")


def _full_scale(v: float) -> float:
    # A ROS parameter cannot hold inf: a full scale of 0 means "no saturation".
    return math.inf if float(v) == 0.0 else float(v)


def _renamed(exc: ValueError, names: dict[str, str]) -> ValueError:
    """The noise dataclass's error with its field name replaced by the parameter name."""
    msg = str(exc)
    field_name, sep, rest = msg.partition(":")
    if sep and field_name in names:
        return ValueError(f"{names[field_name]}:{rest}")
    return exc


#: Noise parameters of sim_node, by the field of the core dataclass that validates them.
_PICKOFF_NAMES = {
    "position_density": "pickoff_position_density",
    "velocity_density": "pickoff_velocity_density",
}
_ADC_NAMES = {
    "position_lsb": "adc_position_lsb",
    "velocity_lsb": "adc_velocity_lsb",
    "position_full_scale": "adc_position_full_scale",
    "velocity_full_scale": "adc_velocity_full_scale",
}
_DRIVE_NAMES = {
    "amplitude_density": "drive_amplitude_noise",
    "phase_density": "drive_phase_noise",
    "hold": "drive_noise_hold",
}
_TEMPERATURE_NAMES = {
    "reference_temperature": "reference_temperature",
    "omega_n_coefficient": "temperature_coeff_omega_n",
    "eps_coefficient": "temperature_coeff_eps",
    "temperature": "temperature",
}
#: The error-source parameters (issue 5), all off by default; names as the device presets'.
NOISE_FIELDS = (
    "temperature",
    "mass",
    "thermal_noise",
    "noise_seed",
    "pickoff_position_density",
    "pickoff_velocity_density",
    "adc_position_lsb",
    "adc_velocity_lsb",
    "adc_position_full_scale",
    "adc_velocity_full_scale",
    "drive_amplitude_noise",
    "drive_phase_noise",
    "drive_noise_hold",
    "reference_temperature",
    "temperature_coeff_omega_n",
    "temperature_coeff_eps",
)


@dataclass(frozen=True, kw_only=True)
class IdentifyTest:
    """One identification test: forcing (28) at ``omega`` from ``t_start`` for ``n_samples``."""

    omega: float
    t_start: float
    n_samples: int

    def t_end(self, dt: float) -> float:
        """Time of the test's last sample: its measured, settled state."""
        return self.t_start + self.n_samples * dt


def identify_schedule(
    *, omegas: tuple[float, ...], periods: float, dt: float, t0: float = 0.0
) -> tuple[IdentifyTest, ...]:
    """List the tests of an identification run, each ``periods`` forcing periods (whole samples).

    Shared by sim_node (which switches the forcing) and estimator_node (which measures the
    state at each :meth:`IdentifyTest.t_end`), so both agree sample for sample.
    """
    tests = []
    start = t0
    for w in omegas:
        n = math.ceil(periods * 2.0 * math.pi / w / dt - 1e-9)
        tests.append(IdentifyTest(omega=w, t_start=start, n_samples=n))
        start = start + n * dt
    return tuple(tests)


@dataclass(frozen=True, kw_only=True)
class SimConfig:
    """Everything sim_node simulates, validated (messages start with the parameter name).

    Parameters
    ----------
    mode
        ``rate`` / ``angle`` (free oscillation, eq. (9)), ``forced`` (drive y at
        ``drive_omega``, eqs. (3)-(5)) or ``identify`` (forcing (28), base at rest).
    omega_n, h, k_xy, eps
        Suspension and damping per unit mass as in (38): ``k_xx = ωn² + h``,
        ``k_yy = ωn² − h``, cross stiffness ``k_xy``, isotropic damping ``ε`` (1/s).
    samples_per_period
        Samples per period of the fastest mode: ``dt = 2π / (ωmax · samples_per_period)``.
    batch_samples
        Samples per ``mass_state_batch`` message (integration block).
    initial_state
        ``(x, y, ẋ, ẏ)`` case frame at ``t0 = 0`` (and at each identification test start).
    rate_source, omega_z
        ``profile``: follow ``angular_rate_profile``; ``parameter``: constant ``omega_z``.
    drive_amplitude, drive_omega, drive_phase
        Forced mode: ``Fy/m = f sin(ω t + φ1)`` (``drive_omega = 0`` means ``ωn``).
        Identify mode: the amplitude ``f`` of (28).
    identify_omegas, identify_periods
        Test frequencies (rad/s) and forcing periods per test of the identify mode.
    duration
        Simulated time to stop at (s); 0 runs until stopped.
    temperature, mass, thermal_noise
        Device temperature (K) and proof mass (kg); ``thermal_noise`` switches on the
        thermomechanical force noise of the fluctuation–dissipation theorem in the
        propagator (one-sided PSD ``4 k_B T ε / m`` per axis, exact per step).
    noise_seed
        Seed of the run's random streams, one per source
        (:class:`~vibrogyro_ros.core.noise.NoiseStreams`): the same parameters and seed give
        the same batches whatever DDS does, and whatever the batch size.
    pickoff_position_density, pickoff_velocity_density
        White pick-off noise on x, y and on ẋ, ẏ, two-sided densities (m/√Hz, m/s/√Hz).
    adc_position_lsb, adc_velocity_lsb, adc_position_full_scale, adc_velocity_full_scale
        ADC of the measured state: step (0 = not quantized) and saturation (0 = none).
    drive_amplitude_noise, drive_phase_noise, drive_noise_hold
        Relative amplitude (1/√Hz) and phase (rad/√Hz) noise of the drive (forced and
        identify modes), held over ``drive_noise_hold`` samples: hold interval ``j`` covers
        the steps into samples ``j·hold + 1 … (j+1)·hold`` of the run (:class:`DriveNoise`).
    reference_temperature, temperature_coeff_omega_n, temperature_coeff_eps
        Linear temperature model: the simulated resonator is ``omega_n, eps`` moved from
        ``reference_temperature`` to ``temperature`` (:class:`TemperatureModel`); the time
        grid and every estimator keep the nominal values (an uncompensated instrument).

    All error sources are off by default, and then the simulation is exactly the
    noise-free one (no generator is drawn from).
    """

    mode: str = "rate"
    omega_n: float = 2.0 * math.pi * 100.0
    h: float = 0.0
    k_xy: float = 0.0
    eps: float = 0.0
    samples_per_period: int = 32
    batch_samples: int = 320
    initial_state: tuple[float, float, float, float] = (1e-6, 0.0, 0.0, 0.0)
    rate_source: str = "profile"
    omega_z: float = 0.0
    drive_amplitude: float = 0.0
    drive_omega: float = 0.0
    drive_phase: float = 0.0
    identify_omegas: tuple[float, ...] = (3.0, 4.0)
    identify_periods: float = 30.0
    duration: float = 0.0
    temperature: float = 300.0
    mass: float = 1e-9
    thermal_noise: bool = False
    noise_seed: int = 0
    pickoff_position_density: float = 0.0
    pickoff_velocity_density: float = 0.0
    adc_position_lsb: float = 0.0
    adc_velocity_lsb: float = 0.0
    adc_position_full_scale: float = 0.0
    adc_velocity_full_scale: float = 0.0
    drive_amplitude_noise: float = 0.0
    drive_phase_noise: float = 0.0
    drive_noise_hold: int = 256
    reference_temperature: float = 300.0
    temperature_coeff_omega_n: float = 0.0
    temperature_coeff_eps: float = 0.0

    def __post_init__(self) -> None:
        check_field_types(self)
        check_ranges(self.__dict__, PARAM_RANGES)
        if self.mode not in MODES:
            raise ValueError(f"mode: must be one of {', '.join(MODES)}, got {self.mode!r}")
        if self.rate_source not in RATE_SOURCES:
            raise ValueError(
                f"rate_source: must be one of {', '.join(RATE_SOURCES)}, got {self.rate_source!r}"
            )
        # (types and PARAM_RANGES above settle finiteness, signs and integer bounds)
        check_state(self.initial_state, name="initial_state")
        try:
            params = self.params
        except ValueError as exc:
            raise ValueError(
                f"h: suspension not positive definite with these values ({exc})"
            ) from None
        if self.mode == "forced" and self.eps <= 0.0:
            raise ValueError("eps: forced mode needs damping eps > 0 (eqs. 3-5)")
        if self.mode == "identify":
            if self.eps <= 0.0:
                raise ValueError("eps: identify mode needs eps > 0 (forcing (28))")
            if not self.identify_omegas or not all(
                math.isfinite(w) and w > 0.0 for w in self.identify_omegas
            ):
                raise ValueError("identify_omegas: need positive finite frequencies")
        if abs(self.omega_z) >= params.omega_min:
            raise ValueError(
                f"omega_z: |Ωz| must be below the lowest natural frequency {params.omega_min:.6g}"
            )
        self._check_noise()

    def _check_noise(self) -> None:
        """Validate the error sources through the core's noise dataclasses."""
        noise = self.noise  # each part raises ValueError naming its parameter
        try:
            true = self.true_params
        except ValueError as exc:
            raise _renamed(exc, _TEMPERATURE_NAMES) from None
        if abs(self.omega_z) >= true.omega_min:
            raise ValueError(
                f"temperature: moves the lowest natural frequency to {true.omega_min:.6g}, "
                f"not above |omega_z|"
            )
        if noise.thermal and self.eps <= 0.0:
            raise ValueError("thermal_noise: needs damping eps > 0 (no dissipation, no noise)")

    @cached_property
    def noise(self) -> NoiseConfig:
        """The error sources as the core's :class:`NoiseConfig` (validated)."""
        try:
            pickoff = PickoffNoise(
                position_density=self.pickoff_position_density,
                velocity_density=self.pickoff_velocity_density,
            )
        except ValueError as exc:
            raise _renamed(exc, _PICKOFF_NAMES) from None
        try:
            adc = Quantizer(
                position_lsb=self.adc_position_lsb,
                velocity_lsb=self.adc_velocity_lsb,
                position_full_scale=_full_scale(self.adc_position_full_scale),
                velocity_full_scale=_full_scale(self.adc_velocity_full_scale),
            )
        except ValueError as exc:
            raise _renamed(exc, _ADC_NAMES) from None
        try:
            drive = DriveNoise(
                amplitude_density=self.drive_amplitude_noise,
                phase_density=self.drive_phase_noise,
                hold=int(self.drive_noise_hold),
            )
        except ValueError as exc:
            raise _renamed(exc, _DRIVE_NAMES) from None
        try:
            model = TemperatureModel(
                reference_temperature=self.reference_temperature,
                omega_n_coefficient=self.temperature_coeff_omega_n,
                eps_coefficient=self.temperature_coeff_eps,
            )
        except ValueError as exc:
            raise _renamed(exc, _TEMPERATURE_NAMES) from None
        # NoiseConfig's own messages name temperature / mass, the parameter names already
        return NoiseConfig(
            thermal=self.thermal_noise,
            temperature=self.temperature,
            mass=self.mass,
            pickoff=pickoff,
            adc=adc,
            drive=drive,
            temperature_model=model,
        )

    @property
    def thermal(self) -> ThermalNoise | None:
        """The propagator's thermal force noise, or None when off."""
        return self.noise.thermal_noise

    @property
    def measures(self) -> bool:
        """True when the published state differs from the true one (pick-off noise or ADC)."""
        n = self.noise
        return not (n.pickoff.is_zero and n.adc.is_identity)

    @property
    def drive_noisy(self) -> bool:
        """True when drive noise is configured and the mode has a drive."""
        return self.mode in ("forced", "identify") and not self.noise.drive.is_zero

    @property
    def random(self) -> bool:
        """True when some source draws random numbers (the run then owns a Generator)."""
        n = self.noise
        return n.thermal or not n.pickoff.is_zero or self.drive_noisy

    @cached_property
    def true_params(self) -> ResonatorParams:
        """The resonator actually simulated: :attr:`params` moved to ``temperature``.

        The nominal :attr:`params` itself when the temperature model is neutral, so the
        default path is the noise-free one exactly.
        """
        n = self.noise
        m = n.temperature_model
        if (m.omega_n_coefficient == 0.0 and m.eps_coefficient == 0.0) or (
            n.temperature == m.reference_temperature
        ):
            return self.params
        return n.params_at_temperature(self.params)

    @cached_property
    def params(self) -> ResonatorParams:
        """The resonator of eq. (1)."""
        return ResonatorParams.identification(
            h=self.h, omega_n_sq=self.omega_n**2, k_xy=self.k_xy, eps=self.eps
        )

    @cached_property
    def dt(self) -> float:
        """Sample step (s)."""
        return 2.0 * math.pi / (self.params.omega_max * self.samples_per_period)

    @property
    def free(self) -> bool:
        """True in the free-oscillation modes (no drive)."""
        return self.mode in ("rate", "angle")

    @property
    def follows_profile(self) -> bool:
        """True when Ωz comes from the ``angular_rate_profile`` topic."""
        return self.mode != "identify" and self.rate_source == "profile"

    @property
    def settling_time(self) -> float:
        """Start-up time that error figures leave out (s): the forced estimator's, else 0.

        :func:`~vibrogyro_ros.core.estimators.forced_settling_time`, after which the forced
        estimator no longer flags its outputs UNSETTLED (``vibrogyro run`` and ``analyze``).
        """
        return forced_settling_time(self.params) if self.mode == "forced" else 0.0

    @cached_property
    def tests(self) -> tuple[IdentifyTest, ...]:
        """Identification tests (identify mode; empty otherwise), computed once."""
        return self.schedule()

    def schedule(self) -> tuple[IdentifyTest, ...]:
        """Identification tests (identify mode; empty otherwise)."""
        if self.mode != "identify":
            return ()
        return identify_schedule(
            omegas=self.identify_omegas, periods=self.identify_periods, dt=self.dt
        )

    def forced_experiment(self, *, rate: float | None = None) -> ForcedExperiment | None:
        """The run as a :class:`ForcedExperiment` (whose ``limits`` apply), or None.

        The limits are derived for the open-loop, mode-matched forced mode of an ideal
        suspension: mode ``forced``, ``h = k_xy = 0``, ``ε > 0``, the drive at ωn; None for
        any other configuration. ``rate`` (default ``omega_z``) is the constant Ωz they are
        taken at (they depend on it only through the Coriolis back-reaction).
        """
        wn = self.omega_n
        if self.mode != "forced" or self.h != 0.0 or self.k_xy != 0.0 or self.eps <= 0.0:
            return None
        if self.drive_omega not in (0.0, wn):
            return None
        return ForcedExperiment(
            params=self.params,
            amplitude=self.drive_amplitude / (self.eps * wn),
            rate=self.omega_z if rate is None else rate,
            samples_per_period=self.samples_per_period,
        )

    def drive_at(self, test: IdentifyTest | None = None) -> Drive | None:
        """Drive of the forced mode, or of an identification test (phase 0 at its start)."""
        if self.mode == "forced":
            w = self.drive_omega if self.drive_omega > 0.0 else self.params.omega_n
            return Drive.forced_y(omega=w, f=self.drive_amplitude, phase=self.drive_phase)
        if self.mode == "identify" and test is not None:
            # f sin ω(t − t_start): the paper's forcing restarted at each test
            ph = -test.omega * test.t_start
            return Drive(
                omega=test.omega,
                amp_x=self.drive_amplitude,
                phase_x=ph,
                amp_y=self.drive_amplitude,
                phase_y=ph,
            )
        return None

    @cached_property
    def end_time(self) -> float:
        """Last simulated time (inf when unbounded); identify mode ends after its tests."""
        if self.mode == "identify":
            tests = self.schedule()
            return tests[-1].t_end(self.dt)
        return self.duration if self.duration > 0.0 else math.inf


#: Wall-clock seconds between re-sent /clock ticks while the simulator waits.
CLOCK_HEARTBEAT_S = 0.25


@dataclass(frozen=True, kw_only=True)
class FlowControl:
    """When sim_node may publish its next block: decisions on times and reader counts only.

    Before the first block it waits for ``wait_for_subscribers`` readers of the batches,
    ``wait_for_monitors`` of the truth (and of /clock when it publishes one) and
    ``wait_for_state_subscribers`` of ``mass_state`` (a sample published before the writer
    matched a reader never reaches it). After it, the
    simulation time may run at most ``max_real_time_factor`` × the wall time since the first
    block (0 = unpaced) and at most ``max_lead`` seconds ahead of the consumer's reported
    time (0 = no limit). The wall clock only limits the pace; it never enters the data.
    """

    wait_for_subscribers: int = 0
    wait_for_monitors: int = 0
    wait_for_state_subscribers: int = 0
    max_real_time_factor: float = 0.0
    max_lead: float = 0.0

    def __post_init__(self) -> None:
        if self.wait_for_subscribers < 0:
            raise ValueError("wait_for_subscribers: must be >= 0")
        if self.wait_for_monitors < 0:
            raise ValueError("wait_for_monitors: must be >= 0")
        if self.wait_for_state_subscribers < 0:
            raise ValueError("wait_for_state_subscribers: must be >= 0")
        if not (math.isfinite(self.max_real_time_factor) and self.max_real_time_factor >= 0.0):
            raise ValueError("max_real_time_factor: must be finite and >= 0")
        if not (math.isfinite(self.max_lead) and self.max_lead >= 0.0):
            raise ValueError("max_lead: must be finite and >= 0")

    def may_publish(
        self,
        *,
        sim_t: float,
        wall_elapsed: float | None,
        consumer_t: float | None,
        batch_readers: int,
        monitor_readers: int,
        state_readers: int = 0,
    ) -> bool:
        """Whether the next block may go out.

        ``wall_elapsed`` is the wall time since the first block (None before it),
        ``consumer_t`` the consumer's last reported time (None: none yet, taken as 0),
        ``monitor_readers`` the fewest readers of the monitored topics, ``state_readers``
        those of ``mass_state``.
        """
        if wall_elapsed is None:
            return (
                batch_readers >= self.wait_for_subscribers
                and monitor_readers >= self.wait_for_monitors
                and state_readers >= self.wait_for_state_subscribers
            )
        rtf = self.max_real_time_factor
        if rtf > 0.0 and sim_t > wall_elapsed * rtf:
            return False
        lead = self.max_lead
        return lead <= 0.0 or sim_t - (0.0 if consumer_t is None else consumer_t) <= lead


def heartbeat_due(*, last_sent: float, now: float) -> bool:
    """Whether the last /clock tick (sent at wall time ``last_sent``) is due to be re-sent."""
    return now - last_sent >= CLOCK_HEARTBEAT_S


#: Latest sample time a stream may carry (s): ROS time stamps hold int32 seconds.
MAX_TIME = float(2**31 - 1)


def sim_config_from_parameters(params: Mapping[str, Any]) -> SimConfig:
    """sim_node's parameters (a parameter file's, a recording's) as a validated SimConfig.

    Names that are not SimConfig fields (other nodes' parameters in a ``/**`` section) are
    ignored; the array parameters become tuples.
    """
    names = set(SimConfig.__dataclass_fields__)
    kwargs = {k: v for k, v in params.items() if k in names}
    for k in ("initial_state", "identify_omegas"):
        # a list becomes a tuple; anything else is left for SimConfig to name
        if isinstance(kwargs.get(k), list | tuple):
            kwargs[k] = tuple(kwargs[k])
    return SimConfig(**kwargs)


@dataclass(frozen=True)
class SimBlock:
    """One published integration block (samples in time order).

    ``state`` is what the instrument reads (pick-off noise and ADC applied, when configured):
    what ``mass_state_batch`` and ``mass_state`` carry. ``true_state`` is the resonator's
    actual motion (the same array when no measurement error is configured); ``omega`` and
    ``phi`` are the truth of ``imu_truth``. ``force`` is the drive actually applied (with
    drive noise, when configured).
    """

    t: FloatArray
    state: FloatArray
    force: FloatArray
    omega: FloatArray  # (N, 3) true (Ωx, Ωy, Ωz)
    phi: FloatArray
    true_state: FloatArray | None = None

    @property
    def truth(self) -> FloatArray:
        """The true case-frame state (N, 4)."""
        return self.state if self.true_state is None else self.true_state


@dataclass(kw_only=True)
class SimCore:
    """The simulator as a stream: knots and clock in, gap-free blocks out.

    Mutable stream state owned by one node; the configuration is frozen.

    Randomness: one independent stream per source, spawned from ``noise_seed``
    (:class:`~vibrogyro_ros.core.noise.NoiseStreams`) when a source first needs it. Each
    stream is consumed in the samples' order, so the blocks are a pure function of the
    parameters: the same parameters and seed give the same samples whatever DDS does, and
    whatever the batch size (tested), since no source's draws depend on how many another
    one took.
    """

    config: SimConfig
    follower: ProfileFollower = field(init=False)
    clock_limit: float | None = None  # latest external clock time, when one is followed
    _prop: Propagator | None = None
    _test: int = 0
    _started: bool = False
    _n: int = 0  # samples published
    _noise: NoiseStreams | None = None
    _drive: Drive | None = None  # nominal drive of the current segment
    # drive errors of hold intervals _gain0, _gain0 + 1, ... (the ones drawn, not yet done)
    _gains: ComplexArray = field(default_factory=lambda: np.zeros(0, dtype=np.complex128))
    _gain0: int = 0

    def __post_init__(self) -> None:
        self.follower = ProfileFollower(
            config=FollowerConfig(omega_limit=_rate_limit(self.config), t_start=0.0)
        )

    @property
    def t(self) -> float:
        """Time of the last published sample (``0`` before the first block)."""
        return self._n_time(self._n - 1) if self._n else 0.0

    @property
    def samples(self) -> int:
        """Samples published so far."""
        return self._n

    @property
    def done(self) -> bool:
        """True once the configured duration (or the identification tests) is simulated."""
        return self._started and self.t >= self.config.end_time - 0.5 * self.config.dt

    def _n_time(self, k: int) -> float:
        # sample k at k·dt (no accumulated round-off), as the Propagator's own times
        return k * self.config.dt

    def _sources(self) -> NoiseStreams:
        # created on first use only: a noise-free run never owns (or draws from) one
        if self._noise is None:
            self._noise = NoiseStreams.from_seed(self.config.noise_seed)
        return self._noise

    def _propagator(
        self,
        *,
        state0: ArrayLike,
        t0: float,
        omega_z0: float,
        phi0: float,
        drive: Drive | None,
    ) -> Propagator:
        """A propagator of the true resonator (at its temperature, with thermal noise)."""
        cfg = self.config
        thermal = cfg.thermal
        return Propagator(
            cfg.true_params,
            dt=cfg.dt,
            state0=state0,
            t0=t0,
            omega_z0=omega_z0,
            phi0=phi0,
            drive=drive,
            thermal=thermal,
            rng=self._sources().thermal if thermal is not None else None,
        )

    def _continue(self, drive: Drive | None) -> None:
        """Replace the propagator by one with ``drive`` continuing the current motion."""
        prop = self._prop
        assert prop is not None
        self._prop = self._propagator(
            state0=prop.state, t0=prop.t, omega_z0=prop.omega_z, phi0=prop.phi, drive=drive
        )

    def check_reconfigure(self, config: SimConfig) -> None:
        """Raise ValueError (naming a parameter) if :meth:`reconfigure` would refuse ``config``.

        Only parameters that keep the time grid may change (damping, drive, constant rate,
        temperature): a different ``dt``, mode, batch size, schedule or noise seed is
        refused (the node declares those read-only). Nor may the resonator's lowest natural
        frequency fall to the rate it is turning at, or to a profile knot already held.
        """
        old = self.config
        for name in ("mode", "samples_per_period", "batch_samples", "rate_source", "noise_seed"):
            if getattr(config, name) != getattr(old, name):
                raise ValueError(f"{name}: cannot change while running")
        if config.dt != old.dt or config.schedule() != old.schedule():
            raise ValueError("omega_n: the time grid cannot change while running")
        limit = _rate_limit(config)
        held = max(self.follower.max_abs(), abs(self._prop.omega_z) if self._prop else 0.0)
        if not held < limit:
            name = next(
                (n for n in ("temperature", "h", "k_xy") if getattr(config, n) != getattr(old, n)),
                "temperature",
            )
            raise ValueError(
                f"{name}: would bring the lowest natural frequency to {limit:.6g} rad/s, not "
                f"above the rate |Ωz| = {held:.6g} rad/s the simulation has reached or holds"
            )

    def reconfigure(self, config: SimConfig) -> None:
        """Apply new parameters from the next block on, continuing the current state.

        ValueError as :meth:`check_reconfigure` says. The run's random streams carry on.
        """
        self.check_reconfigure(config)
        self.follower.limit_to(_rate_limit(config))
        self.config = config
        if self._prop is None:
            return
        test = config.schedule()[self._test] if config.mode == "identify" else None
        self._drive = config.drive_at(test)
        self._continue(self._drive)

    def push_knot(self, t: float, omega_z: float) -> str | None:
        """Offer a profile knot; return the rejection reason or None."""
        return self.follower.push(t, omega_z)

    def _rate(self, times: FloatArray) -> FloatArray | None:
        cfg = self.config
        if self.clock_limit is not None and times.size and times[-1] > self.clock_limit:
            return None
        if cfg.mode == "identify":
            return np.zeros(times.shape)
        if cfg.rate_source == "parameter":
            return np.full(times.shape, cfg.omega_z)
        if not self.follower.covers(float(times[0]), float(times[-1])):
            return None
        return self.follower.sample(times)

    def _new_propagator(self, *, t0: float, omega_z0: float, test: IdentifyTest | None) -> None:
        cfg = self.config
        self._drive = cfg.drive_at(test)
        # a new identification test within a hold interval keeps that interval's errors
        self._prop = self._propagator(
            state0=cfg.initial_state,
            t0=t0,
            omega_z0=omega_z0,
            phi0=0.0,
            drive=self._drive,
        )

    def _interval_gains(self, first: int, last: int) -> ComplexArray:
        """Drive errors ``g = (1 + α) e^{iβ} − 1`` of hold intervals ``first … last``.

        Intervals are drawn once, in order, from the run's generator (so the values do not
        depend on the batch size); earlier intervals than ``first`` are dropped.
        """
        cfg = self.config
        drawn = self._gain0 + self._gains.shape[0] - 1  # last interval drawn so far
        if last > drawn:  # draw the missing ones, in order
            alpha, beta = drive_perturbations(
                cfg.noise.drive, n_holds=last - drawn, dt=cfg.dt, rng=self._sources().drive
            )
            self._gains = np.concatenate((self._gains, drive_gains(alpha, beta)))
        if first > self._gain0:  # earlier intervals are done with
            self._gains = self._gains[first - self._gain0 :]
            self._gain0 = first
        out: ComplexArray = self._gains[first - self._gain0 : last - self._gain0 + 1]
        return out

    def _step(self, w: FloatArray, *, k_first: int) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Integrate the steps into samples ``k_first …`` (Ωz ``w`` there): state, force, φ."""
        cfg = self.config
        prop = self._prop_now()
        if not (cfg.drive_noisy and self._drive is not None) or not w.size:
            blk = prop.step(w)
            return blk.state, blk.force, blk.phi
        # The steps into samples k_first … k_first + n − 1 are those of hold intervals
        # (k − 1) // hold: passed held, one value per interval, with the first interval's
        # samples before this block as the offset (no per-sample gains).
        hold = cfg.noise.drive.hold
        first, offset = divmod(k_first - 1, hold)
        last = (k_first + w.size - 2) // hold
        gain = self._interval_gains(first, last)
        blk = prop.step(w, drive_error=gain, drive_error_hold=hold, drive_error_offset=offset)
        return blk.state, blk.force, blk.phi

    def _prop_now(self) -> Propagator:
        prop = self._prop
        assert prop is not None
        return prop

    def _last_index(self) -> int | None:
        """Index of the last sample of the current segment (duration or identification test)."""
        cfg = self.config
        tests = cfg.tests
        if tests:
            return round(tests[self._test].t_end(cfg.dt) / cfg.dt)
        if math.isinf(cfg.end_time):
            return None
        return round(cfg.end_time / cfg.dt)

    def next_block(self) -> SimBlock | None:
        """Integrate and return the next block, or None if its Ωz (or clock) is not there yet."""
        cfg = self.config
        if self.done:
            return None
        k0 = self._n
        k1 = k0 + cfg.batch_samples - 1
        last = self._last_index()
        if last is not None:
            k1 = min(k1, last)
        # sample k is at k·dt exactly: the times published are these, not a running sum
        times = np.arange(k0, k1 + 1, dtype=np.float64) * cfg.dt
        w = self._rate(times)
        if w is None:
            return None
        tests = cfg.tests
        if not self._started:
            self._new_propagator(t0=0.0, omega_z0=float(w[0]), test=tests[0] if tests else None)
            prop = self._prop_now()
            f0 = np.zeros((1, 2))
            if prop.drive is not None:
                noisy = cfg.drive_noisy and self._drive is not None
                # the force of sample 0 is hold interval 0's, as the first step's
                g0 = self._interval_gains(0, 0) if noisy else None
                f0 = prop.drive.force(times[:1], gain=g0)
            st, fo, ph = self._step(w[1:], k_first=1)
            s0 = check_state(cfg.initial_state)[None, :]
            state = np.vstack((s0, st))
            force = np.vstack((f0, fo))
            phi = np.concatenate(([0.0], ph))
            self._started = True
        else:
            state, force, phi = self._step(w, k_first=k0)
        self._n = k1 + 1
        self.follower.release(float(times[-1]))
        if tests and self._test + 1 < len(tests) and last is not None and k1 == last:
            # next identification test: the forcing (28) restarts from the initial state
            self._test += 1
            self._new_propagator(t0=float(times[-1]), omega_z0=0.0, test=tests[self._test])
        p = cfg.params
        omega = np.column_stack((np.full(times.size, p.omega_x), np.full(times.size, p.omega_y), w))
        if not cfg.measures:
            return SimBlock(t=times, state=state, force=force, omega=omega, phi=phi)
        # what the instrument reads: pick-off noise, then the ADC (the truth stays here)
        read = measure(state, cfg.noise, dt=cfg.dt, rng=self._sources().pickoff)
        return SimBlock(t=times, state=read, force=force, omega=omega, phi=phi, true_state=state)


def _rate_limit(config: SimConfig) -> float:
    """The rates the simulation may take: below both the nominal and the true ω_min.

    The propagator runs the true resonator (moved by the temperature model), the estimators
    the nominal one: a rate must be below the lowest natural frequency of both.
    """
    return min(config.params.omega_min, config.true_params.omega_min)


def output_indices(*, k0: int, n: int, decimation: int) -> NDArray[np.intp]:
    """Select the indices within a block (first sample ``k0``) of the decimated outputs.

    Sample ``k`` is published on ``mass_state`` and ``imu_truth`` when
    ``k % decimation == decimation // 2``: the reference sample of the free estimator's
    output interval, so ``imu`` and ``imu_truth`` share stamps in the free modes.
    """
    m = max(1, int(decimation))
    first = (m // 2 - k0) % m
    return np.arange(first, n, m, dtype=np.intp)


# --------------------------------------------------------------------------- estimator
@dataclass(frozen=True, kw_only=True)
class EstimatorNodeConfig:
    """What estimator_node estimates, validated (messages start with the parameter name).

    The resonator parameters (``omega_n``, ``h``, ``k_xy``, ``eps``, ``samples_per_period``)
    are those the sim uses (one shared parameter file): the estimator of eqs. (4)/(22)
    assumes a known resonator, and ``dt`` must match the batches. In ``identify`` mode only
    ``eps``, ``drive_amplitude`` and the schedule are used: the stiffness is the unknown.
    """

    mode: str = "rate"
    omega_n: float = 2.0 * math.pi * 100.0
    h: float = 0.0
    k_xy: float = 0.0
    eps: float = 0.0
    samples_per_period: int = 32
    decimation: int = 32
    omega_z0: float = 0.0
    poly_degree: int = 2
    angle_average: bool = False
    rate_fusion: bool = False
    drive_omega: float = 0.0
    drive_amplitude: float = 0.0
    identify_omegas: tuple[float, ...] = (3.0, 4.0)
    identify_periods: float = 30.0

    def __post_init__(self) -> None:
        check_field_types(self)
        check_ranges(self.__dict__, PARAM_RANGES)
        # the shared resonator / schedule checks are SimConfig's (same parameter names)
        self.sim_view()
        if self.mode != "identify":
            self.estimator_config(omega_z0=self.omega_z0, phi0=0.0)

    def sim_view(self) -> SimConfig:
        """Build the matching :class:`SimConfig` (resonator, dt, identification schedule)."""
        return SimConfig(
            mode=self.mode,
            omega_n=self.omega_n,
            h=self.h,
            k_xy=self.k_xy,
            eps=self.eps,
            samples_per_period=self.samples_per_period,
            drive_omega=self.drive_omega,
            drive_amplitude=self.drive_amplitude,
            identify_omegas=self.identify_omegas,
            identify_periods=self.identify_periods,
        )

    @property
    def dt(self) -> float:
        """Sample step (s), as the simulator's."""
        return self.sim_view().dt

    def estimator_config(
        self, *, omega_z0: float, phi0: float
    ) -> FreeEstimatorConfig | ForcedEstimatorConfig:
        """Build the core estimator configuration for this mode (free or forced)."""
        sim = self.sim_view()
        if self.mode == "forced":
            return ForcedEstimatorConfig(
                params=sim.params,
                dt=sim.dt,
                decimation=self.decimation,
                drive_omega=self.drive_omega if self.drive_omega > 0.0 else None,
                phi0=phi0,
            )
        return FreeEstimatorConfig(
            params=sim.params,
            dt=sim.dt,
            decimation=self.decimation,
            omega_z0=omega_z0,
            phi0=phi0,
            poly_degree=self.poly_degree,
            angle_average=self.angle_average,
            rate_fusion=self.rate_fusion,
        )


@dataclass(frozen=True)
class Gap:
    """A discontinuity of the batch stream: what was expected and what came."""

    expected_t: float
    got_t: float
    missing_samples: int

    def describe(self) -> str:
        """One-line explanation for the log."""
        if self.missing_samples > 0:
            return (
                f"gap in mass_state_batch: expected t={self.expected_t!r}, got t={self.got_t!r} "
                f"({self.missing_samples} samples missing); estimator re-initialized"
            )
        return (
            f"mass_state_batch went back in time (expected t={self.expected_t!r}, got "
            f"t={self.got_t!r}); estimator re-initialized"
        )


@dataclass(frozen=True)
class IdentifyOutput:
    """Identification results released by one batch: candidates of tests, maybe the solution."""

    tests: tuple[CandidateSet, ...]
    result: PaperResult | None


@dataclass(frozen=True)
class EstimatorStep:
    """What one batch produced."""

    estimates: Estimates
    gap: Gap | None
    identify: IdentifyOutput | None


@dataclass(kw_only=True)
class EstimatorCore:
    """estimator_node's stream: batches in, estimates / identification out, gaps detected.

    A gap (first time of a batch not equal to the previous last time + dt) re-initializes the
    estimator from the batch that follows it, starting from the last estimated rate and angle
    (the best knowledge left; the estimates are flagged in the log, never silently wrong).
    A stream that starts later than t = 0 counts as a gap too (``h0`` needs Ωz(0)).
    """

    config: EstimatorNodeConfig
    samples: int = 0
    batches: int = 0
    gaps: int = 0
    missing_samples: int = 0
    _est: FreeOscillationEstimator | ForcedOscillationEstimator | None = None
    _last_t: float | None = None
    _last_rate: float = 0.0
    _last_angle: float = 0.0
    _tests_done: int = 0
    _pending_restart: bool = False
    _measured: list[CandidateSet] = field(default_factory=list)

    @property
    def last_t(self) -> float:
        """Time of the last sample received (0 before any)."""
        return 0.0 if self._last_t is None else self._last_t

    def counters(self) -> dict[str, float | int | str]:
        """Stream counters for ``estimator_status``."""
        return {
            "samples": self.samples,
            "batches": self.batches,
            "gaps": self.gaps,
            "missing_samples": self.missing_samples,
            "last_t": self.last_t,
        }

    def reconfigure(self, config: EstimatorNodeConfig) -> None:
        """Use a new configuration from the next batch on (restarting from the last estimates)."""
        if config.mode != self.config.mode or config.dt != self.config.dt:
            raise ValueError("mode: mode and time grid cannot change while running")
        self.config = config
        if self._est is not None:
            self._est = None
            # continue from the last estimates, as after a gap but without one
            self._pending_restart = True

    def _restarted(self, t0: float) -> FreeOscillationEstimator | ForcedOscillationEstimator:
        """The estimator that takes over at ``t0``: at the start, after a gap or a change.

        After a gap the rate and angle carry on from the last estimates (extrapolated). A
        carried rate the resonator cannot have (at or beyond its lowest natural frequency:
        a wild estimate of noisy data) is no knowledge; the configured ``omega_z0`` takes
        its place, and an angle that is not finite restarts from 0, so that one bad
        estimate cannot refuse every later batch.
        """
        if self._last_t is None:
            w0 = self.config.omega_z0
        else:
            w0 = self._last_rate
            if not abs(w0) < self.config.sim_view().params.omega_min:
                w0 = self.config.omega_z0
        elapsed = 0.0 if self._last_t is None else t0 - self._last_t
        ph0 = self._last_angle + w0 * elapsed
        if not math.isfinite(ph0):
            # (the forced angle integrates every output: one dead interval makes it NaN)
            ph0 = 0.0
        cfg = self.config.estimator_config(omega_z0=w0, phi0=ph0)
        if isinstance(cfg, ForcedEstimatorConfig):
            return ForcedOscillationEstimator(cfg)
        return FreeOscillationEstimator(cfg)

    def _check_gap(self, t0: float, tol: float) -> Gap | None:
        """The gap before a batch starting at ``t0``, if any (ValueError if off the grid).

        A batch must start a whole number of steps after the last sample received (within
        ``tol``, the batch's own step tolerance). One shifted off that grid was taken as a
        gap and the estimator restarted on a time base of its own, between the samples.
        (Relative to the last sample, not to k·dt: a dt a few ulp off the simulator's
        drifts off k·dt over a long run.)
        """
        dt = self.config.dt
        if self._last_t is not None:
            span = t0 - self._last_t
            if not abs(span - round(span / dt) * dt) <= tol:
                raise ValueError(
                    f"rows: times must lie on the sample grid, a whole number of dt = {dt!r} s "
                    f"after the last sample; got {t0!r} s"
                )
        expected = 0.0 if self._last_t is None else self._last_t + dt
        if abs(t0 - expected) <= 1e-6 * dt + 1e-12 * abs(expected):
            return None
        return Gap(expected_t=expected, got_t=t0, missing_samples=round((t0 - expected) / dt))

    def feed(self, rows: FloatArray) -> EstimatorStep:
        """Process one batch of rows ``t, x, y, vx, vy, fx, fy`` (shape ``(N, 7)``)."""
        if rows.ndim != 2 or rows.shape[1] != 7:
            raise ValueError(f"rows: expected shape (N, 7), got {rows.shape}")
        if rows.shape[0] == 0:
            return EstimatorStep(Estimates.empty(), None, None)
        if not np.all(np.isfinite(rows[:, 0])):
            raise ValueError("rows: batch contains NaN or inf")
        # the estimators' own input bounds, before anything changes (as the times)
        check_bounded("rows", rows[:, 1:])
        t = rows[:, 0]
        # before anything changes: a rejected batch leaves no trace
        gap = self._check_gap(float(t[0]), self._check_times(t))
        restart = None
        if self.config.mode != "identify" and (
            self._est is None or gap is not None or self._pending_restart
        ):
            restart = self._restarted(float(t[0]))  # built first: it may refuse the batch
        if gap is not None:
            self.gaps += 1
            self.missing_samples += max(gap.missing_samples, 0)
        self.batches += 1
        self.samples += rows.shape[0]
        if self.config.mode == "identify":
            out = self._identify(rows, restart=gap is not None)
            self._last_t = float(t[-1])
            return EstimatorStep(Estimates.empty(), gap, out)
        if restart is not None:
            self._pending_restart = False
            self._est = restart
        assert self._est is not None
        self._last_t = float(t[-1])
        est = self._est.update(t, rows[:, 1:5], rows[:, 5:7])
        if len(est):
            ok = np.isfinite(est.rate)
            if np.any(ok):
                self._last_rate = float(est.rate[np.flatnonzero(ok)[-1]])
            ok = np.isfinite(est.angle)  # (a NaN angle is no knowledge either)
            if np.any(ok):
                self._last_angle = float(est.angle[np.flatnonzero(ok)[-1]])
        return EstimatorStep(est, gap, None)

    def _check_times(self, t: FloatArray) -> float:
        """The batch's times: within [0, MAX_TIME], stepping by dt in order; their tolerance."""
        if float(t[0]) < 0.0 or float(t[-1]) > MAX_TIME:
            raise ValueError(
                f"rows: times must lie in [0, {MAX_TIME:.0f}] s, got {float(t[0])!r} .. "
                f"{float(t[-1])!r}"
            )
        # the estimators' own grid check, so what passes here passes there
        return check_time_steps("rows", t, self.config.dt)

    def _identify(self, rows: FloatArray, *, restart: bool) -> IdentifyOutput | None:
        cfg = self.config
        sim = cfg.sim_view()
        tests = sim.schedule()
        if restart:
            # a lost batch may hold a measurement instant: identification starts over
            self._tests_done = 0
            self._measured.clear()
        k = np.rint(rows[:, 0] / sim.dt).astype(np.int64)
        released: list[CandidateSet] = []
        while self._tests_done < len(tests):
            test = tests[self._tests_done]
            k_end = round(test.t_end(sim.dt) / sim.dt)
            hit = np.flatnonzero(k == k_end)
            if hit.size == 0:
                break
            cand = candidates_from_state(
                state=rows[int(hit[0]), 1:5], omega=test.omega, eps=cfg.eps, f=cfg.drive_amplitude
            )
            self._measured.append(cand)
            released.append(cand)
            self._tests_done += 1
        if not released:
            return None
        result = common_triple(self._measured) if self._tests_done == len(tests) else None
        return IdentifyOutput(tests=tuple(released), result=result)


def _sim_noise_parameters(noise: NoiseConfig) -> dict[str, Any]:
    """sim_node's noise parameters for a core :class:`NoiseConfig`.

    The inverse of :attr:`SimConfig.noise`; ValueError for what sim_node cannot express.
    """
    p = noise.pickoff
    if p.y_position_density is not None or p.y_velocity_density is not None:
        raise ValueError("pickoff: sim_node has no separate y densities")
    if noise.temperature_ramp != 0.0:
        raise ValueError("temperature_ramp: sim_node has no temperature ramp")
    out: dict[str, Any] = {
        "thermal_noise": noise.thermal,
        "temperature": noise.temperature,
        "mass": noise.mass,
    }
    parts = (
        (p, _PICKOFF_NAMES),
        (noise.adc, _ADC_NAMES),
        (noise.drive, _DRIVE_NAMES),
        (noise.temperature_model, _TEMPERATURE_NAMES),
    )
    for part, names in parts:
        for name, param in names.items():
            if hasattr(part, name):
                value = getattr(part, name)
                # A ROS parameter cannot hold inf: full scale 0 means "none" (_full_scale).
                out[param] = 0.0 if value == math.inf else value
    return out


def stream_bench(
    *,
    n_samples: int = 200_000,
    repeats: int = 7,
    batch_samples: int = 320,
    omega_n: float = 2.0 * math.pi * 10e3,
    quality: float = 5000.0,
) -> dict[str, float]:
    """Throughput of :class:`SimCore` (sim_node's simulator) with all sources on vs none.

    The device and sources of :func:`vibrogyro_ros.core.noise.bench` (forced mode, constant
    Ωz = 1 rad/s), run as sim_node runs them: ``next_block`` of ``batch_samples`` samples
    (the node's default 320), each block's fixed cost included, in one thread (a worker
    for the draws, as :func:`~vibrogyro_ros.core.noise.simulate_record` has, measured no
    faster here: a block's own Python overhead, not its draws, is most of its noise cost,
    and the two threads then contend for the GIL). Medians of ``repeats`` interleaved
    runs: ``ratio_stream`` from CPU time, ``ratio_stream_wall`` from wall-clock time.
    """
    if n_samples < 1 or repeats < 1:
        raise ValueError("n_samples: and repeats must be >= 1")
    # (batch_samples is SimConfig's, checked there by name)
    eps = omega_n / quality
    amp = 1e-6
    base = SimConfig(
        mode="forced",
        omega_n=omega_n,
        eps=eps,
        samples_per_period=32,
        batch_samples=batch_samples,
        rate_source="parameter",
        omega_z=1.0,
        drive_amplitude=amp * eps * omega_n,
        initial_state=(0.0, -amp, 0.0, 0.0),
    )
    noisy = replace(base, **_sim_noise_parameters(bench_sources(omega_n=omega_n)))
    blocks = max(1, n_samples // batch_samples)
    wall: dict[str, list[float]] = {"noise_free": [], "all_noise": []}
    cpu: dict[str, list[float]] = {"noise_free": [], "all_noise": []}
    for r in range(-1, repeats):  # an untimed round first (the process's cold start)
        for name, cfg in (("noise_free", base), ("all_noise", noisy)):
            core = SimCore(config=cfg)
            t0, c0 = time.perf_counter(), time.process_time()
            done = 0
            for _ in range(blocks):
                blk = core.next_block()
                done += 0 if blk is None else blk.t.shape[0]
            c1, t1 = time.process_time(), time.perf_counter()
            if r >= 0:
                wall[name].append(done / max(t1 - t0, 1e-9))
                cpu[name].append(done / max(c1 - c0, 1e-9))
    out: dict[str, float] = {}
    for name, values in cpu.items():
        out[f"stream_{name}_samples_per_cpu_s"] = float(np.median(values))
        out[f"stream_{name}_samples_per_s"] = float(np.median(wall[name]))
    out["ratio_stream"] = (
        out["stream_all_noise_samples_per_cpu_s"] / out["stream_noise_free_samples_per_cpu_s"]
    )
    out["ratio_stream_wall"] = (
        out["stream_all_noise_samples_per_s"] / out["stream_noise_free_samples_per_s"]
    )
    out["stream_batch_samples"] = float(batch_samples)
    return out
