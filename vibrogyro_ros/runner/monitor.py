"""The runner's own subscriber: what it receives of a run (:class:`Monitor`), in flat memory.

The runner follows the run through these subscriptions: ``/clock`` (progress, real-time
factor, latency), ``imu`` and ``imu_truth`` (the errors), ``estimator_status`` (when the run
is done), ``identification`` and ``recorder_status`` (when the recording is complete),
``sim_status`` (the knots sim_node accepted and refused, and from which publisher), and in
the closed-loop modes ``loop_state`` (the loops' figures, by ``vibrogyro analyze``'s own
:class:`~vibrogyro_ros.core.closed_loop_stats.LoopStats`).
Wall times are ``time.monotonic``.

Everything is kept as streaming statistics, never as a list of messages, so the runner's
memory does not grow with the run: counters, the first and last ``/clock`` tick, the errors
against the truth (:class:`~vibrogyro_ros.core.error_stats.TruthPairer` and
:class:`~vibrogyro_ros.core.error_stats.ErrorTotals`, drained in blocks exactly as
``vibrogyro analyze`` drains them) and the Imu latency (:class:`LatencyHistogram`).
Only tests ask for the messages themselves (``keep_messages``).

Progress is simulation time (:meth:`Monitor.progress`): the newest ``/clock`` time, the
estimator's and the recorder's last sample. A re-sent ``/clock`` tick (sim_node's heartbeat
while it waits for knots) is a message but no progress, so a run that holds is reported
stalled after :func:`stall_limit` whatever still arrives.
"""

from __future__ import annotations

import math
import time
from collections import deque
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Imu
from std_msgs.msg import Float64MultiArray

from vibrogyro_ros import contract as ct
from vibrogyro_ros import conversions as cv
from vibrogyro_ros import loop_codec
from vibrogyro_ros.core.closed_loop_stats import LoopStats
from vibrogyro_ros.core.error_stats import Comparison, ErrorTotals, TruthPairer
from vibrogyro_ros.nodes.common import qos_profile

#: Latest Imu stamps waiting for their block's ``/clock`` tick (latency), at most.
MAX_WAITING_IMU = 4096
#: ``/clock`` ticks kept for the Imus still to come (they lag a few blocks), at most.
MAX_TICKS = 4096


class LatencyHistogram:
    """Median and percentiles of latencies (s) in fixed memory: log-spaced bins.

    ``BINS_PER_DECADE`` bins per factor 10 from ``LO`` to ``HI`` s (a bin is 0.23 % wide,
    below the three digits the summary prints); a latency at or under ``LO`` (also a
    negative one: an Imu taken before its tick) counts in the first bin, one over ``HI``
    in the last.
    """

    LO = 1e-6
    HI = 1e3
    BINS_PER_DECADE = 1000

    def __init__(self) -> None:
        decades = math.log10(self.HI / self.LO)
        self.counts = np.zeros(round(decades * self.BINS_PER_DECADE) + 1, dtype=np.int64)
        self.n = 0

    def add(self, latency: float) -> None:
        """Count one latency (s)."""
        if not math.isfinite(latency):
            return
        x = max(latency, self.LO)
        i = min(int(math.log10(x / self.LO) * self.BINS_PER_DECADE), self.counts.size - 1)
        self.counts[i] += 1
        self.n += 1

    def quantile(self, q: float) -> float:
        """The ``q``-quantile (0..1), as the geometric middle of its bin (NaN when empty)."""
        if self.n == 0:
            return math.nan
        k = int(np.searchsorted(np.cumsum(self.counts), max(1, math.ceil(q * self.n))))
        return float(self.LO * 10.0 ** ((k + 0.5) / self.BINS_PER_DECADE))


#: A run is reported stalled after this many wall seconds without progress at least.
STALL_MIN_S = 60.0


def stall_limit(timeout: float) -> float:
    """Wall seconds without progress after which a run is reported stalled."""
    return max(STALL_MIN_S, 0.1 * timeout)


