"""Offline replay: run the estimator over a recording's ``mass_state_batch`` messages.

(In the closed-loop modes the estimates come from its ``loop_state`` messages, as live.)

:func:`replay` streams a recording, feeds every batch, in file order, to the same
:class:`~vibrogyro_ros.core.estimator_stream.EstimatorCore` that estimator_node runs, turns each
step into ``imu`` (and ``identification``) messages with the same pure mappings the node
uses (:func:`vibrogyro_ros.conversions.imu_fields` / ``imu_msg`` and
:func:`vibrogyro_ros.nodes.estimator_node.identification_statuses`), serializes them with
rclpy and writes a new recording: every input message except the estimator's outputs,
plus the replayed outputs, each stamped (and logged) at the simulation time it refers to.

With the recorded estimator parameters, the replayed ``imu`` messages are byte-identical to
the live ones (same numbers, same stamps); new parameters (a ROS parameter file) give a
new estimate of the same motion. The output is written to ``OUT.partial`` and renamed
only when complete.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import Any

from vibrogyro_ros import batch_codec, loop_codec
from vibrogyro_ros.contract import ESTIMATOR_NODE, ESTIMATOR_OUTPUTS, LOOP_STATE
from vibrogyro_ros.mcap_io import cdr
from vibrogyro_ros.mcap_io.reader import McapError, McapStream, Message
from vibrogyro_ros.mcap_io.runconfig import node_parameters, read_config
from vibrogyro_ros.mcap_io.writer import (
    RecordingWriter,
    WriterOptions,
    check_distinct_output,
)

#: Topics estimator_node publishes: replaced, not copied, by a replay.


_OUTPUT_NAMES = frozenset(t.name for t in ESTIMATOR_OUTPUTS)


@dataclass(frozen=True, kw_only=True)
class ReplayReport:
    """Outcome of :func:`replay`."""

    source: str
    output: str
    batches: int
    rejected_batches: int
    gaps: int
    imu_messages: int
    identification_messages: int
    copied_messages: int
    parameters: dict[str, Any]
    #: Why the first rejected batch was refused (the estimator's message), or None: a
    #: parameter file that does not match the recording (another omega_n, so another dt)
    #: rejects every batch for the same reason.
    first_rejection: str | None = None

    def as_dict(self) -> dict[str, Any]:
        """JSON-friendly form."""
        return dict(self.__dict__)


def _base(topic: str) -> str:
    return topic.rsplit("/", 1)[-1]


def estimator_values(config: dict[str, Any], overrides: dict[str, Any] | None) -> dict[str, Any]:
    """Estimator parameters: defaults ← recorded run configuration ← ``overrides`` file."""
    from vibrogyro_ros.nodes.estimator_node import ESTIMATOR_PARAMS

    names = {p.name for p in ESTIMATOR_PARAMS}
    values = {p.name: p.default for p in ESTIMATOR_PARAMS}
    for src in (config, overrides or {}):
        values.update(
            {k: v for k, v in node_parameters(src, ESTIMATOR_NODE.name).items() if k in names}
        )
    return values


def _outputs(
    step: Any, frame_id: str, hardware_id: str, last_t: float
) -> Iterator[tuple[str, Any, int]]:
    """(topic base, message, stamp ns) of one estimator step: estimator_node's own mapping."""
    from vibrogyro_ros.nodes.estimator_node import estimator_outputs

    yield from estimator_outputs(step, frame_id=frame_id, hardware_id=hardware_id, last_t=last_t)


