"""Streaming, memory-bounded MCAP reader: the ``mcap`` package's records under our limits.

The offline tools (``analyze``, ``replay``, ``mcap recover``/``info``) read recordings
through :class:`McapStream`, front to back, one top-level record at a time. Record bodies
are parsed by the ``mcap`` package (:mod:`mcap.records`, read from a bounded in-memory
stream); what it lacks, and this module adds, is the part a hostile file needs:

* the record size cap: every top-level length is checked against the bytes left in the
  file and against :class:`Limits` *before* the record is read, and a field that runs past
  its record is an error, not a short read;
* the decompressed-size cap: a chunk's declared uncompressed size is checked against
  ``Limits.max_chunk_bytes`` and its zstd *or lz4* decompression is bounded to that size
  (``mcap.stream_reader`` inflates lz4 without a bound);
* strict vs. salvage: ``strict=False`` (used by :mod:`~vibrogyro_ros.mcap_io.recover`) stops
  at the first damaged or missing record, keeping everything before it, records why in
  ``end_reason``, and passes over a chunk whose content is damaged inside an intact record;
* chunk, data-section and summary CRCs are verified when present;
* every problem is an :class:`~vibrogyro_ros.mcap_io.errors.McapError` whose message is one
  line naming the problem and the byte offset.

Messages inside a chunk are unpacked here (one ``struct`` call each into the
:class:`Message` named tuple) rather than by ``mcap.stream_reader.breakup_chunk``, which
builds a dataclass per record through six stream reads. On the ``vibrogyro bench mcap``
recording (30 simulated s, 162 MB, 96 000 messages; ``python -m
vibrogyro_ros.bench.mcap_read``, best CPU time of 7 interleaved rounds) a full pass takes
0.24 s here, 0.38 s through ``breakup_chunk``: 0.68x of the baseline's
throughput, below the 0.8x this step must keep.
"""

from __future__ import annotations

import io
import os
import struct
import zlib
from collections.abc import Callable, Collection, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import BinaryIO, NamedTuple, TypeVar

import lz4.frame
import zstandard
from mcap.data_stream import ReadDataStream
from mcap.exceptions import EndOfFile
from mcap.opcode import Opcode
from mcap.records import Channel, Chunk, DataEnd, Footer, Header, Metadata, Schema, Statistics
from mcap.stream_reader import StreamReader

from vibrogyro_ros.core.files import MAX_RECORDING_BYTES, FileInputError, open_input
from vibrogyro_ros.mcap_io.errors import LimitError, McapError, TruncatedError

__all__ = [
    "MAGIC",
    "Channel",
    "Limits",
    "McapError",
    "McapStream",
    "Message",
    "ScanResult",
    "Schema",
    "TopicInfo",
    "TruncatedError",
    "read_statistics",
    "scan",
]

MAGIC = b"\x89MCAP0\r\n"

_REC = struct.Struct("<BQ")
_MSG = struct.Struct("<HIQQ")
_FOOTER_RECORD = 9 + 20
_R = TypeVar("_R")
# plain ints: an IntEnum member lookup per record would cost the message loop a tenth
_MESSAGE, _SCHEMA, _CHANNEL = int(Opcode.MESSAGE), int(Opcode.SCHEMA), int(Opcode.CHANNEL)


@dataclass(frozen=True, kw_only=True)
class Limits:
    """Upper bounds that keep a hostile file from exhausting memory.

    Parameters
    ----------
    max_record_bytes
        Largest record (or compressed chunk) accepted.
    max_chunk_bytes
        Largest declared uncompressed chunk accepted (decompression stops there).
    """

    max_record_bytes: int = 256 * 1024 * 1024
    max_chunk_bytes: int = 256 * 1024 * 1024

    def __post_init__(self) -> None:
        if self.max_record_bytes <= 0:
            raise ValueError(f"max_record_bytes: must be > 0, got {self.max_record_bytes!r}")
        if self.max_chunk_bytes <= 0:
            raise ValueError(f"max_chunk_bytes: must be > 0, got {self.max_chunk_bytes!r}")


