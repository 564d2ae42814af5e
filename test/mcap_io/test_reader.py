"""The bounded streaming reader: intact files, damage of every kind, and a fuzz test."""

from __future__ import annotations

import re
import struct
import zlib
from collections.abc import Callable
from pathlib import Path

import pytest
import zstandard
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from mcap.reader import make_reader

from vibrogyro_ros import batch_codec
from vibrogyro_ros.analysis import analyze_file
from vibrogyro_ros.mcap_io import cdr
from vibrogyro_ros.mcap_io.reader import (
    MAGIC,
    Limits,
    McapError,
    McapStream,
    TruncatedError,
    read_statistics,
    scan,
)


def _record(op: int, body: bytes) -> bytes:
    return struct.pack("<BQ", op, len(body)) + body


def _s(text: str) -> bytes:
    b = text.encode()
    return struct.pack("<I", len(b)) + b


def _header(profile: str = "ros2") -> bytes:
    return MAGIC + _record(0x01, _s(profile) + _s("test"))


def _all(path: Path, **kw: object) -> list[bytes]:
    with McapStream(path, **kw) as s:  # type: ignore[arg-type]
        return [m.data for m in s.messages()]


def test_intact_file_reads_completely(make_recording: Callable[..., Path]) -> None:
    path = make_recording(compression="lz4")
    r = scan(path)
    assert r.complete and r.end_reason is None
    assert {t: i.count for t, i in r.topics.items()} == {
        "/imu": 100,
        "/imu_truth": 100,
        "/mass_state_batch": 100,
    }
    assert r.topics["/imu_truth"].first_ns == 0
    assert r.topics["/imu_truth"].last_ns == round(99 / 50 * 1e9)
    assert read_statistics(path) == (0, r.topics["/mass_state_batch"].last_ns, 300)
    with McapStream(path) as s:
        only = [m.channel.topic for m in s.messages(topics={"/imu"})]
    assert only == ["/imu"] * 100


@pytest.mark.parametrize(
    ("content", "msg"),
    [
        (b"", "not an MCAP file"),
        (b"hello world, this is text" * 4, "not an MCAP file"),
        (_header("ros1") + b"x" * 40 + MAGIC, "profile is 'ros1'"),
    ],
)
def test_not_a_ros2_mcap(tmp_path: Path, content: bytes, msg: str) -> None:
    p = tmp_path / "bad.mcap"
    p.write_bytes(content)
    with pytest.raises(McapError, match=msg):
        _all(p)


def test_missing_and_directory(tmp_path: Path) -> None:
    with pytest.raises(McapError, match="no such file"):
        _all(tmp_path / "nope.mcap")
    with pytest.raises(McapError, match="is a directory"):
        _all(tmp_path)


