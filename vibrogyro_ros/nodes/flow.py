"""sim_node's flow control and /clock heartbeat: when to publish, on times and counts only.

Pure Python (no rclpy), so the policy is tested without DDS; the node feeds it the reader
counts, the wall time since its first block, the estimator's reported progress and the
recorders' (:class:`RecorderProgress`, from ``recorder_status``). The wall clock only
limits the pace: it never enters the data.

Back-pressure from a recorder: a recorder reports, per topic it records, how many messages
it has written (``count:<topic>``) and the time of the last (``last_t:<topic>``). The
simulator keeps the batches within ``max_lead`` of the slowest of the estimator and the
recorders, and, on every topic it publishes, at most a limit of messages published and not
yet written (:func:`recorder_backlog`; the estimator's ``imu`` counted as its status reports
them, :func:`estimator_published`): :data:`~vibrogyro_ros.contract.RECORDER_BACKLOG`,
or half the publisher's history where it is shorter (``/clock``: 100), since a stalled
recorder process acknowledges nothing and a KEEP_LAST writer drops what it cannot keep.
A recorder that cannot keep up (disk, CPU) therefore slows the run instead of losing
messages: a reliable publisher's KEEP_LAST history and a reader's queue only evict what is
more than their depth behind.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field

from vibrogyro_ros.contract import RECORDER_BACKLOG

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
    time (0 = no limit). The consumer is the slowest of the estimator and the recorders
    that record the batches; and no topic may have more messages published and not yet
    written by a recorder than its limit (``backlog`` > 0; see the module docstring). The wall clock
    only limits the pace; it never enters the data.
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
        recorder_t: float | None = None,
        backlog: int = 0,
    ) -> bool:
        """Whether the next block may go out.

        ``wall_elapsed`` is the wall time since the first block (None before it),
        ``consumer_t`` the estimator's last reported time (None: none yet, taken as 0),
        ``monitor_readers`` the fewest readers of the monitored topics, ``state_readers``
        those of ``mass_state``; ``recorder_t`` the slowest recorder's last written batch
        sample (:func:`recorder_time`; None: no recorder records the batches) and
        ``backlog`` what :func:`recorder_backlog` gives with the next block counted (> 0:
        over a topic's limit).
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
        if backlog > 0:
            return False
        lead = self.max_lead
        consumer = 0.0 if consumer_t is None else consumer_t
        if recorder_t is not None:
            consumer = min(consumer, recorder_t)
        return lead <= 0.0 or sim_t - consumer <= lead


@dataclass(frozen=True)
class RecorderProgress:
    """What one recorder reported: messages written and last log time (s), per topic.

    A topic it records but has not written yet counts 0 messages (and has no time).
    ``publishers``: the writers its subscription of each topic has matched.
    """

    counts: dict[str, int] = field(default_factory=dict)
    last_t: dict[str, float] = field(default_factory=dict)
    publishers: dict[str, int] = field(default_factory=dict)


def recorder_progress(values: Mapping[str, str]) -> RecorderProgress:
    """Parse a ``recorder_status``'s values (``count:``, ``last_t:``, ``publishers:<topic>``).

    Raises ValueError naming the key of a count that is not an integer >= 0 or a time
    that is not a finite number.
    """
    counts: dict[str, int] = {}
    last_t: dict[str, float] = {}
    publishers: dict[str, int] = {}
    for key, raw in values.items():
        kind, sep, topic = key.partition(":")
        if not sep or kind not in ("count", "last_t", "publishers"):
            continue
        try:
            if kind == "last_t":
                t = float(raw)
                if not math.isfinite(t):
                    raise ValueError
                last_t[topic] = t
            else:
                n = int(raw)
                if n < 0:
                    raise ValueError
                (counts if kind == "count" else publishers)[topic] = n
        except ValueError:
            raise ValueError(f"{key}: not a valid {kind}: {raw!r}") from None
    return RecorderProgress(counts=counts, last_t=last_t, publishers=publishers)


def recorder_backlog(
    published: Mapping[str, int],
    recorders: Iterable[RecorderProgress],
    next_block: Mapping[str, int] | None = None,
    limits: Mapping[str, int] | None = None,
) -> int:
    """How far the worst topic would be over its limit with the next block (> 0: wait).

    Per ``published`` topic (messages sent so far) that a recorder records: sent − written +
    the next block's, less the topic's limit (``limits``, else
    :data:`~vibrogyro_ros.contract.RECORDER_BACKLOG`). A topic every recorder has written
    completely never counts, so that a block with more outputs than the limit still goes
    out (alone). 0 when nothing is over.
    """
    worst = 0
    nxt = next_block or {}
    lim = limits or {}
    for rec in recorders:
        for topic, sent in published.items():
            written = rec.counts.get(topic)
            if written is None or written >= sent:
                continue
            over = sent - written + nxt.get(topic, 0) - lim.get(topic, RECORDER_BACKLOG)
            worst = max(worst, over)
    return worst


def estimator_published(values: Mapping[str, str] | None, imu_topic: str) -> dict[str, int]:
    """The estimator's ``imu`` messages published (``imu_published`` of its status), by topic.

    The recorders' backlog counts them as it counts sim_node's own topics: the estimator's
    outputs are the run's too, and an unpaced estimator publishes a batch's at once. ``{}``
    without a status or a valid count.
    """
    try:
        n = int((values or {}).get("imu_published", ""))
    except ValueError:
        return {}
    return {imu_topic: n} if n >= 0 else {}


def recorder_time(topic: str, recorders: Iterable[RecorderProgress]) -> float | None:
    """The slowest recorder's last written time (s) on ``topic`` (0 before its first).

    None when no recorder records ``topic``.
    """
    times = [rec.last_t.get(topic, 0.0) for rec in recorders if topic in rec.counts]
    return min(times) if times else None


def heartbeat_due(*, last_sent: float, now: float) -> bool:
    """Whether the last /clock tick (sent at wall time ``last_sent``) is due to be re-sent."""
    return now - last_sent >= CLOCK_HEARTBEAT_S
