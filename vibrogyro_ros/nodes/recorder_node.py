"""ROS 2 node that records topics to one MCAP file in the rosbag2 layout.

A thin shell: it subscribes to each configured topic *raw* (the serialized CDR bytes the
publisher sent, never re-serialized) and hands them to a
:class:`~vibrogyro_ros.mcap_io.writer.RecordingWriter`. On SIGINT/SIGTERM the spin ends
and :meth:`RecorderNode.close` finishes the file (last chunk, index, summary, footer) with
every message received — including those still queued in the subscriptions when the
signal came, which are taken first; after a SIGKILL the chunks already closed are on disk
(see docs/mcap.md for recovery).

Its parameters (``output``, ``topics``, ``compression``, ``chunk_duration``,
``config_json``) are the parameter table's (:mod:`vibrogyro_ros.core.parameters`).

Publishes ``recorder_status`` (diagnostic_msgs/DiagnosticArray, reliable transient-local,
at most every ``STATUS_PERIOD_S`` of wall time, when something changed): ``messages`` and,
per recorded topic, ``count:<topic>`` (messages written, 0 included), ``last_t:<topic>``
(latest log time written, simulation seconds; the last sample for ``mass_state_batch``)
and ``publishers:<topic>`` (writers the subscription has matched). It is the recorder's
progress report: sim_node waits for it as it waits for the estimator's
(:mod:`vibrogyro_ros.nodes.flow`), so a recorder that cannot keep up slows the run and
loses nothing. Its subscriptions are reliable and deeper than what the simulator lets be
in flight (:data:`~vibrogyro_ros.contract.RECORDER_BACKLOG`), so nothing is evicted.
"""

from __future__ import annotations

import contextlib
import json
import signal
import sys
import time
from dataclasses import dataclass
from errno import errorcode
from typing import Any

import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.clock import Clock, ClockType
from rclpy.context import Context
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    QoSProfile,
    ReliabilityPolicy,
)
from rclpy.signals import SignalHandlerOptions

from vibrogyro_ros.allocator import tune_allocator
from vibrogyro_ros.contract import CLOCK_TOPIC, RECORDER_BACKLOG, RECORDER_STATUS, QosSpec
from vibrogyro_ros.core.parameters import node_parameters
from vibrogyro_ros.mcap_io.topics import TopicSpec, message_class, parse_topics
from vibrogyro_ros.mcap_io.writer import RecordingWriter, WriterOptions
from vibrogyro_ros.nodes.common import declare_all, publisher, qos_profile, read_values

#: Exit code of a recording whose file could not be written (disk full, I/O error): what was
#: written up to the fault is on disk, for ``vibrogyro mcap recover``.
EXIT_WRITE_FAILED = 3
#: Subscription queue depth: twice what sim_node lets be in flight per topic, so that no
#: message is evicted before it is written.
QUEUE_DEPTH = 2 * RECORDER_BACKLOG
#: Wall-clock period of ``recorder_status`` (published only when something changed): the
#: simulator's back-pressure waits on it, so it is short against a batch's wall time.
STATUS_PERIOD_S = 0.01
#: Most messages of one subscription written in one executor round (see ``_writer_callback``).
TAKE_MAX = 256


def subscription_qos(spec: QosSpec) -> QoSProfile:
    """QoS that matches a publisher offering ``spec`` and loses nothing it can avoid.

    Reliable (unless ``spec`` is best effort) and at least :data:`QUEUE_DEPTH` deep. (A
    clock is also read best effort, by a second subscription: see ``RecorderNode._open``.)
    """
    best_effort = spec.reliability == "best_effort"
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=max(QUEUE_DEPTH, spec.depth),
        reliability=ReliabilityPolicy.BEST_EFFORT if best_effort else ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL
        if spec.durability == "transient_local"
        else DurabilityPolicy.VOLATILE,
    )


def status_message(
    stats: dict[str, tuple[int, int]],
    name: str,
    publishers: dict[str, int] | None = None,
    topics: tuple[str, ...] = (),
) -> DiagnosticArray:
    """``recorder_status``: per topic ``count:<topic>`` and ``last_t:<topic>`` (sim s).

    ``topics`` not yet written count 0 (a recorder that records a topic says so before
    its first message: the back-pressure counts on it).

    ``publishers:<topic>`` is the number of writers each subscription has matched: the
    reader's side of discovery, which a runner waits for before the first sample is sent
    (a volatile reader that matches a writer late starts from its next sample).
    """
    values = [KeyValue(key="messages", value=str(sum(n for n, _ in stats.values())))]
    for topic in sorted(set(topics) - set(stats)):
        values.append(KeyValue(key=f"count:{topic}", value="0"))
    for topic, (n, last) in sorted(stats.items()):
        values.append(KeyValue(key=f"count:{topic}", value=str(n)))
        values.append(KeyValue(key=f"last_t:{topic}", value=repr(last * 1e-9)))
    for topic, count in sorted((publishers or {}).items()):
        values.append(KeyValue(key=f"publishers:{topic}", value=str(count)))
    msg = DiagnosticArray()
    msg.status = [
        DiagnosticStatus(
            level=DiagnosticStatus.OK, name="recorder", hardware_id=name, values=values
        )
    ]
    return msg