class Message(NamedTuple):
    """One message with its channel (and the channel's schema).

    A named tuple rather than a dataclass: one is built per message, and its construction
    cost is what bounds the reader's message rate.
    """

    channel: Channel
    schema: Schema | None
    log_time: int
    publish_time: int
    sequence: int
    data: bytes


class _Exact(ReadDataStream):
    """``mcap``'s record stream over one record body; a field past its end is an error."""

    def read(self, length: int) -> bytes:
        data = super().read(length)
        if len(data) != length:
            raise EndOfFile()
        return data


def _parse(kind: Callable[[ReadDataStream], _R], body: bytes, what: str) -> _R:
    """Parse one record body with ``mcap``'s reader of its kind; one-line errors.

    ``what`` is the start of the message: ``"PATH: corrupt schema record at byte N"``.
    """
    try:
        return kind(_Exact(io.BytesIO(body)))
    except (EndOfFile, struct.error):
        raise McapError(f"{what}: field runs past its end") from None
    except UnicodeDecodeError:
        raise McapError(f"{what}: string is not UTF-8") from None


def _decompress(compression: str, data: bytes, size: int, path: Path, offset: int) -> bytes:
    if compression == "":
        out = data
    elif compression == "zstd":
        try:
            reader = zstandard.ZstdDecompressor().stream_reader(io.BytesIO(data))
            # Read at most one byte more than declared: a bomb is detected, never inflated.
            out = reader.read(size + 1)
        except zstandard.ZstdError as exc:
            raise McapError(f"{path}: corrupt zstd chunk at byte {offset}: {exc}") from None
    elif compression == "lz4":
        try:
            out = lz4.frame.LZ4FrameDecompressor().decompress(data, max_length=size + 1)
        except RuntimeError as exc:
            raise McapError(f"{path}: corrupt lz4 chunk at byte {offset}: {exc}") from None
    else:
        raise McapError(
            f"{path}: chunk at byte {offset} uses unsupported compression {compression!r}"
        )
    if len(out) != size:
        raise McapError(
            f"{path}: corrupt chunk at byte {offset}: {len(out)} bytes after decompression, "
            f"header says {size}"
        )
    return out


def _open(path: str | os.PathLike[str]) -> tuple[BinaryIO, int]:
    # a regular file under the cap, opened without blocking on a FIFO (core.files)
    try:
        return open_input(path, what="recording", cap=MAX_RECORDING_BYTES)
    except FileInputError as exc:
        raise McapError(str(exc)) from None


def _check_end(f: BinaryIO, size: int, path: Path) -> bytes:
    """The footer record and end magic that end the file; TruncatedError without the magic."""
    if size < 8 + 9 + _FOOTER_RECORD + 8:
        raise TruncatedError(f"{path}: truncated ({size} bytes), no MCAP footer")
    f.seek(size - 8 - _FOOTER_RECORD)
    tail = f.read(_FOOTER_RECORD + 8)
    if tail[-8:] != MAGIC:
        raise TruncatedError(
            f"{path}: truncated or interrupted recording (no MCAP footer); "
            "`vibrogyro mcap recover IN OUT` rewrites the intact part as a complete file"
        )
    return tail


def _read_footer(f: BinaryIO, size: int, path: Path) -> Footer:
    """The footer record that ends the file (before the end magic), or a one-line error."""
    tail = _check_end(f, size, path)
    if _REC.unpack_from(tail, 0) != (Opcode.FOOTER, 20):
        raise McapError(f"{path}: no footer record before the end magic")
    return _parse(Footer.read, tail[9:_FOOTER_RECORD], f"{path}: corrupt footer")


