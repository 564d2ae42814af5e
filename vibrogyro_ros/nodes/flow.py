"""sim_node's flow control and /clock heartbeat: when to publish, on times and counts only.

Pure Python (no rclpy), so the policy is tested without DDS; the node feeds it the reader
counts, the wall time since its first block and the consumer's reported progress. The wall
clock only limits the pace: it never enters the data.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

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
