"""estimator_node's output pacing: when each output of a paced run goes out, in wall time.

Pure Python (no rclpy), like :mod:`vibrogyro_ros.nodes.flow`. One batch yields about ten
``imu`` at once; published together they arrive as a burst that a sensor-data reader
(best effort, depth 5) cannot hold and that ``ros2 topic hz`` reads as a lower rate. When
the run is paced (``max_real_time_factor`` > 0, as sim_node's), each output is due at its
own time instead: the first one at once, every later one ``(stamp - first stamp) / rtf``
of wall time after it plus :data:`MARGIN_S`, so batches that arrive a little late still
leave evenly. Outputs that are late (the process was not scheduled in time) catch up at
most :data:`CATCH_UP` times faster than their pace rather than all at once
(:meth:`OutputPacer.send_time`); when they fall more than :data:`MAX_LATE_S` behind (a
stalled machine), the schedule restarts from the late one. Only the wall time of
publication changes: stamps and values are the estimator's.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

#: Wall seconds every paced output waits beyond its schedule (absorbs batch arrival jitter).
MARGIN_S = 0.02
#: A paced output this late (wall seconds) restarts the schedule: a machine that stalled
#: for longer than this is not caught up with (the catch-up would last as long).
MAX_LATE_S = 1.0
#: Late outputs leave at most this many times faster than their pace.
CATCH_UP = 2.0


@dataclass
class OutputPacer:
    """Wall-time deadlines of outputs by their stamps at ``rtf`` × wall-clock speed."""

    rtf: float
    _anchor: tuple[float, float] | None = None  # (stamp, wall) of the schedule's origin
    _sent: tuple[float, float] | None = None  # (stamp, wall) of the last output sent

    def __post_init__(self) -> None:
        if not (math.isfinite(self.rtf) and self.rtf > 0.0):
            raise ValueError(f"max_real_time_factor: must be finite and > 0, got {self.rtf!r}")

    def deadline(self, stamp: float, now: float) -> float:
        """Wall time (s, the caller's clock) at which the output stamped ``stamp`` is due."""
        if self._anchor is None:
            self._anchor = (stamp, now)
        s0, w0 = self._anchor
        due = w0 + (stamp - s0) / self.rtf + MARGIN_S
        if now - due > MAX_LATE_S:
            self._anchor = (stamp, now)
            due = now + MARGIN_S
        return due

    def send_time(self, due: float, stamp: float) -> float:
        """When the output due at ``due`` may leave, catching up at a bounded rate.

        Not sooner after the last one's scheduled time than its stamp spacing at
        :data:`CATCH_UP` × the pace (a rate limit in scheduled time, see :meth:`sent`).
        """
        if self._sent is None:
            return due
        s_last, w_last = self._sent
        return max(due, w_last + (stamp - s_last) / (self.rtf * CATCH_UP))

    def sent(self, stamp: float, at: float) -> None:
        """Record that the output stamped ``stamp`` left, as scheduled for ``at``.

        The scheduled time, not the moment the timer woke: a process woken late sends what
        came due meanwhile at once (a few outputs), rather than one per wake-up, which
        under load fell further behind at every output.
        """
        self._sent = (stamp, at)
