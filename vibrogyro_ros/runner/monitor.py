"""The runner's own subscriber: what it receives of a run (:class:`Monitor`).

The runner follows the run through these subscriptions: ``/clock`` (progress, real-time
factor, latency), ``imu`` and ``imu_truth`` (the errors), ``estimator_status`` (when the run
is done), ``identification`` and ``recorder_status`` (when the recording is complete),
``sim_status`` (the knots sim_node accepted and refused, and from which publisher).
Wall times are ``time.monotonic``.

Progress is simulation time (:meth:`Monitor.progress`): the newest ``/clock`` time, the
estimator's and the recorder's last sample. A re-sent ``/clock`` tick (sim_node's heartbeat
while it waits for knots) is a message but no progress, so a run that holds is reported
stalled after :func:`stall_limit` whatever still arrives.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Imu

from vibrogyro_ros import contract as ct
from vibrogyro_ros import conversions as cv
from vibrogyro_ros.core.error_stats import Reading
from vibrogyro_ros.nodes.common import qos_profile

#: A run is reported stalled after this many wall seconds without progress at least.
STALL_MIN_S = 60.0


def stall_limit(timeout: float) -> float:
    """Wall seconds without progress after which a run is reported stalled."""
    return max(STALL_MIN_S, 0.1 * timeout)


@dataclass
class Monitor:
    """What the runner's subscriber saw.

    ``imu`` rows are ``(stamp ns, Ωz, angle, wall time received)``, ``truth`` rows
    ``(stamp ns, Ωz, angle)`` (:func:`~vibrogyro_ros.conversions.imu_rate_angle`); the
    ``*_readings`` are the same messages as the error comparison takes them
    (:func:`~vibrogyro_ros.conversions.imu_reading`).
    """

    imu: list[tuple[int, float, float, float]] = field(default_factory=list)
    truth: list[tuple[int, float, float]] = field(default_factory=list)
    imu_readings: list[Reading] = field(default_factory=list)
    truth_readings: list[Reading] = field(default_factory=list)
    clock: list[tuple[float, float]] = field(default_factory=list)
    status: dict[str, str] = field(default_factory=dict)
    identification: dict[str, dict[str, str]] = field(default_factory=dict)
    recorder: dict[str, str] = field(default_factory=dict)  # latest recorder_status values
    sim: dict[str, str] = field(default_factory=dict)  # latest sim_status values
    clock_max: float = -1.0  # newest /clock time (re-sent ticks do not move it)
    last_msg_wall: float = 0.0
    keep_messages: bool = False
    imu_msgs: list[Any] = field(default_factory=list)  # raw Imu, when keep_messages

    def on_imu(self, m: Imu) -> None:
        """An estimate."""
        ns, w, a = row = cv.imu_rate_angle(m)
        self.last_msg_wall = time.monotonic()
        self.imu.append((ns, w, a, self.last_msg_wall))
        self.imu_readings.append(cv.imu_reading(m, row))
        if self.keep_messages:
            self.imu_msgs.append(m)

    def on_truth(self, m: Imu) -> None:
        """A truth sample."""
        row = cv.imu_rate_angle(m)
        self.truth.append(row)
        self.truth_readings.append(cv.imu_reading(m, row))

    def on_clock(self, m: Clock) -> None:
        """A ``/clock`` tick, stamped with its arrival."""
        t = cv.stamp_seconds(m.clock)
        self.clock.append((t, time.monotonic()))
        self.clock_max = max(self.clock_max, t)

    def on_sim(self, m: DiagnosticArray) -> None:
        """sim_node's latest status."""
        for st in m.status:
            self.sim = cv.diagnostic_values(st)

    def progress(self) -> tuple[float, str, str, str]:
        """The run's progress in simulation time: it changes only when the run moves on.

        The newest ``/clock`` time, the estimator's last sample, the recorder's count of
        messages written (its progress once the simulation is done) and the knots sim_node
        received (a run waiting for a profile at its start is waiting, not stalled).
        """
        return (
            self.clock_max,
            self.status.get("last_t", ""),
            self.recorder.get("messages", ""),
            self.sim.get("knots_accepted", ""),
        )

    def on_status(self, m: DiagnosticArray) -> None:
        """The estimator's latest status."""
        for st in m.status:
            self.status = cv.diagnostic_values(st)

    def on_identification(self, m: DiagnosticArray) -> None:
        """Identification results, by status name."""
        for st in m.status:
            self.identification[st.name] = cv.diagnostic_values(st)

    def on_recorder(self, m: DiagnosticArray) -> None:
        """The recorder's latest status."""
        for st in m.status:
            self.recorder = cv.diagnostic_values(st)

    def subscribe(self, node: Any) -> Any:
        """Create the subscriptions on ``node``; returns the ``imu`` one.

        ``/clock`` is reliable and deep (every tick counts for the real-time factor and the
        latency) and created first: the executor takes ready subscriptions in creation
        order, so a tick waiting beside the Imu of its block is stamped before it.
        """
        every = qos_profile(ct.OUTPUT)
        latched = qos_profile(ct.LATCHED)
        node.create_subscription(Clock, ct.CLOCK_TOPIC.name, self.on_clock, every)
        imu_sub = node.create_subscription(Imu, ct.IMU.name, self.on_imu, every)
        node.create_subscription(Imu, ct.IMU_TRUTH.name, self.on_truth, every)
        node.create_subscription(DiagnosticArray, ct.ESTIMATOR_STATUS.name, self.on_status, latched)
        node.create_subscription(
            DiagnosticArray, ct.IDENTIFICATION.name, self.on_identification, latched
        )
        node.create_subscription(
            DiagnosticArray, ct.RECORDER_STATUS.name, self.on_recorder, latched
        )
        node.create_subscription(
            DiagnosticArray, ct.SIM_STATUS.name, self.on_sim, qos_profile(ct.SIM_STATUS.qos)
        )
        return imu_sub