class McapStream:
    """Front-to-back reader of one MCAP file.

    Parameters
    ----------
    path
        The recording.
    limits
        Size caps (see :class:`Limits`).
    strict
        Raise on the first problem (default). ``False``: stop there and set
        :attr:`end_reason`; a missing footer is then not an error.
    profile
        Required header profile (``"ros2"``); ``None`` accepts any.

    Attributes
    ----------
    schemas, channels
        Every schema/channel record seen so far, by id (``mcap.records`` types).
    metadata
        Metadata records seen so far, by name.
    complete
        True once the data-end record, summary and footer were read and verified.
    end_reason
        Why a non-strict read stopped early (``None`` if it did not).
    skipped_chunks
        Non-strict reads only: the chunks passed over because their content was damaged
        (CRC mismatch, undecodable) while the record around them was intact, one reason each;
        the records after them are read on. (The data section's CRC then fails at its end.)
    good_offset
        File offset just after the last record read intact.
    """

    def __init__(
        self,
        path: str | os.PathLike[str],
        *,
        limits: Limits | None = None,
        strict: bool = True,
        profile: str | None = "ros2",
    ) -> None:
        self.path = Path(path)
        self.limits = limits or Limits()
        self.strict = strict
        self.schemas: dict[int, Schema] = {}
        self.channels: dict[int, Channel] = {}
        self.metadata: dict[str, dict[str, str]] = {}
        self.complete = False
        self.end_reason: str | None = None
        self.skipped_chunks: list[str] = []
        self.chunk_count = 0
        self._f, self.size = _open(self.path)
        try:
            magic = self._f.read(8)
            if magic != MAGIC:
                raise McapError(f"{self.path}: not an MCAP file (bad magic)")
            self._crc = zlib.crc32(magic)
            if strict:
                _check_end(self._f, self.size, self.path)
                self._f.seek(8)
            op, body, off = self._next_record()
            if op != Opcode.HEADER or body is None:
                raise McapError(f"{self.path}: MCAP file does not start with a header record")
            header = _parse(Header.read, body, self._at("header", off))
            self.profile, self.library = header.profile, header.library
            self._crc = self._record_crc(self._crc)
            if profile is not None and self.profile != profile:
                raise McapError(
                    f"{self.path}: MCAP profile is {self.profile!r}, not {profile!r} "
                    "(not a ROS 2 recording)"
                )
            self.good_offset = self._f.tell()
            if not strict:
                self._preload_definitions()
        except BaseException:
            self._f.close()
            raise

    def _at(self, what: str, off: int) -> str:
        return f"{self.path}: corrupt {what} record at byte {off}"

    def _preload_definitions(self) -> None:
        """Schemas and channels from an intact summary section, before the data section.

        A recording states them once, in its first chunk; when that chunk is damaged, every
        later message was on an "unknown channel" and recovery kept nothing. The summary
        section repeats them. It is used only when its CRC checks; otherwise the data
        section's own records define them alone.
        """
        here = self._f.tell()
        try:
            footer = _read_footer(self._f, self.size, self.path)
            start = footer.summary_start
            if footer.summary_crc and 8 <= start < self.size - 8 - _FOOTER_RECORD:
                for op, body, at in self._summary_records(start, footer):
                    if op == Opcode.SCHEMA:
                        self._schema(body, at)
                    elif op == Opcode.CHANNEL:
                        self._channel(body, at)
        except McapError:
            # (nothing was defined before: the data section's records decide alone)
            self.schemas.clear()
            self.channels.clear()
        finally:
            self._f.seek(here)

    def _summary_records(self, start: int, footer: Footer) -> list[tuple[int, bytes, int]]:
        """``[(opcode, body, offset)]`` of the records from ``start`` up to the footer.

        Each is framed by :meth:`_next_record` (so checked against the limits) and must end
        at the footer; the summary CRC is verified when ``start`` is the footer's summary.
        """
        end = self.size - 8 - _FOOTER_RECORD
        self._f.seek(start)
        crc = 0
        records: list[tuple[int, bytes, int]] = []
        while self._f.tell() < end:
            op, body, at = self._next_record()
            if body is None or self._f.tell() > end:
                raise McapError(f"{self.path}: corrupt summary: record at byte {at} overruns it")
            crc = self._record_crc(crc)
            records.append((op, body, at))
        # the CRC covers the section and the footer record up to its own CRC field
        covered = _REC.pack(Opcode.FOOTER, 20) + struct.pack(
            "<QQ", footer.summary_start, footer.summary_offset_start
        )
        crc = zlib.crc32(covered, crc)
        if start == footer.summary_start and footer.summary_crc and crc != footer.summary_crc:
            raise McapError(f"{self.path}: corrupt summary section (CRC mismatch)")
        return records

    @property
    def position(self) -> int:
        """Bytes consumed so far (for progress display)."""
        return self._f.tell()

    def _fail(self, exc: McapError) -> None:
        if self.strict:
            raise exc
        self.end_reason = str(exc)

    def _record_crc(self, crc: int) -> int:
        head, body = self._last_raw
        return zlib.crc32(body, zlib.crc32(head, crc))

    def _next_record(self) -> tuple[int, bytes | None, int]:
        """Read one top-level record → (opcode, body, offset); body None at a clean EOF.

        The record size cap: the length is checked against the bytes left and the limit
        before anything is read.
        """
        off = self._f.tell()
        head = self._f.read(9)
        if len(head) == 0:
            return -1, None, off
        if len(head) < 9:
            raise TruncatedError(f"{self.path}: truncated inside the record at byte {off}")
        op, length = _REC.unpack(head)
        left = self.size - off - 9
        if length > left:
            if length > self.limits.max_record_bytes and length > 2 * self.size:
                raise McapError(
                    f"{self.path}: corrupt record at byte {off}: length {length} is absurd "
                    f"for a {self.size}-byte file"
                )
            raise TruncatedError(
                f"{self.path}: truncated: record at byte {off} needs {length} bytes, "
                f"{left} left (interrupted recording? try `vibrogyro mcap recover`)"
            )
        if length > self.limits.max_record_bytes:
            raise LimitError(
                f"{self.path}: record at byte {off} of {length} bytes exceeds the "
                f"{self.limits.max_record_bytes}-byte limit"
            )
        body = self._f.read(length)
        if len(body) != length:
            raise TruncatedError(f"{self.path}: truncated inside the record at byte {off}")
        self._last_raw = (head, body)
        return op, body, off

    # -- record parsers ----------------------------------------------------------------
    def _schema(self, body: bytes | memoryview, off: int) -> None:
        s = _parse(Schema.read, bytes(body), self._at("schema", off))
        if s.id == 0:
            raise McapError(f"{self._at('schema', off)}: id 0")
        self.schemas[s.id] = s

    def _channel(self, body: bytes | memoryview, off: int) -> None:
        ch = _parse(Channel.read, bytes(body), self._at("channel", off))
        if ch.schema_id != 0 and ch.schema_id not in self.schemas:
            raise McapError(
                f"{self.path}: channel {ch.topic!r} at byte {off} refers to unknown schema "
                f"{ch.schema_id}"
            )
        self.channels[ch.id] = ch

    def _message(
        self, body: bytes | memoryview, off: int, wanted: Callable[[int], bool]
    ) -> Message | None:
        if len(body) < _MSG.size:
            raise McapError(f"{self._at('message', off)}: too short")
        cid, seq, log_time, pub_time = _MSG.unpack_from(body, 0)
        ch = self.channels.get(cid)
        if ch is None:
            raise McapError(f"{self.path}: message at byte {off} on unknown channel {cid}")
        if not wanted(cid):
            return None
        return Message(
            ch, self.schemas.get(ch.schema_id), log_time, pub_time, seq, bytes(body[_MSG.size :])
        )

    def _chunk(self, body: bytes, off: int, wanted: Callable[[int], bool]) -> list[Message]:
        chunk = _parse(Chunk.read, body, self._at("chunk", off))
        size = chunk.uncompressed_size
        if size > self.limits.max_chunk_bytes:
            raise LimitError(
                f"{self.path}: chunk at byte {off} declares {size} uncompressed bytes, over the "
                f"{self.limits.max_chunk_bytes}-byte limit"
            )
        plain = _decompress(chunk.compression, chunk.data, size, self.path, off)
        crc = chunk.uncompressed_crc
        del chunk
        if crc and zlib.crc32(plain) != crc:
            raise McapError(f"{self.path}: corrupt chunk at byte {off}: CRC mismatch")
        view = memoryview(plain)
        out: list[Message] = []
        pos = 0
        while pos < len(view):
            if pos + 9 > len(view):
                raise McapError(f"{self.path}: corrupt chunk at byte {off}: partial record")
            op, length = _REC.unpack_from(view, pos)
            if length > len(view) - pos - 9:
                raise McapError(f"{self.path}: corrupt chunk at byte {off}: record overruns it")
            rec = view[pos + 9 : pos + 9 + length]
            if op == _MESSAGE:
                m = self._message(rec, off, wanted)
                if m is not None:
                    out.append(m)
            elif op == _SCHEMA:
                self._schema(rec, off)
            elif op == _CHANNEL:
                self._channel(rec, off)
            pos += 9 + length
        self.chunk_count += 1
        return out

    def _summary(self) -> None:
        """Read the summary section up to the footer; verify the summary CRC and EOF."""
        here = self._f.tell()
        footer = _read_footer(self._f, self.size, self.path)
        if footer.summary_start not in (0, here, self.size - 8 - _FOOTER_RECORD):
            raise McapError(
                f"{self.path}: footer points to a summary at byte {footer.summary_start}"
            )
        self._summary_records(here, footer)
        self.complete = True

    def _data_end(self, body: bytes, off: int) -> None:
        want = _parse(DataEnd.read, body, self._at("data end", off)).data_section_crc
        if want and want != self._crc:
            raise McapError(f"{self.path}: corrupt data section (CRC mismatch)")
        self.good_offset = self._f.tell()
        self._summary()

    def _other(self, op: int, body: bytes, off: int) -> None:
        """Schema, channel and metadata records; header and footer out of place."""
        if op == Opcode.SCHEMA:
            self._schema(body, off)
        elif op == Opcode.CHANNEL:
            self._channel(body, off)
        elif op == Opcode.METADATA:
            md = _parse(Metadata.read, body, self._at("metadata", off))
            self.metadata[md.name] = md.metadata
        elif op in (Opcode.HEADER, Opcode.FOOTER):
            raise McapError(f"{self.path}: unexpected record {op:#04x} at byte {off}")

    # -- public ------------------------------------------------------------------------
    def messages(
        self, topics: Collection[str] | Callable[[str], bool] | None = None
    ) -> Iterator[Message]:
        """Yield messages in file order, optionally only those on ``topics``.

        ``topics`` is a collection of topic names or a predicate on the topic name.

        Schema, channel and metadata records update :attr:`schemas`, :attr:`channels` and
        :attr:`metadata` as they are met. Raises :class:`McapError` (strict mode).
        """
        if topics is None:
            keep: Callable[[str], bool] = lambda _topic: True  # noqa: E731
        elif callable(topics):
            keep = topics
        else:
            keep = set(topics).__contains__
        wanted_ids: dict[int, bool] = {}

        def wanted(cid: int) -> bool:
            w = wanted_ids.get(cid)
            if w is None:
                w = wanted_ids[cid] = bool(keep(self.channels[cid].topic))
            return w

        try:
            while True:
                try:
                    op, body, off = self._next_record()
                    if body is None:
                        raise TruncatedError(
                            f"{self.path}: ends at byte {off} without data-end/footer "
                            "(interrupted recording? try `vibrogyro mcap recover`)"
                        )
                    if op == Opcode.DATA_END:
                        self._data_end(body, off)
                        return
                    msgs: list[Message] = []
                    if op == Opcode.MESSAGE:
                        m = self._message(body, off, wanted)
                        msgs = [] if m is None else [m]
                    elif op == Opcode.CHUNK:
                        try:
                            msgs = self._chunk(body, off, wanted)
                        except McapError as exc:
                            if self.strict:
                                raise
                            # The record's length framed it, so the next record is where
                            # it says: one damaged chunk need not lose the ones after it.
                            self.skipped_chunks.append(str(exc))
                    else:
                        self._other(op, body, off)
                except McapError as exc:
                    self._fail(exc)
                    return
                self._crc = self._record_crc(self._crc)
                self.good_offset = self._f.tell()
                yield from msgs
        finally:
            # Release the last body early: a consumer may keep the generator alive.
            self._last_raw = (b"", b"")

    def close(self) -> None:
        """Close the file."""
        self._f.close()

    def __enter__(self) -> McapStream:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


