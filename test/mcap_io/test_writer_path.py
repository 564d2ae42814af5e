"""RecordingWriter's own write path: large messages uncopied, CRCs, a pipe, every channel counted.

Read back by the ``mcap`` package's reader with CRC validation (an implementation
independent of the writer) and by our :class:`McapStream`, which also checks the data
section's CRC that the writer combines rather than computes over the bytes again.
"""

from __future__ import annotations

import os
import random
import threading
import zlib
from pathlib import Path

import pytest
from mcap.reader import make_reader

from vibrogyro_ros.mcap_io.crc import crc32_combine
from vibrogyro_ros.mcap_io.reader import McapStream
from vibrogyro_ros.mcap_io.writer import LARGE_MESSAGE, RecordingWriter, WriterOptions


def _payloads() -> list[bytes]:
    # small and large messages, the large ones of several sizes (a batch is 1.79 MB)
    rng = random.Random(7)
    sizes = [10, LARGE_MESSAGE - 1, LARGE_MESSAGE, 300_000, 1_792_068, 5, 70_000]
    return [rng.randbytes(n) for n in sizes * 3]


def _write(path: Path, payloads: list[bytes], compression: str = "none") -> None:
    opts = WriterOptions(compression=compression, chunk_duration=3600.0, chunk_bytes=2_000_000)
    with RecordingWriter(path, options=opts) as w:
        w.add_channel("/big", "std_msgs/msg/Float64MultiArray")
        w.add_channel("/never", "sensor_msgs/msg/Imu")
        for k, data in enumerate(payloads):
            w.write("/big", data, log_time=k * 1000)


def _read_back(path: Path) -> list[bytes]:
    with path.open("rb") as f:
        reader = make_reader(f, validate_crcs=True)
        got = [m.data for _s, _c, m in reader.iter_messages()]
    with McapStream(path) as s:  # verifies the chunk and data-section CRCs
        assert [m.data for m in s.messages()] == got
        assert s.complete
    return got


@pytest.mark.parametrize("compression", ["none", "zstd", "lz4"])
def test_every_message_comes_back_with_valid_crcs(tmp_path: Path, compression: str) -> None:
    payloads = _payloads()
    path = tmp_path / f"{compression}.mcap"
    _write(path, payloads, compression)
    assert _read_back(path) == payloads
    with path.open("rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None and summary.statistics is not None
    # every channel is counted in the summary, also the one without a message
    counts = {
        summary.channels[c].topic: n for c, n in summary.statistics.channel_message_counts.items()
    }
    assert counts == {"/big": len(payloads), "/never": 0}
    assert len(summary.chunk_indexes) > 1


def test_a_large_message_is_kept_by_reference_until_written(tmp_path: Path) -> None:
    big = os.urandom(1_792_068)
    small = b"x" * 100
    with RecordingWriter(tmp_path / "ref.mcap", options=WriterOptions(chunk_bytes=1 << 30)) as w:
        w.add_channel("/big", "std_msgs/msg/Float64MultiArray")
        w.write("/big", big, log_time=1)
        w.write("/big", small, log_time=2)
        pieces = w._chunk.pieces
        # the very object the subscription delivered: no copy before the file
        assert any(p is big for p in pieces)
        # a small one is joined with its 31-byte record header (one small copy)
        assert not any(p is small for p in pieces) and pieces[-1].endswith(small)
    assert _read_back(tmp_path / "ref.mcap") == [big, small]


def test_the_output_may_be_a_pipe(tmp_path: Path) -> None:
    # nothing seeks or asks the position; fsync of a pipe has nothing to do
    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    received = bytearray()

    def drain() -> None:
        with fifo.open("rb") as f:
            while chunk := f.read(65536):
                received.extend(chunk)

    t = threading.Thread(target=drain)
    t.start()
    payloads = _payloads()
    _write(fifo, payloads)
    t.join(timeout=60)
    copy = tmp_path / "copy.mcap"
    copy.write_bytes(received)
    assert _read_back(copy) == payloads


@pytest.mark.parametrize(("la", "lb"), [(0, 0), (1, 0), (0, 5), (3, 7), (100, 1_792_068)])
def test_crc32_combine_is_the_crc_of_the_concatenation(la: int, lb: int) -> None:
    a, b = os.urandom(la), os.urandom(lb)
    assert crc32_combine(zlib.crc32(a), zlib.crc32(b), lb) == zlib.crc32(a + b)
    # with a running start value, as the data section's CRC is carried
    start = zlib.crc32(b"MCAP")
    assert crc32_combine(zlib.crc32(a, start), zlib.crc32(b), lb) == zlib.crc32(a + b, start)