#: The recorder's parameters: its rows of the parameter table (all read-only: a file cannot
#: change while open).
RECORDER_PARAMS = node_parameters("recorder_node")


@dataclass(frozen=True, kw_only=True)
class RecorderSetup:
    """What the recorder's parameters ask for, checked: the file, its topics and options."""

    output: str
    topics: tuple[TopicSpec, ...]
    options: WriterOptions
    config: dict[str, Any]


def recorder_setup(values: dict[str, Any]) -> RecorderSetup:
    """Check the recorder's parameter values (ValueError naming the parameter).

    ``values`` as :func:`~vibrogyro_ros.nodes.common.read_values` gives them: in range.
    """
    try:
        config = json.loads(values["config_json"])
    except json.JSONDecodeError as exc:
        raise ValueError(f"config_json: not valid JSON: {exc}") from None
    if not isinstance(config, dict):
        raise ValueError("config_json: must be a JSON object")
    topics = [str(t) for t in values["topics"]]
    options = WriterOptions(
        compression=values["compression"], chunk_duration=float(values["chunk_duration"])
    )
    recorder = {
        "output": values["output"],
        "topics": topics,
        "compression": options.compression,
        "chunk_duration": options.chunk_duration,
    }
    return RecorderSetup(
        output=values["output"],
        topics=tuple(parse_topics(topics)),
        options=options,
        config={**config, "recorder": recorder},
    )


class RecorderNode(Node):
    """Records raw messages of the configured topics to an MCAP file."""

    def __init__(self, *, context: Context | None = None, **kwargs: Any) -> None:
        super().__init__("recorder", context=context, **kwargs)
        self._failed = False
        declare_all(self, RECORDER_PARAMS)
        setup = recorder_setup(read_values(self, RECORDER_PARAMS))
        self._open(setup)

    def _open(self, setup: RecorderSetup) -> None:
        try:
            self._writer = RecordingWriter(setup.output, options=setup.options, config=setup.config)
        except OSError as exc:
            raise WriteFailedError(setup.output, exc) from None
        # What has been written, for a runner that must not stop the producers before the
        # recorder has caught up (reliable repairs die with the publisher's process).
        self._status_pub = publisher(
            self, DiagnosticArray, RECORDER_STATUS.name, qos_profile(RECORDER_STATUS.qos)
        )
        self._status_sent: tuple[int, dict[str, int]] | None = None
        self._subs: dict[str, Any] = {}
        self._best_effort_subs: dict[str, Any] = {}
        self.create_timer(
            STATUS_PERIOD_S, self._publish_status, clock=Clock(clock_type=ClockType.STEADY_TIME)
        )
        for spec in setup.topics:
            resolved = self.resolve_topic_name(spec.name)
            self._writer.add_channel(resolved, spec.type_name, qos=spec.qos)
            self._subs[resolved] = self.create_subscription(
                message_class(spec.type_name),
                spec.name,
                self._writer_callback(resolved),
                subscription_qos(spec.qos),
                raw=True,
            )
            if spec.type_name == CLOCK_TOPIC.type_name:
                self._add_best_effort_clock(resolved, spec)

    def _add_best_effort_clock(self, topic: str, spec: TopicSpec) -> None:
        """A clock is read reliably and best effort: the second writes only without the first.

        A reliable reader gets sim_node's ticks with repairs (read best effort alone, the
        ticks in flight were lost whenever the recorder stalled), but matches no best-effort
        clock source (a bag player, rclpy's own time source conventions); the best-effort
        reader matches both, so its messages are written only while the reliable one has
        no publisher (else each tick would be written twice).
        """
        reliable = self._subs[topic]
        write = self._writer.write

        def on_best_effort(data: bytes) -> None:
            if reliable.get_publisher_count() == 0:
                write(topic, data)

        self._best_effort_subs[topic] = self.create_subscription(
            message_class(spec.type_name),
            spec.name,
            on_best_effort,
            subscription_qos(QosSpec(depth=spec.qos.depth, reliability="best_effort")),
            raw=True,
        )

    def _writer_callback(self, topic: str) -> Any:
        write = self._writer.write
        subs = self._subs

        def on_message(data: bytes) -> None:
            # The messages waiting behind this one are taken here, up to TAKE_MAX, rather
            # than one per executor round: a round costs tens of µs, more than writing a
            # small message, so a flood of decimated outputs is written at the writer's
            # rate; the other topics' turn still comes after at most TAKE_MAX.
            sub = subs[topic]
            try:
                write(topic, data)
                for _ in range(TAKE_MAX - 1):
                    with sub.handle:
                        got = sub.handle.take_message(sub.msg_type, sub.raw)
                    if got is None:
                        break
                    write(topic, got[0])
            except OSError as exc:
                self._failed = True
                raise WriteFailedError(self._writer.path, exc) from None

        return on_message

    def _publish_status(self) -> None:
        publishers = {t: s.get_publisher_count() for t, s in self._subs.items()}
        for t, s in self._best_effort_subs.items():
            publishers[t] = max(publishers[t], s.get_publisher_count())
        now = (self._writer.message_count, publishers)
        if self._status_sent == now:
            return
        self._status_sent = now
        self._status_pub.publish(
            status_message(
                self._writer.topic_stats(), self.get_name(), publishers, tuple(self._subs)
            )
        )

    @property
    def message_count(self) -> int:
        """Messages written so far."""
        return self._writer.message_count

    def close(self) -> None:
        """Finish the recording (idempotent); after a write failure only close the file."""
        if self._failed:
            # the buffered tail cannot be written either; the file closes all the same
            with contextlib.suppress(OSError):
                self._writer.abort()
            return
        try:
            self._writer.close()
        except OSError as exc:
            self._failed = True
            raise WriteFailedError(self._writer.path, exc) from None


