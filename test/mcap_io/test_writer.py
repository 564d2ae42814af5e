"""RecordingWriter's chunking, time fields and fsync, read back by the ``mcap`` package.

The chunks are counted from the summary's chunk indexes and the messages' times read with
``mcap.reader`` (an implementation independent of the writer and of our own reader).
"""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path

import pytest
from mcap.reader import make_reader

from vibrogyro_ros.mcap_io import writer as writer_mod
from vibrogyro_ros.mcap_io.reader import McapStream
from vibrogyro_ros.mcap_io.writer import RecordingWriter, WriterOptions

#: 20 messages of 1000 bytes, 1 ms apart, against a 2500-byte chunk bound: the third
#: message of a chunk crosses it, counted with or without the 31-byte message-record
#: overhead (2062 < 2500 <= 3093, 2000 < 2500 <= 3000), so the chunks hold messages 0-2,
#: 3-5, …, 15-17 and 18-19: seven.
N_MESSAGES, PAYLOAD, CHUNK_BYTES = 20, 1000, 2500
EXPECTED_CHUNKS = [(3 * i, min(3 * i + 2, N_MESSAGES - 1)) for i in range(7)]


def _write_by_size(path: Path, *, fsync: bool = False) -> None:
    # An hour-long chunk_duration: only the byte bound can close a chunk.
    opts = WriterOptions(chunk_duration=3600.0, chunk_bytes=CHUNK_BYTES, fsync=fsync)
    with RecordingWriter(path, options=opts) as w:
        w.add_channel("/imu", "sensor_msgs/msg/Imu")
        for k in range(N_MESSAGES):
            # explicit log times: the payload is never decoded, any bytes will do
            w.write("/imu", bytes([k]) * PAYLOAD, log_time=k * 1_000_000)


def _chunk_spans(path: Path) -> list[tuple[int, int]]:
    """(first, last) message number of each chunk, from the summary's chunk indexes."""
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None
    assert summary.statistics is not None
    assert summary.statistics.chunk_count == len(summary.chunk_indexes)
    return [
        (c.message_start_time // 1_000_000, c.message_end_time // 1_000_000)
        for c in sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset)
    ]


def test_chunk_bytes_closes_a_chunk_by_size(tmp_path: Path) -> None:
    path = tmp_path / "size.mcap"
    _write_by_size(path)
    assert _chunk_spans(path) == EXPECTED_CHUNKS
    # every message is in the file, in order, and our own reader agrees on the chunks
    with open(path, "rb") as f:
        logs = [m.log_time for _s, _c, m in make_reader(f, validate_crcs=True).iter_messages()]
    assert logs == [k * 1_000_000 for k in range(N_MESSAGES)]
    with McapStream(path) as s:
        assert len(list(s.messages())) == N_MESSAGES
        assert s.complete and s.chunk_count == len(EXPECTED_CHUNKS)


def test_publish_time_defaults_to_the_log_time(
    make_recording: Callable[..., Path], tmp_path: Path
) -> None:
    # Log times from the messages' own stamps (the fixture passes none): publish time the same.
    path = make_recording(seconds=0.5)
    with open(path, "rb") as f:
        msgs = [m for _s, _c, m in make_reader(f).iter_messages(log_time_order=False)]
    assert len(msgs) == 75
    # 25 stamps of the two Imu topics, 25 last-sample times of the batches (3/200 s later)
    assert len({m.log_time for m in msgs}) == 50
    assert all(m.publish_time == m.log_time for m in msgs)
    # an explicit log time carries over the same way; an explicit publish time is kept
    path = tmp_path / "pub.mcap"
    with RecordingWriter(path) as w:
        w.add_channel("/imu", "sensor_msgs/msg/Imu")
        w.write("/imu", b"\0" * 8, log_time=123_456_789)
        w.write("/imu", b"\0" * 8, log_time=200_000_000, publish_time=7)
    with open(path, "rb") as f:
        times = [(m.log_time, m.publish_time) for _s, _c, m in make_reader(f).iter_messages()]
    assert times == [(123_456_789, 123_456_789), (200_000_000, 7)]


@pytest.mark.parametrize("fsync", [False, True])
def test_fsync_after_every_chunk(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, fsync: bool
) -> None:
    # os.fsync wrapped (it still syncs): with fsync=True, once when the header and the
    # metadata are flushed at opening, once per chunk closed while writing (six), once at
    # close (the last chunk, summary, footer): chunks + 1 = 8 calls, all on the file's
    # descriptor. Without it, close's own sync alone.
    path = tmp_path / "sync.mcap"
    real = os.fsync
    calls: list[int] = []

    def counting(fd: int) -> None:
        assert os.path.samefile(f"/proc/self/fd/{fd}", path)
        calls.append(fd)
        real(fd)

    monkeypatch.setattr(writer_mod.os, "fsync", counting)
    _write_by_size(path, fsync=fsync)
    assert len(calls) == (len(EXPECTED_CHUNKS) + 1 if fsync else 1)
    # the file is a valid recording either way
    assert _chunk_spans(path) == EXPECTED_CHUNKS
    with open(path, "rb") as f:
        assert sum(1 for _ in make_reader(f, validate_crcs=True).iter_messages()) == N_MESSAGES
    with McapStream(path) as s:
        assert len(list(s.messages())) == N_MESSAGES and s.complete