def replay(
    src: str | os.PathLike[str],
    dst: str | os.PathLike[str],
    *,
    overrides: dict[str, Any] | None = None,
    options: WriterOptions | None = None,
    progress: Callable[[float], None] | None = None,
) -> ReplayReport:
    """Re-run the estimator over ``src`` and write the new recording ``dst``.

    Raises
    ------
    McapError
        Unreadable input or no ``mass_state_batch`` topic.
    ValueError
        Parameters that do not build an estimator configuration (message names the field).
    """
    from rclpy.serialization import serialize_message

    from vibrogyro_ros.core.estimator_stream import EstimatorCore
    from vibrogyro_ros.nodes.estimator_node import build_config

    check_distinct_output(src, dst)
    writer: RecordingWriter | None = None
    counts = {"batches": 0, "rejected": 0, "imu": 0, "identification": 0, "copied": 0}
    first_rejection: str | None = None
    core: EstimatorCore | None = None
    values: dict[str, Any] = {}
    frame_id = ""
    out_topics: dict[str, str] = {}
    try:
        with McapStream(src) as stream:
            every = max(stream.size // 200, 1)
            next_tick = every
            for m in stream.messages():
                if writer is None:
                    cfg = read_config(stream.metadata, src)
                    values = estimator_values(cfg, overrides)
                    shell = build_config(values)
                    core = EstimatorCore(config=shell.core)
                    frame_id = shell.frame_id
                    new_cfg = {
                        **cfg,
                        ESTIMATOR_NODE.name: {"ros__parameters": values},
                        "replayed_from": str(src),
                    }
                    writer = RecordingWriter(dst, options=options, config=new_cfg, atomic=True)
                assert core is not None
                base = _base(m.channel.topic)
                if base in _OUTPUT_NAMES:
                    continue
                _copy(writer, m)
                counts["copied"] += 1
                if base in ("mass_state_batch", LOOP_STATE.name):
                    prefix = m.channel.topic[: -len(base)]
                    counts["batches"] += base == "mass_state_batch"
                    try:
                        # the live node's own decoding of the raw bytes (closed-loop
                        # modes: the Imu comes from the loop states)
                        step = (
                            core.feed(batch_codec.decode(m.data))
                            if base == "mass_state_batch"
                            else core.feed_loop(loop_codec.decode(m.data))
                        )
                    except ValueError as exc:  # (CdrError is one)
                        counts["rejected"] += 1  # the live node drops it with a warning too
                        if first_rejection is None:
                            first_rejection = str(exc)
                        continue
                    for out_base, msg, stamp in _outputs(
                        step, frame_id, ESTIMATOR_NODE.name, core.last_t
                    ):
                        topic = out_topics.get(out_base)
                        if topic is None:
                            topic = out_topics[out_base] = prefix + out_base
                            writer.add_channel(
                                topic,
                                "sensor_msgs/msg/Imu"
                                if out_base == "imu"
                                else "diagnostic_msgs/msg/DiagnosticArray",
                            )
                        type_name = writer.channel_type(topic)
                        raw = cdr.zero_padding(bytes(serialize_message(msg)), type_name)
                        writer.write(topic, raw, log_time=stamp)
                        counts[out_base] += 1
                if progress is not None and stream.position >= next_tick:
                    next_tick = stream.position + every
                    progress(stream.position / max(stream.size, 1))
        if writer is None or counts["batches"] == 0:
            raise McapError(f"{src}: no mass_state_batch messages to replay")
        writer.close()
    except BaseException:
        if writer is not None:
            writer.abort()
        raise
    if progress is not None:
        progress(1.0)
    return ReplayReport(
        source=str(src),
        output=str(dst),
        batches=counts["batches"],
        rejected_batches=counts["rejected"],
        gaps=core.gaps if core is not None else 0,
        imu_messages=counts["imu"],
        identification_messages=counts["identification"],
        copied_messages=counts["copied"],
        parameters=values,
        first_rejection=first_rejection,
    )


def _copy(writer: RecordingWriter, m: Message) -> None:
    topic = m.channel.topic
    if m.schema is None or m.schema.encoding != "ros2msg":
        raise McapError(f"topic {topic} has no ros2msg schema")
    writer.add_channel(
        topic, m.schema.name, offered_qos=m.channel.metadata.get("offered_qos_profiles", "")
    )
    writer.write(topic, m.data, log_time=m.log_time, publish_time=m.publish_time)
