"""The runner's own subscriber: what it receives of a run (:class:`Monitor`).

The runner follows the run through these subscriptions: ``/clock`` (progress, real-time
factor, latency), ``imu`` and ``imu_truth`` (the errors), ``estimator_status`` (when the run
is done), ``identification`` and ``recorder_status`` (when the recording is complete).
Wall times are ``time.monotonic``.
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
        self.clock.append((cv.stamp_seconds(m.clock), time.monotonic()))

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
        return imu_sub
