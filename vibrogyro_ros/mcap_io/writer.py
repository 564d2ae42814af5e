"""MCAP writer in the rosbag2 layout, with chunks bounded in simulation time.

A :class:`RecordingWriter` writes one ``.mcap`` file that ``ros2 bag``, Foxglove and
``rosbags`` open: profile ``ros2``, one ``ros2msg`` schema per type (full text with all
dependencies, see :mod:`vibrogyro_ros.mcap_io.schema`), ``cdr`` channels carrying the
publishers' serialized bytes and their ``offered_qos_profiles``, chunks with message
indexes, a summary with statistics, optional zstd/lz4 compression per chunk.

Log time is **simulation time** (the message's own ``header.stamp``; for
``mass_state_batch``, the time of its last sample; for ``/clock``, the clock value), so
two recordings of one deterministic run are identical whatever the host's speed.

Crash safety: the header and the metadata record are flushed to the file at once; schema
and channel records travel in the first chunk written after they are registered (the
``mcap`` writer puts them there), before any message that refers to them. A chunk is closed
and flushed to the operating system as soon as it spans ``chunk_duration`` seconds of
simulation or ``chunk_bytes`` bytes; a SIGKILL therefore loses at most the open chunk,
and :mod:`vibrogyro_ros.mcap_io.recover` rewrites what is left as a complete indexed file.
``fsync=True`` also survives power loss, at a cost.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Mapping
from dataclasses import dataclass
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path
from typing import IO, Any

from mcap.writer import CompressionType, Writer

from vibrogyro_ros import batch_codec
from vibrogyro_ros.contract import QosSpec
from vibrogyro_ros.mcap_io import cdr
from vibrogyro_ros.mcap_io.errors import McapError
from vibrogyro_ros.mcap_io.schema import (
    normalize_type,
    offered_qos_yaml,
    qos_for,
    ros2msg_definition,
)

#: Name of the metadata record that holds the run's configuration.
CONFIG_METADATA_NAME = "vibrogyro"

_COMPRESSION = {
    "none": CompressionType.NONE,
    "zstd": CompressionType.ZSTD,
    "lz4": CompressionType.LZ4,
}


def partial_path(path: str | os.PathLike[str]) -> Path:
    """The temporary file an atomic write of ``path`` goes to before its rename."""
    p = Path(path)
    return p.with_name(p.name + ".partial")


def check_distinct_output(src: str | os.PathLike[str], dst: str | os.PathLike[str]) -> None:
    """Refuse an output that would overwrite the input, or has no place (:class:`McapError`).

    No place: an empty name or a trailing separator, an existing directory, a missing parent
    directory. Permissions are left to the write itself.

    Both ``dst`` itself and its :func:`partial_path` count: the atomic writers open the
    latter first, so ``recover rec.mcap.partial rec.mcap`` would truncate its own input.
    """
    out = Path(dst)
    # before any work: these failed only at the end of a long replay, or named the
    # temporary file (``--out ''`` gave "PosixPath('.') has an empty name"); Path drops a
    # trailing separator, which would have written a file named like the directory
    if not out.name or str(dst).endswith(("/", os.sep)):
        raise McapError(f"{str(dst)!r}: not a file name for the output")
    if out.is_dir():
        raise McapError(f"{dst}: is a directory, not an output file")
    if not out.parent.is_dir():
        raise McapError(f"{dst}: its directory {out.parent} does not exist")
    src_p = Path(src)
    if not src_p.exists():
        return
    for p in (out, partial_path(dst)):
        if p.exists() and os.path.samefile(src_p, p):
            raise McapError(f"{dst}: output must differ from the input ({src_p} is {p})")


def package_version() -> str:
    """Installed version of the ``vibrogyro`` distribution (``"unknown"`` if not installed)."""
    try:
        return version("vibrogyro")
    except PackageNotFoundError:
        return "unknown"


def _library() -> str:
    try:
        mcap_version = version("mcap")
    except PackageNotFoundError:
        mcap_version = "unknown"
    return f"vibrogyro {package_version()}; mcap-python {mcap_version}"


@dataclass(frozen=True, kw_only=True)
class WriterOptions:
    """How a recording is chunked and compressed.

    Parameters
    ----------
    compression
        ``"none"``, ``"zstd"`` or ``"lz4"`` (per chunk).
    chunk_duration
        Simulation seconds after which the open chunk is closed and flushed (> 0).
    chunk_bytes
        Message bytes after which the open chunk is closed regardless of time (> 0).
    fsync
        ``os.fsync`` after every chunk (survives power loss, not only SIGKILL).
    """

    compression: str = "none"
    chunk_duration: float = 1.0
    chunk_bytes: int = 4 * 1024 * 1024
    fsync: bool = False

    def __post_init__(self) -> None:
        if self.compression not in _COMPRESSION:
            raise ValueError(
                f"compression: must be one of {sorted(_COMPRESSION)}, got {self.compression!r}"
            )
        if not self.chunk_duration > 0.0 or self.chunk_duration == float("inf"):
            raise ValueError(f"chunk_duration: must be finite and > 0, got {self.chunk_duration!r}")
        if self.chunk_bytes <= 0:
            raise ValueError(f"chunk_bytes: must be > 0, got {self.chunk_bytes!r}")


def log_time_ns(type_name: str, raw: bytes | memoryview) -> int | None:
    """Return the simulation time a message refers to, in ns, or ``None`` if it carries none.

    ``Float64MultiArray`` (``mass_state_batch``) gives the time of its last sample; types
    that start with a ``Header`` or ``Time`` give that stamp.
    """
    t = normalize_type(type_name)
    try:
        if t == "std_msgs/msg/Float64MultiArray":
            rows = batch_codec.decode(raw)
            if rows.shape[0] == 0:
                return None
            last = float(rows[-1, 0])
            return round(last * 1e9) if math.isfinite(last) and abs(last) < 9e9 else None
        if t in _STAMPED:
            return cdr.stamp_ns(raw)
    except cdr.CdrError:
        return None
    return None


_STAMPED = frozenset(
    {
        "sensor_msgs/msg/Imu",
        "sensor_msgs/msg/JointState",
        "geometry_msgs/msg/Vector3Stamped",
        "diagnostic_msgs/msg/DiagnosticArray",
        "rosgraph_msgs/msg/Clock",
    }
)


class RecordingWriter:
    """One MCAP recording in the rosbag2 layout.

    Parameters
    ----------
    path
        Output file.
    options
        Chunking and compression.
    config
        Run configuration stored in the ``vibrogyro`` metadata record (JSON-serializable).
    atomic
        Write to ``<path>.partial`` and rename on :meth:`close`: an interrupted tool never
        leaves a file that looks complete. The recorder uses ``False`` so that a killed
        recording is still on disk for :func:`~vibrogyro_ros.mcap_io.recover.recover`.
    """

    def __init__(
        self,
        path: str | os.PathLike[str],
        *,
        options: WriterOptions | None = None,
        config: Mapping[str, Any] | None = None,
        atomic: bool = False,
    ) -> None:
        self.path = Path(path)
        self.options = options or WriterOptions()
        self._target = partial_path(self.path) if atomic else self.path
        self._atomic = atomic
        self._stream: IO[bytes] = open(self._target, "wb")  # noqa: SIM115 (closed in close())
        self._writer = Writer(
            self._stream,
            chunk_size=1 << 62,  # chunks are closed here, by time and size, not by mcap
            compression=_COMPRESSION[self.options.compression],
            enable_data_crcs=True,
        )
        self._writer.start(profile="ros2", library=_library())
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, int] = {}
        self._types: dict[str, str] = {}
        self._chunk_start: int | None = None
        self._chunk_bytes = 0
        self._last_time = 0
        self.message_count = 0
        self._stats: dict[str, tuple[int, int]] = {}
        self._closed = False
        self._writer.add_metadata(
            CONFIG_METADATA_NAME,
            {
                "config_json": json.dumps(dict(config or {}), sort_keys=True),
                "package_version": package_version(),
                "log_time": "simulation time in ns (message stamp; batch: last sample)",
            },
        )
        self._flush()

    def add_channel(
        self,
        topic: str,
        type_name: str,
        *,
        qos: QosSpec | None = None,
        offered_qos: str | None = None,
    ) -> int:
        """Register ``topic`` (idempotent) with its schema and QoS metadata; return its id."""
        if topic in self._channels:
            if self._types[topic] != normalize_type(type_name):
                raise ValueError(
                    f"topic: {topic!r} already recorded as {self._types[topic]}, not {type_name}"
                )
            return self._channels[topic]
        t = normalize_type(type_name)
        if t not in self._schemas:
            text = ros2msg_definition(t)
            self._schemas[t] = self._writer.register_schema(
                name=t, encoding="ros2msg", data=text.encode("utf-8")
            )
        # A copied channel (replay) keeps the QoS text it was recorded with.
        qos_text = (
            offered_qos if offered_qos is not None else offered_qos_yaml([qos or qos_for(topic)])
        )
        cid = self._writer.register_channel(
            topic=topic,
            message_encoding="cdr",
            schema_id=self._schemas[t],
            metadata={"offered_qos_profiles": qos_text},
        )
        self._channels[topic] = cid
        self._types[topic] = t
        return cid

    def topic_stats(self) -> dict[str, tuple[int, int]]:
        """``{topic: (messages written, latest log time ns)}`` so far."""
        return dict(self._stats)

    def channel_type(self, topic: str) -> str:
        """Type (``pkg/msg/Type``) of a registered topic."""
        return self._types[topic]

    def write(
        self,
        topic: str,
        data: bytes,
        *,
        log_time: int | None = None,
        publish_time: int | None = None,
        sequence: int = 0,
    ) -> None:
        """Append one serialized message to a registered topic.

        ``log_time`` defaults to the message's own simulation time (:func:`log_time_ns`), or
        the latest time seen when the message carries none.
        """
        cid = self._channels.get(topic)
        if cid is None:
            raise ValueError(f"topic: {topic!r} has no channel; call add_channel first")
        if log_time is None:
            log_time = log_time_ns(self._types[topic], data)
        if log_time is None or log_time < 0:
            log_time = self._last_time
        if self._chunk_start is not None and (
            log_time - self._chunk_start >= round(self.options.chunk_duration * 1e9)
        ):
            self._flush()
        self._writer.add_message(
            channel_id=cid,
            log_time=log_time,
            data=data,
            publish_time=log_time if publish_time is None else publish_time,
            sequence=sequence,
        )
        self.message_count += 1
        n, last = self._stats.get(topic, (0, log_time))
        self._stats[topic] = (n + 1, max(last, log_time))
        self._last_time = max(self._last_time, log_time)
        if self._chunk_start is None:
            self._chunk_start = log_time
        self._chunk_bytes += len(data) + 31
        if self._chunk_bytes >= self.options.chunk_bytes:
            self._flush()

    def _flush(self) -> None:
        # Writer.flush closes the open chunk (if any) and flushes the Python buffer.
        self._writer.flush()
        if self.options.fsync:
            os.fsync(self._stream.fileno())
        self._chunk_start = None
        self._chunk_bytes = 0

    def close(self) -> None:
        """Write the last chunk, index, summary and footer; rename an atomic file in place."""
        if self._closed:
            return
        self._closed = True
        try:
            self._writer.finish()
            self._stream.flush()
            os.fsync(self._stream.fileno())
        finally:
            self._stream.close()
        if self._atomic:
            try:
                os.replace(self._target, self.path)
            except OSError:
                # (e.g. the path is a directory): no stray temporary file either
                self._target.unlink(missing_ok=True)
                raise

    def abort(self) -> None:
        """Drop the recording: close the stream and delete an atomic temporary file."""
        if self._closed:
            return
        self._closed = True
        self._stream.close()
        if self._atomic:
            self._target.unlink(missing_ok=True)

    def __enter__(self) -> RecordingWriter:
        return self

    def __exit__(self, exc_type: object, exc: object, tb: object) -> None:
        if exc_type is None:
            self.close()
        else:
            self.abort()