@dataclass
class TopicInfo:
    """Per-topic summary gathered by :func:`scan`."""

    topic: str
    type: str
    count: int = 0
    first_ns: int | None = None
    last_ns: int | None = None
    qos: str = ""


@dataclass
class ScanResult:
    """What :func:`scan` learned about a file."""

    profile: str
    library: str
    complete: bool
    end_reason: str | None
    chunks: int
    size: int
    message_count: int
    topics: dict[str, TopicInfo] = field(default_factory=dict)
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)


def scan(path: str | os.PathLike[str], *, strict: bool = True) -> ScanResult:
    """Read a whole file once and count messages per topic (the ``mcap info`` data)."""
    with McapStream(path, strict=strict) as s:
        topics: dict[str, TopicInfo] = {}
        total = 0
        for m in s.messages():
            info = topics.get(m.channel.topic)
            if info is None:
                info = topics[m.channel.topic] = TopicInfo(
                    topic=m.channel.topic,
                    type=m.schema.name if m.schema else "",
                    qos=m.channel.metadata.get("offered_qos_profiles", ""),
                )
            info.count += 1
            total += 1
            info.first_ns = m.log_time if info.first_ns is None else min(info.first_ns, m.log_time)
            info.last_ns = m.log_time if info.last_ns is None else max(info.last_ns, m.log_time)
        for ch in s.channels.values():
            if ch.topic not in topics:
                sch = s.schemas.get(ch.schema_id)
                topics[ch.topic] = TopicInfo(topic=ch.topic, type=sch.name if sch else "")
        return ScanResult(
            profile=s.profile,
            library=s.library,
            complete=s.complete,
            end_reason=s.end_reason,
            chunks=s.chunk_count,
            size=s.size,
            message_count=total,
            topics=topics,
            metadata=dict(s.metadata),
        )


