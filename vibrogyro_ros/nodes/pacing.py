"""estimator_node's output pacing: when each output of a paced run goes out, in wall time.

Pure Python (no rclpy), like :mod:`vibrogyro_ros.nodes.flow`. One batch yields about ten
``imu`` at once; published together they arrive as a burst that a sensor-data reader
(best effort, depth 5) cannot hold and that ``ros2 topic hz`` reads as a lower rate. When
the run is paced (``max_real_time_factor`` > 0, as sim_node's), each output is due at its
own time instead: the first one at once, every later one ``(stamp - first stamp) / rtf``
of wall time after it plus :data:`MARGIN_S`, so batches that arrive a little late still
leave evenly. When the outputs fall more than :data:`MAX_LATE_S` behind (a stalled
machine), the schedule restarts from the late one rather than flushing the backlog at
once. Only the wall time of publication changes: stamps and values are the estimator's.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

#: Wall seconds every paced output waits beyond its schedule (absorbs batch arrival jitter).
MARGIN_S = 0.02
#: A paced output this late (wall seconds) restarts the schedule.
MAX_LATE_S = 0.25


@dataclass
class OutputPacer:
    """Wall-time deadlines of outputs by their stamps at ``rtf`` × wall-clock speed."""

    rtf: float
    _anchor: tuple[float, float] | None = None  # (stamp, wall) of the schedule's origin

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