@dataclass
class Monitor:
    """What the runner's subscriber saw, as counters and streaming statistics.

    ``settle``: the errors count estimates stamped ``settle`` s or more after the first
    finite truth sample (:func:`~vibrogyro_ros.core.error_stats.compare`'s window).
    ``keep_messages`` (tests only, memory grows with the run): also keep every Imu message
    (:attr:`imu_msgs`) and the ``(stamp ns, Ωz, angle)`` rows of ``imu`` and ``imu_truth``
    (:attr:`imu_rows`, :attr:`truth_rows`; :func:`~vibrogyro_ros.conversions.imu_rate_angle`).
    """

    settle: float = 0.0
    keep_messages: bool = False
    imu_count: int = 0
    truth_count: int = 0
    clock_count: int = 0
    first_clock: tuple[float, float] | None = None  # (sim t, wall) of the first tick
    last_clock_t: float | None = None  # newest /clock time (re-sent ticks do not move it)
    status: dict[str, str] = field(default_factory=dict)
    identification: dict[str, dict[str, str]] = field(default_factory=dict)
    recorder: dict[str, str] = field(default_factory=dict)  # latest recorder_status values
    sim: dict[str, str] = field(default_factory=dict)  # latest sim_status values
    loop: LoopStats | None = None  # closed-loop modes: the loop states' figures
    last_msg_wall: float = 0.0
    latency: LatencyHistogram = field(default_factory=LatencyHistogram)
    imu_msgs: list[Any] = field(default_factory=list)  # raw Imu, when keep_messages
    imu_rows: list[tuple[int, float, float]] = field(default_factory=list)
    truth_rows: list[tuple[int, float, float]] = field(default_factory=list)
    _pairer: TruthPairer = field(default_factory=TruthPairer)
    _totals: ErrorTotals = field(default_factory=ErrorTotals)
    _ticks: deque[tuple[float, float]] = field(
        default_factory=lambda: deque(maxlen=MAX_TICKS)
    )  # (sim t, wall), ticks no Imu received has passed yet
    _waiting: deque[tuple[float, float]] = field(default_factory=deque)  # (stamp s, recv)
    _final: Comparison | None = None

    def on_imu(self, m: Imu) -> None:
        """An estimate."""
        row = cv.imu_rate_angle(m)
        self.last_msg_wall = now = time.monotonic()
        self.imu_count += 1
        self._pairer.pending.append(cv.imu_reading(m, row))
        if len(self._pairer.pending) >= self._pairer.BLOCK:
            self._consume(final=False)
        self._latency_of(row[0] * 1e-9, now)
        if self.keep_messages:
            self.imu_msgs.append(m)
            self.imu_rows.append(row)

    def on_truth(self, m: Imu) -> None:
        """A truth sample."""
        row = cv.imu_rate_angle(m)
        self.truth_count += 1
        self._pairer.add_truth(cv.imu_reading(m, row))
        if self.keep_messages:
            self.truth_rows.append(row)

    def on_clock(self, m: Clock) -> None:
        """A ``/clock`` tick, stamped with its arrival."""
        t, wall = cv.stamp_seconds(m.clock), time.monotonic()
        self.clock_count += 1
        if self.first_clock is None:
            self.first_clock = (t, wall)
        if self.last_clock_t is None or t > self.last_clock_t:
            self.last_clock_t = t
        self._ticks.append((t, wall))
        # Imus that came before their block's tick: their latency is measured from it
        while self._waiting and self._waiting[0][0] <= t + 1e-12:
            _, recv = self._waiting.popleft()
            self.latency.add(recv - wall)

    def on_sim(self, m: DiagnosticArray) -> None:
        """sim_node's latest status."""
        for st in m.status:
            self.sim = cv.diagnostic_values(st)

    def progress(self) -> tuple[float | None, str, str, str]:
        """The run's progress in simulation time: it changes only when the run moves on.

        The newest ``/clock`` time, the estimator's last sample, the recorder's count of
        messages written (its progress once the simulation is done) and the knots sim_node
        received (a run waiting for a profile at its start is waiting, not stalled).
        """
        return (
            self.last_clock_t,
            self.status.get("last_t", ""),
            self.recorder.get("messages", ""),
            self.sim.get("knots_accepted", ""),
        )

    def _latency_of(self, stamp: float, recv: float) -> None:
        """Latency of an Imu: from the first tick at or after its stamp (its block's)."""
        ticks = self._ticks
        while ticks and ticks[0][0] < stamp - 1e-12:
            ticks.popleft()  # stamps increase: no later Imu needs an earlier tick
        if ticks:
            self.latency.add(recv - ticks[0][1])
        elif len(self._waiting) < MAX_WAITING_IMU:
            self._waiting.append((stamp, recv))

    def _consume(self, *, final: bool) -> None:
        pairs = self._pairer.drain(final=final)
        if pairs is not None:
            assert self._pairer.first_t is not None  # (pairs need a truth sample)
            self._totals.add(pairs, from_t=self._pairer.first_t + self.settle)

    def comparison(self) -> Comparison:
        """The errors of every estimate received against the truth (the run's end: final)."""
        if self._final is None:
            if self._pairer.first_t is not None:
                self._consume(final=True)
            first = self._pairer.first_t if self._pairer.first_t is not None else 0.0
            self._final = Comparison(
                totals=self._totals,
                from_t=first + self.settle,
                unmatched=self._pairer.unmatched,
                nonfinite_truth=self._pairer.nonfinite_truth,
                truth_rate_max_abs=self._pairer.rate_max_abs,
            )
        return self._final

    def on_status(self, m: DiagnosticArray) -> None:
        """The estimator's latest status."""
        for st in m.status:
            self.status = cv.diagnostic_values(st)

    def on_identification(self, m: DiagnosticArray) -> None:
        """Identification results, by status name."""
        for st in m.status:
            self.identification[st.name] = cv.diagnostic_values(st)

    def on_loop(self, raw: bytes) -> None:
        """A ``loop_state`` message (serialized): its rows into the loop's figures."""
        if self.loop is not None:
            self.loop.add(loop_codec.decode(raw))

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
        if self.loop is not None:
            node.create_subscription(
                Float64MultiArray, ct.LOOP_STATE.name, self.on_loop,
                qos_profile(ct.LOOP_STATE.qos), raw=True,
            )  # fmt: skip
        return imu_sub