def _summary_section(path: str | os.PathLike[str], limit: int) -> io.BytesIO | None:
    """The summary section, footer and end magic of a file, or None if there is none."""
    try:
        f, size = _open(path)
        with f:
            start = _read_footer(f, size, Path(path)).summary_start
            if not 8 <= start < size - 8 - _FOOTER_RECORD or size - start > limit:
                return None
            f.seek(start)
            return io.BytesIO(f.read(size - start))
    except McapError:
        return None


def read_statistics(path: str | os.PathLike[str]) -> tuple[int, int, int] | None:
    """``(message_start_time, message_end_time, message_count)`` from the summary, or None.

    Reads only the footer and the summary section (at most ``Limits().max_record_bytes``
    of it, from memory, by ``mcap``'s :class:`~mcap.stream_reader.StreamReader`); any
    problem (no summary, no statistics record, damage) gives ``None``: the caller streams
    anyway.
    """
    limit = Limits().max_record_bytes
    section = _summary_section(path, limit)
    if section is None:
        return None
    try:
        for rec in StreamReader(section, skip_magic=True, record_size_limit=limit).records:
            if isinstance(rec, Statistics):
                return rec.message_start_time, rec.message_end_time, rec.message_count
    except Exception:  # damage of any kind: the caller streams instead
        return None
    return None