class WriteFailedError(Exception):
    """The recording's file could not be written (ENOSPC, EIO, ...): one line naming both."""

    def __init__(self, path: object, exc: OSError) -> None:
        errno_name = f" [{errorcode.get(exc.errno, exc.errno)}]" if exc.errno else ""
        super().__init__(
            f"writing {path}: {exc.strerror or exc}{errno_name}; the recording up to the fault "
            f"is kept (`vibrogyro mcap recover {path} OUT.mcap` rewrites it as a complete file)"
        )


class _StopRequestedError(Exception):
    """Raised between callbacks once SIGINT/SIGTERM was received."""


#: Wall-clock period at which a pending stop request is noticed (s).
STOP_POLL_S = 0.1
#: Longest time spent taking the messages still queued after a stop request (s).
DRAIN_LIMIT_S = 5.0


def _drain(executor: SingleThreadedExecutor, node: RecorderNode) -> None:
    """Take what the subscriptions still hold: a stop must not lose received messages."""
    deadline = time.monotonic() + DRAIN_LIMIT_S
    idle = 0
    while idle < 3 and time.monotonic() < deadline:
        before = node.message_count
        executor.spin_once(timeout_sec=0.02)
        idle = idle + 1 if node.message_count == before else 0


def main(args: list[str] | None = None) -> int:
    """Run the recorder until SIGINT/SIGTERM, take the queued messages, finish the file.

    rclpy's own signal handlers are not installed: they would shut the context down (and
    raise out of a callback) before the messages already queued in the subscriptions are
    taken. Here a signal only sets a flag; a steady timer raises
    :class:`_StopRequestedError` between callbacks, the queues are drained, then the file
    is finished.
    """
    # as every node main (nodes.common.main_for): a 1.8 MB batch's buffer is reused, not
    # page-faulted in afresh from the kernel each time
    tune_allocator()
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    stop = {"requested": False}

    def on_signal(signum: int, frame: object) -> None:
        stop["requested"] = True

    node: RecorderNode | None = None
    code = 0
    executor = SingleThreadedExecutor()
    try:
        node = RecorderNode()

        def check_stop() -> None:
            if stop["requested"]:
                raise _StopRequestedError

        stop_timer = node.create_timer(
            STOP_POLL_S, check_stop, clock=Clock(clock_type=ClockType.STEADY_TIME)
        )
        signal.signal(signal.SIGINT, on_signal)
        signal.signal(signal.SIGTERM, on_signal)
        executor.add_node(node)
        with contextlib.suppress(_StopRequestedError, KeyboardInterrupt, ExternalShutdownException):
            executor.spin()
        # the stop is known: its timer must not raise out of the drain, which takes the
        # messages still arriving
        stop_timer.cancel()
        node.destroy_timer(stop_timer)
        _drain(executor, node)
    except ValueError as exc:
        sys.stderr.write(f"recorder_node: error: {exc}\n")
        return 2
    except WriteFailedError as exc:
        # disk full or I/O error: one line, the file as written so far stays (recoverable)
        sys.stderr.write(f"recorder_node: error: {exc}\n")
        code = EXIT_WRITE_FAILED
    finally:
        if node is not None:
            try:
                node.close()
            except WriteFailedError as exc:
                sys.stderr.write(f"recorder_node: error: {exc}\n")
                code = EXIT_WRITE_FAILED
            executor.shutdown(timeout_sec=1.0)
            node.destroy_node()
        rclpy.try_shutdown()
    return code


if __name__ == "__main__":
    sys.exit(main())
