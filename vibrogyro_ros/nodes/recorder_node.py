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
at most every 0.2 s wall time when something new was written): ``messages`` and, per
topic, ``count:<topic>``, ``last_t:<topic>`` (latest log time, simulation seconds) and
``publishers:<topic>`` (writers the subscription has matched).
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

from vibrogyro_ros.contract import CLOCK_TOPIC, RECORDER_STATUS, QosSpec
from vibrogyro_ros.core.parameters import node_parameters
from vibrogyro_ros.mcap_io.topics import TopicSpec, message_class, parse_topics
from vibrogyro_ros.mcap_io.writer import RecordingWriter, WriterOptions
from vibrogyro_ros.nodes.common import declare_all, publisher, qos_profile, read_values

#: Exit code of a recording whose file could not be written (disk full, I/O error): what was
#: written up to the fault is on disk, for ``vibrogyro mcap recover``.
EXIT_WRITE_FAILED = 3
#: Subscription queue depth: deep enough that a burst of batches is not dropped.
QUEUE_DEPTH = 1000
#: Wall-clock period of ``recorder_status`` (published only when something was written).
STATUS_PERIOD_S = 0.2


def subscription_qos(spec: QosSpec, type_name: str = "") -> QoSProfile:
    """QoS that matches a publisher offering ``spec`` and loses nothing it can avoid.

    A clock is read best effort, as its followers read it: other clock sources (a bag
    player, a simulator) publish it best effort, and a reliable reader would not match them.
    """
    best_effort = spec.reliability == "best_effort" or type_name == CLOCK_TOPIC.type_name
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=max(QUEUE_DEPTH, spec.depth),
        reliability=ReliabilityPolicy.BEST_EFFORT if best_effort else ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL
        if spec.durability == "transient_local"
        else DurabilityPolicy.VOLATILE,
    )


def status_message(
    stats: dict[str, tuple[int, int]], name: str, publishers: dict[str, int] | None = None
) -> DiagnosticArray:
    """``recorder_status``: per topic ``count:<topic>`` and ``last_t:<topic>`` (sim s).

    ``publishers:<topic>`` is the number of writers each subscription has matched: the
    reader's side of discovery, which a runner waits for before the first sample is sent
    (a volatile reader that matches a writer late starts from its next sample).
    """
    values = [KeyValue(key="messages", value=str(sum(n for n, _ in stats.values())))]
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
                subscription_qos(spec.qos, spec.type_name),
                raw=True,
            )

    def _writer_callback(self, topic: str) -> Any:
        write = self._writer.write

        def on_message(data: bytes) -> None:
            try:
                write(topic, data)
            except OSError as exc:
                self._failed = True
                raise WriteFailedError(self._writer.path, exc) from None

        return on_message

    def _publish_status(self) -> None:
        publishers = {t: s.get_publisher_count() for t, s in self._subs.items()}
        now = (self._writer.message_count, publishers)
        if self._status_sent == now:
            return
        self._status_sent = now
        self._status_pub.publish(
            status_message(self._writer.topic_stats(), self.get_name(), publishers)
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
