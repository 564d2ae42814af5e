"""The configurations of sim_node's and estimator_node's cores, validated and frozen.

:class:`SimConfig` is everything sim_node simulates, :class:`EstimatorNodeConfig` what
estimator_node estimates; both take their field defaults from, and check their values
against the ranges of, the parameter table (:mod:`vibrogyro_ros.core.parameters`), and
raise ValueError whose message starts with the parameter name. The identification schedule
(:func:`identify_schedule`) is shared by both, so that they agree sample for sample.

In ``identify`` mode the run is a sequence of tests (forcing (28) at each of
``identify_omegas``), each from the initial state, of a whole number of samples; the drive
phase restarts at each test start as in the paper.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from functools import cached_property
from typing import Any

import numpy as np

from vibrogyro_ros.contract import CLOSED_LOOP_MODES, MODES
from vibrogyro_ros.core.control import ControlConfig, ControlMode
from vibrogyro_ros.core.estimators import (
    ClosedLoopEstimatorConfig,
    ForcedEstimatorConfig,
    FreeEstimatorConfig,
    forced_settling_time,
    transient_envelope,
)
from vibrogyro_ros.core.estimators.common import damping_min
from vibrogyro_ros.core.identification import DEFAULT_MATCH_TOL, default_periods
from vibrogyro_ros.core.limits import thermal_arw
from vibrogyro_ros.core.noise import (
    DriveNoise,
    ForcedExperiment,
    NoiseConfig,
    PickoffNoise,
    Quantizer,
    TemperatureModel,
    forced_steady_state,
)
from vibrogyro_ros.core.parameters import defaults, node_parameters, ranges
from vibrogyro_ros.core.params import (
    BOLTZMANN,
    Drive,
    ResonatorParams,
    ThermalNoise,
    check_field_types,
    check_ranges,
    check_state,
)

#: Defaults of sim_node's and estimator_node's parameters, from the parameter table.
SIM_DEFAULTS = defaults("sim_node")
ESTIMATOR_DEFAULTS = defaults("estimator_node")
#: The ranges the configurations check, from the parameter table.
SIM_RANGES = ranges(node_parameters("sim_node"))
ESTIMATOR_RANGES = ranges(node_parameters("estimator_node"))

#: Closed loop: the start-up time error figures leave out, in loop time constants 1/ω_L.
CLOSED_LOOP_SETTLING = 25.0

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
#: The error-source parameters, all off by default; names as the device presets'.
NOISE_FIELDS = (
    "temperature",
    "mass",
    "thermal_noise",
    "noise_seed",
    *_PICKOFF_NAMES.values(),
    *_ADC_NAMES.values(),
    *_DRIVE_NAMES.values(),
    *(n for n in _TEMPERATURE_NAMES.values() if n != "temperature"),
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

    The fields are sim_node's parameters of the same names: their defaults, ranges, units
    and meanings are the parameter table's (:mod:`vibrogyro_ros.core.parameters`,
    ``docs/parameters.md``). The derived views here are what the simulator runs: the
    nominal resonator :attr:`params` and its step :attr:`dt`, the error sources
    :attr:`noise`, the resonator actually simulated :attr:`true_params` (moved to
    ``temperature``; the time grid and every estimator keep the nominal values, an
    uncompensated instrument), the drive and the identification tests.

    All error sources are off by default, and then the simulation is exactly the
    noise-free one (no generator is drawn from).
    """

    mode: str = SIM_DEFAULTS["mode"]
    omega_n: float = SIM_DEFAULTS["omega_n"]
    h: float = SIM_DEFAULTS["h"]
    k_xy: float = SIM_DEFAULTS["k_xy"]
    eps: float = SIM_DEFAULTS["eps"]
    samples_per_period: int = SIM_DEFAULTS["samples_per_period"]
    batch_samples: int = SIM_DEFAULTS["batch_samples"]
    initial_state: tuple[float, float, float, float] = SIM_DEFAULTS["initial_state"]
    rate_source: str = SIM_DEFAULTS["rate_source"]
    omega_z: float = SIM_DEFAULTS["omega_z"]
    drive_amplitude: float = SIM_DEFAULTS["drive_amplitude"]
    drive_omega: float = SIM_DEFAULTS["drive_omega"]
    drive_phase: float = SIM_DEFAULTS["drive_phase"]
    identify_omegas: tuple[float, ...] = SIM_DEFAULTS["identify_omegas"]
    identify_periods: float = SIM_DEFAULTS["identify_periods"]
    duration: float = SIM_DEFAULTS["duration"]
    temperature: float = SIM_DEFAULTS["temperature"]
    mass: float = SIM_DEFAULTS["mass"]
    thermal_noise: bool = SIM_DEFAULTS["thermal_noise"]
    noise_seed: int = SIM_DEFAULTS["noise_seed"]
    pickoff_position_density: float = SIM_DEFAULTS["pickoff_position_density"]
    pickoff_velocity_density: float = SIM_DEFAULTS["pickoff_velocity_density"]
    adc_position_lsb: float = SIM_DEFAULTS["adc_position_lsb"]
    adc_velocity_lsb: float = SIM_DEFAULTS["adc_velocity_lsb"]
    adc_position_full_scale: float = SIM_DEFAULTS["adc_position_full_scale"]
    adc_velocity_full_scale: float = SIM_DEFAULTS["adc_velocity_full_scale"]
    pickoff_delay: int = SIM_DEFAULTS["pickoff_delay"]
    drive_amplitude_noise: float = SIM_DEFAULTS["drive_amplitude_noise"]
    drive_phase_noise: float = SIM_DEFAULTS["drive_phase_noise"]
    drive_noise_hold: int = SIM_DEFAULTS["drive_noise_hold"]
    reference_temperature: float = SIM_DEFAULTS["reference_temperature"]
    temperature_coeff_omega_n: float = SIM_DEFAULTS["temperature_coeff_omega_n"]
    temperature_coeff_eps: float = SIM_DEFAULTS["temperature_coeff_eps"]
    control_amplitude: float = SIM_DEFAULTS["control_amplitude"]
    control_samples_per_update: int = SIM_DEFAULTS["control_samples_per_update"]
    control_bandwidth: float = SIM_DEFAULTS["control_bandwidth"]
    control_max_force: float = SIM_DEFAULTS["control_max_force"]
    control_rate_range: float = SIM_DEFAULTS["control_rate_range"]
    control_theta0: float = SIM_DEFAULTS["control_theta0"]

    def __post_init__(self) -> None:
        check_field_types(self)
        check_ranges(self.__dict__, SIM_RANGES)
        if self.mode not in MODES:
            raise ValueError(f"mode: must be one of {', '.join(MODES)}, got {self.mode!r}")
        if self.rate_source not in RATE_SOURCES:
            raise ValueError(
                f"rate_source: must be one of {', '.join(RATE_SOURCES)}, got {self.rate_source!r}"
            )
        # (types and ranges above settle finiteness, signs and integer bounds)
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
        if self.closed_loop:
            _ = self.control_config  # ValueError naming the control parameter
            if not self.noise.drive.is_zero:
                # (the forces are the controller's: an error of its actuators is not modelled)
                name = (
                    "drive_amplitude_noise" if self.drive_amplitude_noise else "drive_phase_noise"
                )
                raise ValueError(f"{name}: drive noise is not modelled in the closed-loop modes")

    @property
    def closed_loop(self) -> bool:
        """True in the closed-loop modes (the controller runs in the simulator)."""
        return self.mode in CLOSED_LOOP_MODES

    @cached_property
    def control_config(self) -> ControlConfig:
        """The device's electronics (closed-loop modes), for the nominal resonator."""
        mode: ControlMode = "ftr" if self.mode == "ftr" else "whole_angle"
        try:
            return ControlConfig(
                mode=mode,
                amplitude=self.control_amplitude,
                omega_center=self.omega_n,
                eps=self.eps,
                samples_per_update=int(self.control_samples_per_update),
                bandwidth=self.control_bandwidth,
                max_force=self.control_max_force,
                rate_range=self.control_rate_range,
                theta0=self.control_theta0,
            )
        except ValueError as exc:
            msg = str(exc)
            name, sep, rest = msg.partition(":")
            if sep and f"control_{name}" in SIM_DEFAULTS:
                raise ValueError(f"control_{name}:{rest}") from None
            raise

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
        """True when the published state differs from the true one (pick-off noise, ADC, delay)."""
        n = self.noise
        return not (n.pickoff.is_zero and n.adc.is_identity) or self.pickoff_delay > 0

    @property
    def drive_noisy(self) -> bool:
        """True when drive noise is configured and the mode has a drive."""
        return self.mode in ("forced", "identify") and not self.noise.drive.is_zero

    @property
    def draws_random(self) -> bool:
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

        :func:`~vibrogyro_ros.core.estimators.forced_settling_time` for the start's
        :attr:`start_mismatch` (0 for a start on the exact steady state), after which the
        forced estimator provides its outputs (``vibrogyro run`` and ``analyze``).
        """
        if self.closed_loop:
            # the loops' poles are at −ω_L: 25/ω_L leaves e^−25 of a start-up transient
            return CLOSED_LOOP_SETTLING / self.control_config.loop_bandwidth(self.dt)
        if self.mode != "forced":
            return 0.0
        return forced_settling_time(self.params, mismatch=self.start_mismatch)

    @cached_property
    def start_mismatch(self) -> float:
        """The forced start's departure from its steady state, relative to it (1 from rest).

        Known when Ωz is the constant ``omega_z`` parameter: ``|s0 − s∞| / |s∞|`` with the
        velocities over ω (the transient's size against the steady amplitudes, s∞ the exact
        periodic state at t = 0). Otherwise (a profile's Ωz(0) is not sim_node's) 1, the
        start from rest.
        """
        drive = self.drive_at()
        if self.mode != "forced" or self.rate_source != "parameter" or drive is None:
            return 1.0
        steady = forced_steady_state(self.params, drive=drive, omega_z=self.omega_z)
        scale = np.array([1.0, 1.0, 1.0 / drive.omega, 1.0 / drive.omega])
        size = float(np.linalg.norm(steady * scale))
        gap = float(np.linalg.norm((np.asarray(self.initial_state) - steady) * scale))
        return gap / size if size > 0.0 else 1.0

    @cached_property
    def tests(self) -> tuple[IdentifyTest, ...]:
        """Identification tests (identify mode; empty otherwise), computed once."""
        return self.schedule()

    def schedule(self) -> tuple[IdentifyTest, ...]:
        """Identification tests (identify mode; empty otherwise)."""
        if self.mode != "identify":
            return ()
        return identify_schedule(omegas=self.identify_omegas, periods=self.test_periods, dt=self.dt)

    @property
    def test_periods(self) -> float:
        """Forcing periods per identification test: ``identify_periods``, or the damping's.

        For ``identify_periods = 0`` the length the transient needs
        (:func:`~vibrogyro_ros.core.identification.default_periods` at the paper's matching
        tolerance).
        """
        if self.identify_periods > 0.0:
            return float(self.identify_periods)
        return float(
            default_periods(eps=self.eps, omegas=self.identify_omegas, tol=DEFAULT_MATCH_TOL)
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


@dataclass(frozen=True, kw_only=True)
class EstimatorNodeConfig:
    """What estimator_node estimates, validated (messages start with the parameter name).

    The resonator parameters (``omega_n``, ``h``, ``k_xy``, ``eps``, ``samples_per_period``)
    are those the sim uses (one shared parameter file): the estimator of eqs. (4)/(22)
    assumes a known resonator, and ``dt`` must match the batches. In ``identify`` mode only
    ``eps``, ``drive_amplitude`` and the schedule are used: the stiffness is the unknown.
    """

    mode: str = ESTIMATOR_DEFAULTS["mode"]
    omega_n: float = ESTIMATOR_DEFAULTS["omega_n"]
    h: float = ESTIMATOR_DEFAULTS["h"]
    k_xy: float = ESTIMATOR_DEFAULTS["k_xy"]
    eps: float = ESTIMATOR_DEFAULTS["eps"]
    samples_per_period: int = ESTIMATOR_DEFAULTS["samples_per_period"]
    decimation: int = ESTIMATOR_DEFAULTS["decimation"]
    omega_z0: float = ESTIMATOR_DEFAULTS["omega_z0"]
    poly_degree: int = ESTIMATOR_DEFAULTS["poly_degree"]
    angle_average: bool = ESTIMATOR_DEFAULTS["angle_average"]
    rate_fusion: bool = ESTIMATOR_DEFAULTS["rate_fusion"]
    drive_omega: float = ESTIMATOR_DEFAULTS["drive_omega"]
    drive_amplitude: float = ESTIMATOR_DEFAULTS["drive_amplitude"]
    identify_omegas: tuple[float, ...] = ESTIMATOR_DEFAULTS["identify_omegas"]
    identify_periods: float = ESTIMATOR_DEFAULTS["identify_periods"]
    control_amplitude: float = ESTIMATOR_DEFAULTS["control_amplitude"]
    control_samples_per_update: int = ESTIMATOR_DEFAULTS["control_samples_per_update"]
    control_bandwidth: float = ESTIMATOR_DEFAULTS["control_bandwidth"]
    control_max_force: float = ESTIMATOR_DEFAULTS["control_max_force"]
    control_rate_range: float = ESTIMATOR_DEFAULTS["control_rate_range"]
    control_theta0: float = ESTIMATOR_DEFAULTS["control_theta0"]
    lock_tolerance: float = ESTIMATOR_DEFAULTS["lock_tolerance"]
    # the forced start (its mismatch with the steady state sets the settling time)
    initial_state: tuple[float, float, float, float] = ESTIMATOR_DEFAULTS["initial_state"]
    rate_source: str = ESTIMATOR_DEFAULTS["rate_source"]
    omega_z: float = ESTIMATOR_DEFAULTS["omega_z"]
    drive_phase: float = ESTIMATOR_DEFAULTS["drive_phase"]
    # the thermal level the forced mode's covariances carry (ForcedEstimatorConfig.thermal_var)
    temperature: float = ESTIMATOR_DEFAULTS["temperature"]
    mass: float = ESTIMATOR_DEFAULTS["mass"]
    thermal_noise: bool = ESTIMATOR_DEFAULTS["thermal_noise"]
    # the pick-off noise the closed loops read (ClosedLoopEstimatorConfig.pickoff_density)
    pickoff_position_density: float = ESTIMATOR_DEFAULTS["pickoff_position_density"]
    pickoff_velocity_density: float = ESTIMATOR_DEFAULTS["pickoff_velocity_density"]

    def __post_init__(self) -> None:
        check_field_types(self)
        check_ranges(self.__dict__, ESTIMATOR_RANGES)
        # the shared resonator / schedule checks are SimConfig's (same parameter names)
        _ = self.sim_config
        if self.mode not in ("identify", *CLOSED_LOOP_MODES):
            self.estimator_config(omega_z0=self.omega_z0, phi0=0.0)

    @cached_property
    def sim_config(self) -> SimConfig:
        """The matching :class:`SimConfig` (resonator, dt, identification schedule), built once."""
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
            control_amplitude=self.control_amplitude,
            control_samples_per_update=self.control_samples_per_update,
            control_bandwidth=self.control_bandwidth,
            control_max_force=self.control_max_force,
            control_rate_range=self.control_rate_range,
            control_theta0=self.control_theta0,
            initial_state=self.initial_state,
            rate_source=self.rate_source,
            omega_z=self.omega_z,
            drive_phase=self.drive_phase,
        )

    @property
    def dt(self) -> float:
        """Sample step (s), as the simulator's."""
        return self.sim_config.dt

    def closed_loop_config(self) -> ClosedLoopEstimatorConfig:
        """The closed-loop modes' estimator configuration (the sim's electronics)."""
        sim = self.sim_config
        ctl = sim.control_config
        ctl_omega = sim.params.omega_n
        # the FTR angle's random walk: the thermal ARW² of the drive amplitude
        density = 0.0
        if self.thermal_noise and self.eps > 0.0:
            wn = sim.params.omega_n
            arw = thermal_arw(
                temperature=self.temperature, mass=self.mass, amplitude=ctl.amplitude,
                omega=wn, quality=wn / self.eps,
            )  # fmt: skip
            density = arw * arw
        return ClosedLoopEstimatorConfig(
            mode=self.mode,
            dt=sim.dt,
            samples_per_update=ctl.samples_per_update,
            amplitude=ctl.amplitude,
            rate_range=ctl.max_rate(),
            eps=self.eps,
            theta0=ctl.theta0,
            lock_tolerance=self.lock_tolerance,
            settling_time=sim.settling_time,
            bandwidth=ctl.loop_bandwidth(sim.dt),
            thermal_rate_density=density,
            # one quadrature of the demodulated pick-off noise, (n_x² + n_v²/ω²)/2
            pickoff_density=0.5
            * (self.pickoff_position_density**2 + (self.pickoff_velocity_density / ctl_omega) ** 2),
        )

    def estimator_config(
        self, *, omega_z0: float, phi0: float, t0: float = 0.0
    ) -> FreeEstimatorConfig | ForcedEstimatorConfig:
        """Build the core estimator configuration for this mode (free or forced).

        ``t0``: the simulation time the estimator starts at (after a gap); the forced mode's
        start transient has decayed by then as much as it has in the run.
        """
        sim = self.sim_config
        if self.mode == "forced":
            left = sim.start_mismatch * float(
                transient_envelope(np.array([0.5 * damping_min(sim.params) * t0]))[0]
            )
            return ForcedEstimatorConfig(
                params=sim.params,
                dt=sim.dt,
                decimation=self.decimation,
                drive_omega=self.drive_omega if self.drive_omega > 0.0 else None,
                phi0=phi0,
                settle_time=max(sim.settling_time - t0, 0.0),
                start_mismatch=left,
                thermal_var=(
                    BOLTZMANN * self.temperature / (self.mass * sim.params.omega_n**2)
                    if self.thermal_noise
                    else 0.0
                ),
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


def sim_noise_parameters(noise: NoiseConfig) -> dict[str, Any]:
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
