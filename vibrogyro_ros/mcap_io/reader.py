"""Streaming, memory-bounded MCAP reader that trusts nothing in the file.

The offline tools (``analyze``, ``replay``, ``mcap recover``/``info``) read recordings
through :class:`McapStream`, never through a reader that loads an index or a whole file:

* records are read one at a time, front to back; memory is one record (or one chunk and
  its decompressed records) at a time, whatever the file length;
* every length field is checked against the bytes left in the file (or chunk) and against
  :class:`Limits` *before* anything is allocated; a chunk's declared uncompressed size is
  capped and its decompression is bounded to that size (no decompression bomb);
* chunk CRCs, the data-section CRC and the summary CRC are verified when present;
* every problem is an :class:`McapError` (a :class:`ValueError`) whose message is one
  line naming the problem and the byte offset, which the command line prints as is.

``strict=False`` (used by :mod:`~vibrogyro_ros.mcap_io.recover`) stops quietly at the
first damaged or missing record instead of raising, and records why in ``end_reason``;
everything yielded before that point is intact.
"""

from __future__ import annotations

import io
import os
import struct
import zlib
from collections.abc import Callable, Collection, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import BinaryIO, NamedTuple

import lz4.frame
import zstandard

MAGIC = b"\x89MCAP0\r\n"

OP_HEADER = 0x01
OP_FOOTER = 0x02
OP_SCHEMA = 0x03
OP_CHANNEL = 0x04
OP_MESSAGE = 0x05
OP_CHUNK = 0x06
OP_METADATA = 0x0C
OP_DATA_END = 0x0F

_U16 = struct.Struct("<H")
_U32 = struct.Struct("<I")
_U64 = struct.Struct("<Q")
_REC = struct.Struct("<BQ")
_MSG = struct.Struct("<HIQQ")
_CHUNK = struct.Struct("<QQQI")
_FOOTER = struct.Struct("<QQI")


class McapError(ValueError):
    """The file is not a readable recording; the message says why in one line."""


class TruncatedError(McapError):
    """The file ends before its footer (interrupted recording)."""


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


@dataclass(frozen=True, kw_only=True)
class Schema:
    """An MCAP schema record."""

    id: int
    name: str
    encoding: str
    data: bytes


@dataclass(frozen=True, kw_only=True)
class Channel:
    """An MCAP channel record."""

    id: int
    topic: str
    schema_id: int
    message_encoding: str
    metadata: dict[str, str]


class Message(NamedTuple):
    """One message with its channel (and the channel's schema).

    A named tuple rather than a frozen dataclass: one is built per message, and its
    construction cost is what bounds the reader's message rate.
    """

    channel: Channel
    schema: Schema | None
    log_time: int
    publish_time: int
    sequence: int
    data: bytes


@dataclass
class _Body:
    """Cursor over one record body; every read is bounds-checked."""

    buf: memoryview
    what: str
    offset: int
    pos: int = 0

    def _need(self, n: int) -> int:
        if n < 0 or self.pos + n > len(self.buf):
            raise McapError(
                f"corrupt {self.what} record at byte {self.offset}: field runs past its end"
            )
        p = self.pos
        self.pos += n
        return p

    def u16(self) -> int:
        return int(_U16.unpack_from(self.buf, self._need(2))[0])

    def u32(self) -> int:
        return int(_U32.unpack_from(self.buf, self._need(4))[0])

    def u64(self) -> int:
        return int(_U64.unpack_from(self.buf, self._need(8))[0])

    def raw(self, n: int) -> bytes:
        p = self._need(n)
        return bytes(self.buf[p : p + n])

    def string(self) -> str:
        data = self.raw(self.u32())
        try:
            return data.decode("utf-8")
        except UnicodeDecodeError:
            raise McapError(
                f"corrupt {self.what} record at byte {self.offset}: string is not UTF-8"
            ) from None

    def str_map(self) -> dict[str, str]:
        n = self.u32()
        end = self._need(n) + n
        self.pos -= n
        out: dict[str, str] = {}
        while self.pos < end:
            k = self.string()
            out[k] = self.string()
        if self.pos != end:
            raise McapError(f"corrupt {self.what} record at byte {self.offset}: bad map length")
        return out