def test_truncation_is_named_and_partial_read_keeps_a_prefix(
    make_recording: Callable[..., Path], tmp_path: Path
) -> None:
    path = make_recording()
    data = path.read_bytes()
    full = _all(path)
    for cut in (len(data) // 3, len(data) // 2, len(data) - 100, len(data) - 1):
        p = tmp_path / f"cut{cut}.mcap"
        p.write_bytes(data[:cut])
        with pytest.raises(TruncatedError, match="truncated|interrupted"):
            _all(p)
        part = _all(p, strict=False)
        assert part == full[: len(part)]
    # cut at the summary's start (read from the footer): every message survives
    summary_start = struct.unpack_from("<Q", data, len(data) - 37 + 9)[0]
    p = tmp_path / "nosummary.mcap"
    p.write_bytes(data[:summary_start])
    assert _all(p, strict=False) == full


def test_absurd_record_length_is_rejected_before_allocating(tmp_path: Path) -> None:
    p = tmp_path / "huge.mcap"
    p.write_bytes(_header() + struct.pack("<BQ", 0x05, 2**62) + b"\0" * 64 + MAGIC)
    with pytest.raises(McapError, match="absurd|truncated"):
        _all(p)


def _chunk(records: bytes, *, declared: int, compression: str, payload: bytes) -> bytes:
    body = struct.pack("<QQQI", 0, 0, declared, 0) + _s(compression)
    body += struct.pack("<Q", len(payload)) + payload
    return _record(0x06, body)


def _with_footer(data: bytes) -> bytes:
    return data + _record(0x0F, struct.pack("<I", 0)) + _record(0x02, b"\0" * 20) + MAGIC


def test_decompression_bomb_is_capped(tmp_path: Path) -> None:
    # 64 MiB of zeros compress to a few kB; the chunk claims 1 kB uncompressed.
    bomb = zstandard.ZstdCompressor().compress(b"\0" * (64 << 20))
    p = tmp_path / "bomb.mcap"
    chunk = _chunk(b"", declared=1024, compression="zstd", payload=bomb)
    p.write_bytes(_with_footer(_header() + chunk))
    with pytest.raises(McapError, match="after decompression"):
        _all(p)
    # ... and a chunk declaring more than the limit is refused outright.
    p.write_bytes(
        _with_footer(_header() + _chunk(b"", declared=1 << 40, compression="zstd", payload=bomb))
    )
    with pytest.raises(McapError, match="limit"):
        _all(p, limits=Limits(max_chunk_bytes=1 << 30))


def test_unknown_compression_and_crc(tmp_path: Path, make_recording: Callable[..., Path]) -> None:
    p = tmp_path / "lzma.mcap"
    chunk = _chunk(b"", declared=3, compression="xz", payload=b"abc")
    p.write_bytes(_with_footer(_header() + chunk))
    with pytest.raises(McapError, match="unsupported compression 'xz'"):
        _all(p)
    path = make_recording()
    data = bytearray(path.read_bytes())
    # The first chunk, where the summary's chunk index (read by the mcap package) puts it.
    # Its record ends with its (uncompressed) records, so its last byte is the last byte of
    # a message's data: flipped, every record still parses and only the chunk's CRC can
    # tell. The data section's CRC fails too, but only at its end: the error must be the
    # chunk's, at the chunk's offset.
    with open(path, "rb") as f:
        first = make_reader(f).get_summary().chunk_indexes[0]  # type: ignore[union-attr]
    off = first.chunk_start_offset
    assert data[off] == 0x06 and first.compression == ""
    data[off + first.chunk_length - 1] ^= 0xFF
    p2 = tmp_path / "crc.mcap"
    p2.write_bytes(bytes(data))
    want = f"{p2}: corrupt chunk at byte {off}: CRC mismatch"
    with pytest.raises(McapError, match=re.escape(want) + "$"):
        _all(p2)
    # a non-strict read skips that chunk alone, for that reason, and reads on
    with McapStream(p2, strict=False) as s:
        kept = [m.data for m in s.messages()]
        assert s.skipped_chunks == [want]
        assert s.end_reason is not None and "data section (CRC mismatch)" in s.end_reason
    assert 0 < len(kept) < len(_all(path))


def test_cdr_decoders_reject_short_and_lying_messages(
    make_recording: Callable[..., Path],
) -> None:
    with McapStream(make_recording(seconds=0.1)) as s:
        msgs = {m.channel.topic: m.data for m in s.messages()}
    imu = msgs["/imu"]
    assert cdr.decode_imu(imu).angular_velocity[2] != 0.0
    for cut in (0, 3, 10, len(imu) - 1):
        with pytest.raises(cdr.CdrError):
            cdr.decode_imu(imu[:cut])
    batch = bytearray(msgs["/mass_state_batch"])
    assert batch_codec.decode(bytes(batch)).shape == (4, 7)
    # a sequence length of 2^32 - 1 must not allocate: it exceeds the message
    lying = bytes(batch[:4]) + struct.pack("<I", 0xFFFFFFFF) + bytes(batch[8:])
    with pytest.raises(cdr.CdrError, match="exceeds"):
        batch_codec.decode(lying)
    with pytest.raises(cdr.CdrError, match="encapsulation"):
        cdr.decode_imu(b"\x00\x00\x00\x00" + imu[4:])
    # the analysis' hand-written Imu read agrees with rosbags' and fails like it
    full = cdr.decode_imu(imu)
    t, rate, yaw, _, _ = cdr.imu_numbers(imu)
    assert (t, rate, yaw) == (full.stamp_ns, full.angular_velocity[2], full.yaw)
    for cut in (0, 3, 10, len(imu) - 1):
        with pytest.raises(cdr.CdrError):
            cdr.imu_numbers(imu[:cut])


_FUZZ_SOURCE: dict[str, bytes] = {}


@pytest.fixture
def fuzz_source(make_recording: Callable[..., Path]) -> bytes:
    if "data" not in _FUZZ_SOURCE:
        _FUZZ_SOURCE["data"] = make_recording(
            "fuzz.mcap", seconds=0.4, chunk_duration=0.1, compression="zstd"
        ).read_bytes()
    return _FUZZ_SOURCE["data"]


@settings(
    max_examples=150,
    deadline=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)
@given(data=st.data())
def test_fuzz_mutated_recordings_give_only_the_clear_error(
    fuzz_source: bytes, tmp_path: Path, data: st.DataObject
) -> None:
    buf = bytearray(fuzz_source)
    for _ in range(data.draw(st.integers(1, 6))):
        kind = data.draw(st.sampled_from(["flip", "set", "cut", "splice", "len"]))
        pos = data.draw(st.integers(0, max(len(buf) - 1, 0)))
        if kind == "flip" and buf:
            buf[pos] ^= 1 << data.draw(st.integers(0, 7))
        elif kind == "set" and buf:
            buf[pos] = data.draw(st.integers(0, 255))
        elif kind == "cut":
            del buf[pos:]
        elif kind == "splice":
            buf[pos:pos] = data.draw(st.binary(max_size=64))
        elif kind == "len" and pos + 8 <= len(buf):
            buf[pos : pos + 8] = struct.pack("<Q", data.draw(st.integers(0, 2**64 - 1)))
    p = tmp_path / "mut.mcap"
    p.write_bytes(bytes(buf))
    for strict in (True, False):
        try:
            _all(p, strict=strict)
        except McapError as exc:
            assert "\n" not in str(exc)
    try:
        analyze_file(p)
    except McapError as exc:
        assert "\n" not in str(exc)


def test_data_section_crc_is_checked(tmp_path: Path) -> None:
    body = _header()
    bad = body + _record(0x0F, struct.pack("<I", zlib.crc32(body) ^ 1))
    p = tmp_path / "dcrc.mcap"
    p.write_bytes(bad + _record(0x02, b"\0" * 20) + MAGIC)
    with pytest.raises(McapError, match="data section"):
        _all(p)
    good = body + _record(0x0F, struct.pack("<I", zlib.crc32(body)))
    p.write_bytes(good + _record(0x02, b"\0" * 20) + MAGIC)
    assert _all(p) == []


def test_summary_section_crc_is_checked(
    make_recording: Callable[..., Path], tmp_path: Path
) -> None:
    path = make_recording()
    data = bytearray(path.read_bytes())
    # the summary's last byte (a value inside its last record, just before the footer record)
    data[len(data) - 8 - 29 - 1] ^= 0xFF
    p = tmp_path / "scrc.mcap"
    p.write_bytes(bytes(data))
    with pytest.raises(McapError, match=r"corrupt summary section \(CRC mismatch\)$"):
        _all(p)
    with McapStream(p, strict=False) as s:
        kept = [m.data for m in s.messages()]
        assert not s.complete and s.end_reason is not None and "summary" in s.end_reason
    assert kept == _all(path)
