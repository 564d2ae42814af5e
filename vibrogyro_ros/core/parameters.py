"""The parameter table of the vibrogyro nodes: every parameter's one definition.

Each :class:`Parameter` row holds a name, its default (whose Python type fixes the ROS
type), its range, whether it may change at runtime, its unit and description, and the
nodes that declare it. From this table:

* the nodes build their ROS parameter descriptors (:mod:`vibrogyro_ros.nodes.common`),
* :class:`~vibrogyro_ros.core.config.SimConfig` and
  :class:`~vibrogyro_ros.core.config.EstimatorNodeConfig` take their field defaults and
  check their ranges (:func:`ranges`, :func:`vibrogyro_ros.core.params.check_ranges`),
* ``docs/parameters.md`` is generated (``vibrogyro parameters --out docs/parameters.md``,
  :mod:`vibrogyro_ros.cli.parameters`; a test compares the committed file with it).

A name may have one row per meaning: ``frame_id``, ``decimation`` and
``wait_for_subscribers`` mean a different stream on each node. A name has at most one row
per node. Ranges are wide enough for every device of the presets and the paper, and narrow
enough that the model's squares and products stay finite in float64.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

from vibrogyro_ros.contract import LIVE_TOPICS, RECORD_TOPICS
from vibrogyro_ros.core.params import MAX_ABS_VALUE
from vibrogyro_ros.core.profile import PROFILE_KINDS

#: The node executables that declare parameters, in the order of the documentation.
NODES = ("sim_node", "estimator_node", "profile_node", "recorder_node", "live_bridge")

#: Batches estimator_node holds for ``wait_for_imu_subscribers`` at most (about 18 MB at the
#: default 320 samples a batch); then it publishes without the readers it waited for.
MAX_HELD_BATCHES = 1000


@dataclass(frozen=True, kw_only=True)
class Parameter:
    """One ROS parameter as the nodes declare it.

    ``default`` fixes the type: bool, int, float, str, a tuple of floats or of strings.
    ``lo`` and ``hi`` bound a number or each element of an array (None: unbounded);
    ``read_only`` parameters fix the time grid, the mode or an open file.
    """

    name: str
    default: Any
    description: str
    nodes: tuple[str, ...]
    unit: str = ""
    lo: float | None = None
    hi: float | None = None
    read_only: bool = False

    @property
    def text(self) -> str:
        """The description with its unit, as the ROS descriptor carries it."""
        return f"{self.description} ({self.unit})" if self.unit else self.description

    @property
    def type_name(self) -> str:
        """The ROS parameter type the default gives (``double``, ``string[]``, ...)."""
        d = self.default
        if isinstance(d, tuple):
            return "string[]" if d and isinstance(d[0], str) else "double[]"
        return {bool: "bool", int: "integer", float: "double", str: "string"}[type(d)]


_SIM = ("sim_node",)
_EST = ("estimator_node",)
_BOTH = ("sim_node", "estimator_node")
_PROFILE = ("profile_node",)
_RECORDER = ("recorder_node",)
_LIVE = ("live_bridge",)
_READERS = (0, 1000)  # subscriber counts to wait for


def _row(
    name: str,
    default: Any,
    nodes: tuple[str, ...],
    description: str,
    *,
    unit: str = "",
    bounds: tuple[float, float] | None = None,
    read_only: bool = False,
) -> Parameter:
    lo, hi = bounds if bounds is not None else (None, None)
    return Parameter(
        name=name,
        default=default,
        description=description,
        nodes=nodes,
        unit=unit,
        lo=lo,
        hi=hi,
        read_only=read_only,
    )


#: Every parameter, each node's in its declaration order.
TABLE: tuple[Parameter, ...] = (
    # --- the resonator and the run: sim_node, and estimator_node where it shares them ---
    _row(
        "mode",
        "rate",
        _BOTH,
        "rate / angle (free oscillation, eq. 9), forced (drive y at drive_omega, eqs. 3-5), "
        "identify (forcing (28), base at rest), ftr (closed loop, force-to-rebalance), "
        "whole_angle (closed loop, controlled free pattern)",
        read_only=True,
    ),
    _row(
        "omega_n",
        2.0 * math.pi * 100.0,
        _BOTH,
        "Mean natural frequency sqrt((k_xx+k_yy)/2): k_xx = omega_n^2 + h, "
        "k_yy = omega_n^2 - h, eq. (38)",
        unit="rad/s",
        bounds=(1e-3, 1e7),
        read_only=True,
    ),
    _row(
        "h",
        0.0,
        _BOTH,
        "Stiffness anisotropy (k_xx-k_yy)/2 per unit mass, eq. (38)",
        unit="rad^2/s^2",
        bounds=(-1e14, 1e14),
        read_only=True,
    ),
    _row(
        "k_xy",
        0.0,
        _BOTH,
        "Cross stiffness per unit mass",
        unit="rad^2/s^2",
        bounds=(-1e14, 1e14),
        read_only=True,
    ),
    _row(
        "eps",
        0.0,
        _BOTH,
        "Isotropic damping per unit mass epsilon = r/m",
        unit="1/s",
        bounds=(0.0, 1e7),
    ),
    _row(
        "samples_per_period",
        32,
        _BOTH,
        "Samples per period of the fastest mode (dt = 2 pi / (omega_max * this))",
        bounds=(8, 100_000),
        read_only=True,
    ),
    _row(
        "batch_samples",
        320,
        _SIM,
        "Samples per mass_state_batch message (integration block)",
        bounds=(2, 1_000_000),
        read_only=True,
    ),
    _row(
        "initial_state",
        (1e-6, 0.0, 0.0, 0.0),
        _BOTH,
        "Initial x, y, vx, vy, case frame, at t = 0 and at each identification test start",
        unit="m, m, m/s, m/s",
        bounds=(-MAX_ABS_VALUE, MAX_ABS_VALUE),
        read_only=True,
    ),
    _row(
        "rate_source",
        "profile",
        _BOTH,
        "profile: follow angular_rate_profile; parameter: constant omega_z",
        read_only=True,
    ),
    _row(
        "omega_z",
        0.0,
        _BOTH,
        "Constant base rate when rate_source = parameter",
        unit="rad/s",
        bounds=(-1e7, 1e7),
    ),
    _row(
        "drive_amplitude",
        0.0,
        _BOTH,
        "Drive force per unit mass f: forced mode Fy/m = f sin(omega t + phi1), "
        "identify mode the amplitude of (28)",
        unit="m/s^2",
        bounds=(-1e9, 1e9),
    ),
    _row(
        "drive_omega",
        0.0,
        _BOTH,
        "Forced-mode drive frequency; 0 means omega_n",
        unit="rad/s",
        bounds=(0.0, 1e8),
    ),
    _row(
        "drive_phase",
        0.0,
        _BOTH,
        "Forced-mode drive phase phi1",
        unit="rad",
        bounds=(-100.0, 100.0),
    ),
    _row(
        "identify_omegas",
        (3.0, 4.0),
        _BOTH,
        "Identification test frequencies omega, one test each",
        unit="rad/s",
        bounds=(0.0, 1e8),
        read_only=True,
    ),
    _row(
        "identify_periods",
        0.0,
        _BOTH,
        "Forcing periods per identification test (the state is measured at its end); 0: from "
        "eps, twice the time the transient exp(-eps t/2) takes to fall 1e4x below the "
        "matching tolerance",
        bounds=(0.0, 1e6),
        read_only=True,
    ),
    _row(
        "duration",
        0.0,
        _SIM,
        "Simulated time to stop at; 0 runs until stopped (identify mode stops after its tests)",
        unit="s",
        bounds=(0.0, 1e9),
        read_only=True,
    ),
    # --- the closed-loop controller (modes ftr, whole_angle; docs/control.md) ---
    _row(
        "control_amplitude",
        1.0e-6,
        _BOTH,
        "Closed loop: set point of the drive amplitude (ftr) or of the pattern's sqrt(energy) "
        "(whole_angle)",
        unit="m",
        bounds=(1e-15, 1e3),
        read_only=True,
    ),
    _row(
        "control_samples_per_update",
        32,
        _BOTH,
        "Closed loop: samples per control interval (forces held as sinusoids over it)",
        bounds=(1, 1_000_000),
        read_only=True,
    ),
    _row(
        "control_bandwidth",
        0.0,
        _BOTH,
        "Closed loop: loop bandwidth omega_L; 0 = 2 % of the update rate",
        unit="rad/s",
        bounds=(0.0, 1e7),
        read_only=True,
    ),
    _row(
        "control_max_force",
        0.0,
        _BOTH,
        "Closed loop: force limit per axis per unit mass; 0 = what the drive from rest and "
        "the rate range need",
        unit="m/s^2",
        bounds=(0.0, 1e14),
        read_only=True,
    ),
    _row(
        "control_rate_range",
        0.0,
        _BOTH,
        "Closed loop: largest rate the ftr loop rebalances; 0 = 10 sqrt(eps omega_n)",
        unit="rad/s",
        bounds=(0.0, 1e7),
        read_only=True,
    ),
    _row(
        "control_theta0",
        0.0,
        _BOTH,
        "Closed loop, whole_angle: the pattern angle the loop starts from",
        unit="rad",
        bounds=(-1e3, 1e3),
        read_only=True,
    ),
    # --- error sources of sim_node, all off by default; names as the device presets' ---
    _row(
        "temperature",
        300.0,
        _BOTH,
        "Device temperature T: thermal noise level and, with the temperature coefficients, "
        "the simulated omega_n and eps (the estimator keeps the nominal ones)",
        unit="K",
        bounds=(1e-3, 1e4),
    ),
    _row(
        "mass",
        1e-9,
        _BOTH,
        "Proof mass m (model units in the paper preset), for the thermal noise",
        unit="kg",
        bounds=(1e-30, 1e6),
        read_only=True,
    ),
    _row(
        "thermal_noise",
        False,
        _BOTH,
        "Thermomechanical force noise of the fluctuation-dissipation theorem, one-sided PSD "
        "4 k_B T eps / m per axis, integrated exactly over each step (needs eps > 0); "
        "estimator_node: the forced mode's covariances carry its k_B T/(m omega_n^2)",
        read_only=True,
    ),
    _row(
        "noise_seed",
        0,
        _SIM,
        "Seed of the run's random streams, one per noise source (same parameters and seed: "
        "same batches, whatever DDS does and whatever the batch size)",
        bounds=(0, 2**31 - 1),
        read_only=True,
    ),
    _row(
        "pickoff_position_density",
        0.0,
        _BOTH,
        "White pick-off noise on x, y, two-sided density; 0 = off; estimator_node: the closed "
        "loops' covariances carry it",
        unit="m/sqrt(Hz)",
        bounds=(0.0, 1e6),
    ),
    _row(
        "pickoff_velocity_density",
        0.0,
        _BOTH,
        "White pick-off noise on vx, vy, two-sided density; 0 = off; estimator_node: the "
        "closed loops' covariances carry it",
        unit="m/s/sqrt(Hz)",
        bounds=(0.0, 1e9),
    ),
    _row(
        "adc_position_lsb",
        0.0,
        _SIM,
        "ADC step of the measured x, y; 0 = not quantized",
        unit="m",
        bounds=(0.0, 1e6),
    ),
    _row(
        "adc_velocity_lsb",
        0.0,
        _SIM,
        "ADC step of the measured vx, vy; 0 = not quantized",
        unit="m/s",
        bounds=(0.0, 1e9),
    ),
    _row(
        "adc_position_full_scale",
        0.0,
        _SIM,
        "ADC saturation of the measured x, y (+-); 0 = none",
        unit="m",
        bounds=(0.0, 1e9),
    ),
    _row(
        "adc_velocity_full_scale",
        0.0,
        _SIM,
        "ADC saturation of the measured vx, vy (+-); 0 = none",
        unit="m/s",
        bounds=(0.0, 1e12),
    ),
    _row(
        "pickoff_delay",
        0,
        _SIM,
        "Latency of the pick-off readout: the reading at sample k is of the state at sample "
        "k - pickoff_delay (before sample 0, of sample 0); 0 = none",
        unit="samples",
        bounds=(0, 1_000_000),
        read_only=True,
    ),
    _row(
        "drive_amplitude_noise",
        0.0,
        _SIM,
        "Relative drive amplitude noise (forced and identify modes), two-sided density; 0 = off",
        unit="1/sqrt(Hz)",
        bounds=(0.0, 1e3),
        read_only=True,
    ),
    _row(
        "drive_phase_noise",
        0.0,
        _SIM,
        "Drive phase noise (forced and identify modes), two-sided density; 0 = off",
        unit="rad/sqrt(Hz)",
        bounds=(0.0, 1e3),
        read_only=True,
    ),
    _row(
        "drive_noise_hold",
        256,
        _SIM,
        "Samples per drive-noise value (zero-order hold: white up to 1/(2 hold dt) Hz); hold "
        "interval j covers the steps into samples j*hold + 1 ... (j+1)*hold of the run",
        bounds=(1, 100_000_000),
        read_only=True,
    ),
    _row(
        "reference_temperature",
        300.0,
        _SIM,
        "Temperature T0 at which omega_n and eps hold",
        unit="K",
        bounds=(1e-3, 1e4),
        read_only=True,
    ),
    _row(
        "temperature_coeff_omega_n",
        0.0,
        _SIM,
        "a_w: omega_n(T) = omega_n (1 + a_w (T - T0)); silicon ~ -30e-6",
        unit="1/K",
        bounds=(-1.0, 1.0),
        read_only=True,
    ),
    _row(
        "temperature_coeff_eps",
        0.0,
        _SIM,
        "a_e: eps(T) = eps (1 + a_e (T - T0))",
        unit="1/K",
        bounds=(-1.0, 1.0),
        read_only=True,
    ),
    # --- sim_node's ROS side: outputs, clock, start and flow control ---
    _row(
        "decimation",
        32,
        _SIM,
        "Samples per output of mass_state / imu_truth (as the estimator's: sample k goes out "
        "when k % decimation == decimation // 2)",
        bounds=(1, 10_000_000),
    ),
    _row(
        "publish_clock",
        True,
        _SIM,
        "Publish /clock (sim is the time source); false with use_sim_time follows it",
        read_only=True,
    ),
    _row("frame_id", "gyro_link", _SIM, "frame_id of imu_truth and mass_state"),
    _row(
        "wait_for_subscribers",
        0,
        _SIM,
        "Start only when mass_state_batch has this many subscribers",
        bounds=_READERS,
    ),
    _row(
        "max_real_time_factor",
        0.0,
        _BOTH,
        "Pace the simulation to at most this many times wall-clock speed; 0 = as fast as "
        "possible (free-running runs must be bounded by duration or paced). estimator_node: "
        "publish each output at its own wall time at this pace; 0 = all of a batch's "
        "outputs at once, as it is processed",
        bounds=(0.0, 1e9),
    ),
    _row(
        "max_lead",
        0.0,
        _SIM,
        "Flow control: stay at most this far (simulation time) ahead of the last sample "
        "estimator_status reports; 0 = off",
        unit="s",
        bounds=(0.0, 1e9),
    ),
    _row(
        "knot_window",
        2.0,
        _SIM,
        "Profile contract: refuse (and count) a knot stamped more than this far ahead of the "
        "simulation time; above the block length, and above profile_node's lookahead + "
        "knot_spacing (4 lookaheads by default)",
        unit="s",
        bounds=(1e-9, 1e6),
    ),
    _row(
        "max_held_knots",
        200_000,
        _SIM,
        "Profile contract: most knots held ahead of the simulation; more are refused (and counted)",
        bounds=(2, 10_000_000),
    ),
    _row(
        "wait_for_monitors",
        0,
        _SIM,
        "Start only when imu_truth (and /clock, if published) have this many subscribers",
        bounds=_READERS,
    ),
    _row(
        "wait_for_state_subscribers",
        0,
        _SIM,
        "Start only when mass_state has this many subscribers (vibrogyro run: its recorder, "
        "so that it misses none)",
        bounds=_READERS,
    ),
    _row(
        "exit_when_done",
        True,
        _SIM,
        "Exit (code 0) once the run is done (duration reached, or identify mode's tests) and "
        "estimator_node and a recorder hold all of it; false: idle until stopped (vibrogyro "
        "run stops its nodes itself)",
    ),
    # --- estimator_node's own ---
    _row(
        "decimation",
        32,
        _EST,
        "Samples per output interval (>= half a period free, one period forced)",
        bounds=(1, 10_000_000),
    ),
    _row(
        "omega_z0",
        0.0,
        _EST,
        "Base rate at t = 0, needed for h0 of eq. (22); 0 = base at rest. A wrong value "
        "biases every later estimate: vibrogyro run sets it to the run's Omega_z(0) (the "
        "profile's first value) unless a file does; with ros2 launch, set it when the "
        "profile does not start at 0",
        unit="rad/s",
        bounds=(-1e7, 1e7),
    ),
    _row(
        "poly_degree",
        2,
        _EST,
        "Degree of the local polynomial rate model of the free estimator",
        bounds=(0, 4),
    ),
    _row(
        "angle_average",
        False,
        _EST,
        "Free modes: angle from every sample of the interval (efficient under pick-off noise) "
        "instead of eq. (8) at the reference sample",
    ),
    _row(
        "rate_fusion",
        False,
        _EST,
        "Free modes, with angle_average: rate from eq. (22) combined with the pattern's "
        "turning (isotropic resonator only)",
    ),
    _row(
        "lock_tolerance",
        1.0e-2,
        _EST,
        "Closed loop: the loop counts as locked while its relative amplitude error (and, ftr, "
        "the residual sense motion |X|/|Y|) stays below this and no force is clamped; "
        "unlocked estimates carry the unmeasured covariance",
        bounds=(1e-12, 1.0),
    ),
    _row("frame_id", "gyro_link", _EST, "frame_id of imu"),
    _row(
        "wait_for_imu_subscribers",
        0,
        _EST,
        "Hold the batches until imu has this many subscribers (vibrogyro run: its monitor "
        "and recorder, so that neither misses the first estimates: an Imu published before "
        f"the writer matched a reader never reaches it); at most {MAX_HELD_BATCHES} batches "
        "are held, then the estimates go out without them (a warning says so)",
        bounds=_READERS,
        read_only=True,
    ),
    # --- profile_node ---
    _row("profile", "sine", _PROFILE, f"Profile kind: {', '.join(PROFILE_KINDS)}"),
    _row(
        "value",
        0.0,
        _PROFILE,
        "constant: Omega_z; steps: Omega_z before the first step",
        unit="rad/s",
        bounds=(-1e7, 1e7),
    ),
    _row("amplitude", 1.0, _PROFILE, "sine/chirp amplitude", unit="rad/s", bounds=(-1e7, 1e7)),
    _row("frequency", 1.0, _PROFILE, "sine frequency", unit="Hz", bounds=(1e-9, 1e7)),
    _row("offset", 0.0, _PROFILE, "sine/chirp offset", unit="rad/s", bounds=(-1e7, 1e7)),
    _row("phase", 0.0, _PROFILE, "sine phase", unit="rad", bounds=(-100.0, 100.0)),
    _row("f0", 0.1, _PROFILE, "chirp start frequency", unit="Hz", bounds=(1e-9, 1e7)),
    _row("f1", 10.0, _PROFILE, "chirp end frequency", unit="Hz", bounds=(1e-9, 1e7)),
    _row("chirp_duration", 10.0, _PROFILE, "chirp sweep time", unit="s", bounds=(1e-9, 1e9)),
    _row("t_start", 0.0, _PROFILE, "ramp start time", unit="s", bounds=(0.0, 1e9)),
    _row("t_end", 1.0, _PROFILE, "ramp end time", unit="s", bounds=(0.0, 1e9)),
    _row("start", 0.0, _PROFILE, "ramp start rate", unit="rad/s", bounds=(-1e7, 1e7)),
    _row("end", 1.0, _PROFILE, "ramp end rate", unit="rad/s", bounds=(-1e7, 1e7)),
    _row("step_times", (), _PROFILE, "steps: step times", unit="s", bounds=(0.0, 1e9)),
    _row(
        "step_values", (), _PROFILE, "steps: rates from each step", unit="rad/s", bounds=(-1e7, 1e7)
    ),
    _row("table_file", "", _PROFILE, "table: CSV file 't, omega_z'"),
    _row("omega_x", 0.0, _PROFILE, "Constant Omega_x published", unit="rad/s", bounds=(-1e7, 1e7)),
    _row("omega_y", 0.0, _PROFILE, "Constant Omega_y published", unit="rad/s", bounds=(-1e7, 1e7)),
    _row(
        "knot_spacing",
        0.02,
        _PROFILE,
        "Knot grid of the published profile (simulation time)",
        unit="s",
        bounds=(1e-9, 1e6),
        read_only=True,
    ),
    _row(
        "lookahead",
        0.5,
        _PROFILE,
        "How far ahead of /clock knots are published (simulation time)",
        unit="s",
        bounds=(1e-9, 1e9),
    ),
    _row("frame_id", "gyro_link", _PROFILE, "header.frame_id of the knots"),
    _row(
        "wait_for_subscribers",
        1,
        _PROFILE,
        "Start publishing when angular_rate_profile has this many subscribers",
        bounds=_READERS,
    ),
    # --- recorder_node: fixed for the recording (a file cannot change while open) ---
    _row(
        "output",
        "recording.mcap",
        _RECORDER,
        "Path of the .mcap file to write (overwritten)",
        read_only=True,
    ),
    _row(
        "topics",
        RECORD_TOPICS,
        _RECORDER,
        "Topics to record: contract names or name:pkg/msg/Type",
        read_only=True,
    ),
    _row("compression", "none", _RECORDER, "Chunk compression: none, zstd or lz4", read_only=True),
    _row(
        "chunk_duration",
        1.0,
        _RECORDER,
        "Simulation seconds per chunk (a crash loses at most one)",
        unit="s",
        bounds=(1e-3, 3600.0),
        read_only=True,
    ),
    _row(
        "config_json",
        "{}",
        _RECORDER,
        "JSON object stored in the recording's 'vibrogyro' metadata record",
        read_only=True,
    ),
    # --- live_bridge: the Foxglove WebSocket server of a live view, on 127.0.0.1 ---
    _row(
        "port",
        8765,
        _LIVE,
        "TCP port of the Foxglove WebSocket server (127.0.0.1 only)",
        bounds=(1, 65535),
        read_only=True,
    ),
    _row(
        "topics",
        LIVE_TOPICS,
        _LIVE,
        "Topics to serve: contract names or name:pkg/msg/Type",
        read_only=True,
    ),
)


def node_parameters(node: str) -> tuple[Parameter, ...]:
    """The parameters ``node`` declares, in declaration order (ValueError for no such node)."""
    if node not in NODES:
        raise ValueError(f"node: one of {', '.join(NODES)}, got {node!r}")
    return tuple(p for p in TABLE if node in p.nodes)


def parameter(node: str, name: str) -> Parameter:
    """The row of ``name`` on ``node`` (KeyError if that node declares no such parameter)."""
    for p in node_parameters(node):
        if p.name == name:
            return p
    raise KeyError(f"{node} declares no parameter {name!r}")


def defaults(node: str) -> dict[str, Any]:
    """``{name: default}`` of the parameters ``node`` declares."""
    return {p.name: p.default for p in node_parameters(node)}


def ranges(params: Iterable[Parameter]) -> dict[str, tuple[float, float]]:
    """``{name: (lo, hi)}`` of the bounded ones (for :func:`.params.check_ranges`)."""
    return {p.name: (p.lo, p.hi) for p in params if p.lo is not None and p.hi is not None}


def value_range(node: str, name: str) -> tuple[float, float]:
    """``(lo, hi)`` of a bounded parameter of ``node`` (KeyError if unbounded or unknown)."""
    return ranges((parameter(node, name),))[name]