def _decompress(compression: str, data: bytes, size: int, offset: int) -> bytes:
    if compression == "":
        out = data
    elif compression == "zstd":
        try:
            reader = zstandard.ZstdDecompressor().stream_reader(io.BytesIO(data))
            # Read at most one byte more than declared: a bomb is detected, never inflated.
            out = reader.read(size + 1)
        except zstandard.ZstdError as exc:
            raise McapError(f"corrupt zstd chunk at byte {offset}: {exc}") from None
    elif compression == "lz4":
        try:
            out = lz4.frame.LZ4FrameDecompressor().decompress(data, max_length=size + 1)
        except RuntimeError as exc:
            raise McapError(f"corrupt lz4 chunk at byte {offset}: {exc}") from None
    else:
        raise McapError(f"chunk at byte {offset} uses unsupported compression {compression!r}")
    if len(out) != size:
        raise McapError(
            f"corrupt chunk at byte {offset}: {len(out)} bytes after decompression, "
            f"header says {size}"
        )
    return out


def _open(path: str | os.PathLike[str]) -> tuple[BinaryIO, int]:
    p = Path(path)
    if not p.exists():
        raise McapError(f"{p}: no such file")
    if p.is_dir():
        raise McapError(f"{p}: is a directory, not an .mcap file")
    try:
        f = open(p, "rb")  # noqa: SIM115 (owned by McapStream)
    except OSError as exc:
        raise McapError(f"{p}: cannot open: {exc.strerror}") from None
    return f, os.fstat(f.fileno()).st_size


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
        Every schema/channel record seen so far, by id.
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
        self._crc = 0
        try:
            magic = self._f.read(8)
            if len(magic) < 8 or magic != MAGIC:
                raise McapError(f"{self.path}: not an MCAP file (bad magic)")
            self._crc = zlib.crc32(magic)
            if strict:
                self._check_tail()
            op, body, off = self._next_record()
            if op != OP_HEADER or body is None:
                raise McapError(f"{self.path}: MCAP file does not start with a header record")
            b = _Body(body, "header", off)
            self.profile = b.string()
            self.library = b.string()
            self._crc = zlib.crc32(self._last_raw[1], zlib.crc32(self._last_raw[0], self._crc))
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

    def _preload_definitions(self) -> None:
        """Schemas and channels from an intact summary section, before the data section.

        A recording states them once, in its first chunk; when that chunk is damaged, every
        later message was on an "unknown channel" and recovery kept nothing. The summary
        section repeats them. It is used only when its CRC (over the section and the
        footer's fields before it) checks, its footer well formed; bounded reads, every
        length checked. Otherwise the data section's own records define them alone.
        """
        here = self._f.tell()
        try:
            if self.size < 8 + 9 + 20 + 8:
                return
            self._f.seek(self.size - 8 - 29)
            footer = self._f.read(29 + 8)
            op, length = _REC.unpack_from(footer, 0)
            if footer[-8:] != MAGIC or op != OP_FOOTER or length != 20:
                return
            start = int(_U64.unpack_from(footer, 9)[0])
            want = int(struct.unpack_from("<I", footer, 25)[0])
            end = self.size - 37
            if not want or not 8 <= start < end:
                return  # no summary, or no CRC to trust it by
            self._f.seek(start)
            crc, pos = 0, start
            records: list[tuple[int, bytes, int]] = []
            while pos < end:
                head = self._f.read(9)
                if len(head) < 9:
                    return
                op, length = _REC.unpack(head)
                if length > end - pos - 9 or length > self.limits.max_record_bytes:
                    return
                body = self._f.read(length)
                crc = zlib.crc32(body, zlib.crc32(head, crc))
                if op in (OP_SCHEMA, OP_CHANNEL):
                    records.append((op, body, pos))
                pos += 9 + length
            if zlib.crc32(footer[:25], crc) != want:
                return
            try:
                for op, body, at in records:
                    (self._schema if op == OP_SCHEMA else self._channel)(memoryview(body), at)
            except McapError:
                # (nothing was defined before: the data section's records decide alone)
                self.schemas.clear()
                self.channels.clear()
        finally:
            self._f.seek(here)

    # -- plumbing ----------------------------------------------------------------------
    def _check_tail(self) -> None:
        if self.size < 8 + 9 + 8:
            raise TruncatedError(f"{self.path}: truncated ({self.size} bytes), no MCAP footer")
        self._f.seek(self.size - 8)
        tail = self._f.read(8)
        self._f.seek(8)
        if tail != MAGIC:
            raise TruncatedError(
                f"{self.path}: truncated or interrupted recording (no MCAP footer); "
                "`vibrogyro mcap recover IN OUT` rewrites the intact part as a complete file"
            )

    @property
    def position(self) -> int:
        """Bytes consumed so far (for progress display)."""
        return self._f.tell()

    def _fail(self, exc: McapError) -> None:
        if self.strict:
            raise exc
        self.end_reason = str(exc)

    def _next_record(self) -> tuple[int, memoryview | None, int]:
        """Read one top-level record → (opcode, body, offset); body None at a clean EOF."""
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
            raise McapError(
                f"{self.path}: record at byte {off} of {length} bytes exceeds the "
                f"{self.limits.max_record_bytes}-byte limit"
            )
        body = self._f.read(length)
        if len(body) != length:
            raise TruncatedError(f"{self.path}: truncated inside the record at byte {off}")
        self._last_raw = (head, body)
        return op, memoryview(body), off

    # -- record parsers ----------------------------------------------------------------
    def _schema(self, body: memoryview, off: int) -> None:
        b = _Body(body, "schema", off)
        sid = b.u16()
        name, enc = b.string(), b.string()
        data = b.raw(b.u32())
        if sid == 0:
            raise McapError(f"{self.path}: corrupt schema record at byte {off}: id 0")
        self.schemas[sid] = Schema(id=sid, name=name, encoding=enc, data=data)

    def _channel(self, body: memoryview, off: int) -> None:
        b = _Body(body, "channel", off)
        cid, sid = b.u16(), b.u16()
        topic, enc = b.string(), b.string()
        meta = b.str_map()
        if sid != 0 and sid not in self.schemas:
            raise McapError(
                f"{self.path}: channel {topic!r} at byte {off} refers to unknown schema {sid}"
            )
        self.channels[cid] = Channel(
            id=cid, topic=topic, schema_id=sid, message_encoding=enc, metadata=meta
        )

    def _message(self, body: memoryview, off: int, wanted: Callable[[int], bool]) -> Message | None:
        if len(body) < _MSG.size:
            raise McapError(f"{self.path}: corrupt message record at byte {off}: too short")
        cid, seq, log_time, pub_time = _MSG.unpack_from(body, 0)
        ch = self.channels.get(cid)
        if ch is None:
            raise McapError(f"{self.path}: message at byte {off} on unknown channel {cid}")
        if not wanted(cid):
            return None
        return Message(
            channel=ch,
            schema=self.schemas.get(ch.schema_id),
            log_time=log_time,
            publish_time=pub_time,
            sequence=seq,
            data=bytes(body[_MSG.size :]),
        )

    def _chunk(self, body: memoryview, off: int, wanted: Callable[[int], bool]) -> list[Message]:
        b = _Body(body, "chunk", off)
        _start, _end, size, crc = _CHUNK.unpack_from(body, b._need(_CHUNK.size))
        compression = b.string()
        n = b.u64()
        data = b.raw(n)
        if size > self.limits.max_chunk_bytes:
            raise McapError(
                f"{self.path}: chunk at byte {off} declares {size} uncompressed bytes, over "
                f"the {self.limits.max_chunk_bytes}-byte limit"
            )
        plain = _decompress(compression, data, size, off)
        del data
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
            if op == OP_MESSAGE:
                m = self._message(rec, off, wanted)
                if m is not None:
                    out.append(m)
            elif op == OP_SCHEMA:
                self._schema(rec, off)
            elif op == OP_CHANNEL:
                self._channel(rec, off)
            pos += 9 + length
        self.chunk_count += 1
        return out

    def _summary(self) -> None:
        """Read the summary section up to the footer; verify the summary CRC and EOF."""
        summary_start = self._f.tell()
        crc = 0
        while True:
            op, body, off = self._next_record()
            if body is None:
                raise TruncatedError(f"{self.path}: ends at byte {off} without a footer record")
            if op == OP_FOOTER:
                if len(body) != _FOOTER.size:
                    raise McapError(f"{self.path}: corrupt footer at byte {off}")
                start, _offsets, want = _FOOTER.unpack(body)
                crc = zlib.crc32(bytes(body[:16]), zlib.crc32(self._last_raw[0], crc))
                if start not in (0, summary_start) and start != off:
                    raise McapError(f"{self.path}: footer points to a summary at byte {start}")
                if want and start == summary_start and crc != want:
                    raise McapError(f"{self.path}: corrupt summary section (CRC mismatch)")
                break
            crc = zlib.crc32(self._last_raw[1], zlib.crc32(self._last_raw[0], crc))
        if self._f.read(8) != MAGIC or self._f.read(1):
            raise McapError(f"{self.path}: bad MCAP end magic after the footer")
        self.complete = True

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
            names = set(topics)
            keep = names.__contains__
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
                except McapError as exc:
                    self._fail(exc)
                    return
                if body is None:
                    self._fail(
                        TruncatedError(
                            f"{self.path}: ends at byte {off} without data-end/footer "
                            "(interrupted recording? try `vibrogyro mcap recover`)"
                        )
                    )
                    return
                head, raw = self._last_raw
                if op == OP_DATA_END:
                    b = _Body(body, "data end", off)
                    want = b.u32()
                    if want and want != self._crc:
                        self._fail(McapError(f"{self.path}: corrupt data section (CRC mismatch)"))
                        return
                    self.good_offset = self._f.tell()
                    try:
                        self._summary()
                    except McapError as exc:
                        self._fail(exc)
                    return
                try:
                    if op == OP_MESSAGE:
                        m = self._message(body, off, wanted)
                        msgs = [] if m is None else [m]
                    elif op == OP_CHUNK:
                        try:
                            msgs = self._chunk(body, off, wanted)
                        except McapError as exc:
                            if self.strict:
                                raise
                            # The record's length framed it, so the next record is where
                            # it says: one damaged chunk need not lose the ones after it.
                            self.skipped_chunks.append(str(exc))
                            msgs = []
                    else:
                        msgs = []
                        if op == OP_SCHEMA:
                            self._schema(body, off)
                        elif op == OP_CHANNEL:
                            self._channel(body, off)
                        elif op == OP_METADATA:
                            b = _Body(body, "metadata", off)
                            name = b.string()
                            self.metadata[name] = b.str_map()
                        elif op in (OP_HEADER, OP_FOOTER):
                            raise McapError(
                                f"{self.path}: unexpected record {op:#04x} at byte {off}"
                            )
                except McapError as exc:
                    self._fail(exc)
                    return
                self._crc = zlib.crc32(raw, zlib.crc32(head, self._crc))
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


_OP_STATISTICS = 0x0B
_STATS = struct.Struct("<QHIIIIQQ")


def read_statistics(path: str | os.PathLike[str]) -> tuple[int, int, int] | None:  # noqa: PLR0911
    """``(message_start_time, message_end_time, message_count)`` from the summary, or None.

    Reads only the footer and the summary section, every length checked; any problem (no
    summary, no statistics record, damage) gives ``None`` — the caller streams anyway.
    """
    try:
        f, size = _open(path)
    except McapError:
        return None
    with f:
        if size < 8 + 9 + 20 + 8:
            return None
        f.seek(size - 8 - 29)
        tail = f.read(29 + 8)
        if tail[-8:] != MAGIC or tail[0] != OP_FOOTER:
            return None
        start = int(_U64.unpack_from(tail, 9)[0])
        if not 8 <= start < size - 37:
            return None
        f.seek(start)
        pos = start
        while pos < size - 37:
            head = f.read(9)
            if len(head) < 9:
                return None
            op, length = _REC.unpack(head)
            if length > size - pos - 9:
                return None
            if op == _OP_STATISTICS:
                if length < _STATS.size:
                    return None
                body = f.read(_STATS.size)
                count, _s, _c, _a, _m, _ch, t0, t1 = _STATS.unpack(body)
                return int(t0), int(t1), int(count)
            if op == OP_FOOTER:
                return None
            f.seek(length, 1)
            pos += 9 + length
    return None
