"""recover(): an interrupted recording becomes a complete, indexed one with the same messages."""

from __future__ import annotations

import random
import struct
from collections.abc import Callable
from pathlib import Path

import pytest
from mcap.reader import make_reader

from vibrogyro_ros.mcap_io.reader import McapError, McapStream
from vibrogyro_ros.mcap_io.recover import RECOVERY_METADATA_NAME, recover


def _msgs(path: Path, *, strict: bool = True) -> list[tuple[str, int, bytes]]:
    with McapStream(path, strict=strict) as s:
        return [(m.channel.topic, m.log_time, m.data) for m in s.messages()]


def test_recovering_a_complete_file_keeps_everything(
    make_recording: Callable[..., Path], tmp_path: Path
) -> None:
    src = make_recording(compression="zstd")
    out = tmp_path / "out.mcap"
    rep = recover(src, out, compression="lz4")
    assert rep.source_complete and rep.messages == 300 and rep.end_reason is None
    assert _msgs(out) == _msgs(src)
    with open(out, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary is not None and summary.statistics is not None
        assert summary.statistics.message_count == 300
        meta = {m.name: m.metadata for m in reader.iter_metadata()}
    assert "vibrogyro" in meta and meta[RECOVERY_METADATA_NAME]["messages"] == "300"
    with McapStream(out) as s:
        list(s.messages())
        qos = [c.metadata["offered_qos_profiles"] for c in s.channels.values()]
    assert all("reliability: reliable" in q for q in qos)


def test_truncated_at_random_points(make_recording: Callable[..., Path], tmp_path: Path) -> None:
    src = make_recording(chunk_duration=0.1)
    full = _msgs(src)
    data = src.read_bytes()
    summary_start = struct.unpack_from("<Q", data, len(data) - 37 + 9)[0]
    rng = random.Random(7)
    for k in range(12):
        cut = rng.randint(len(data) // 10, len(data) - 1)
        damaged = tmp_path / f"d{k}.mcap"
        damaged.write_bytes(data[:cut])
        out = tmp_path / f"r{k}.mcap"
        rep = recover(damaged, out)
        got = _msgs(out)
        assert not rep.source_complete or cut >= len(data) - 40
        assert got == full[: len(got)]
        assert len(got) == len(_msgs(damaged, strict=False))
        if cut >= summary_start - 13:  # every chunk intact (data-end record is 13 bytes)
            assert len(got) == len(full)
        assert not (tmp_path / f"r{k}.mcap.partial").exists()


def test_nothing_recoverable_leaves_no_output(
    make_recording: Callable[..., Path], tmp_path: Path
) -> None:
    src = make_recording()
    damaged = tmp_path / "tiny.mcap"
    damaged.write_bytes(src.read_bytes()[:300])
    out = tmp_path / "none.mcap"
    with pytest.raises(McapError, match="nothing recoverable"):
        recover(damaged, out)
    assert not out.exists() and not (tmp_path / "none.mcap.partial").exists()
    with pytest.raises(McapError, match="must differ"):
        recover(src, src)
    bad = tmp_path / "text.mcap"
    bad.write_text("not mcap")
    with pytest.raises(McapError, match="not an MCAP"):
        recover(bad, out)
    assert not out.exists()


def test_an_input_named_like_the_outputs_temporary_file_is_refused(
    make_recording: Callable[..., Path], tmp_path: Path
) -> None:
    # The output is written to OUT.partial first: an input of that name would be truncated
    # by the write and then deleted.
    src = make_recording()
    work = tmp_path / "work"
    work.mkdir()
    named = work / "out.mcap.partial"
    named.write_bytes(src.read_bytes())
    with pytest.raises(McapError, match="must differ"):
        recover(named, work / "out.mcap")
    assert named.read_bytes() == src.read_bytes()
    assert not (work / "out.mcap").exists()


def test_an_output_that_cannot_be_renamed_into_place_leaves_no_temporary(
    make_recording: Callable[..., Path], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    src = make_recording()
    # a directory where OUT should go is refused before any work now
    taken = tmp_path / "taken"
    (taken / "inside").mkdir(parents=True)
    with pytest.raises(McapError, match="is a directory"):
        recover(src, taken)
    assert not (tmp_path / "taken.partial").exists()
    # and a rename that fails at the end (a full disk, a race) leaves no temporary either

    def refuse(a: object, b: object) -> None:
        raise OSError("rename refused")

    monkeypatch.setattr("vibrogyro_ros.mcap_io.recover.os.replace", refuse)
    out = tmp_path / "out.mcap"
    with pytest.raises(OSError, match="rename refused"):
        recover(src, out)
    assert not out.exists() and not (tmp_path / "out.mcap.partial").exists()


def test_a_damaged_chunk_inside_the_file_loses_only_its_own_messages(
    make_recording: Callable[..., Path], tmp_path: Path
) -> None:
    # One flipped byte inside the third chunk's compressed data: its CRC fails, but its
    # record length is intact, so the chunks after it are kept.
    src = make_recording(chunk_duration=0.25, compression="none")
    data = bytearray(src.read_bytes())
    offsets, pos = [], 8
    while True:
        op, length = struct.unpack_from("<BQ", data, pos)
        if op == 0x06:  # chunk
            offsets.append(pos)
        if op == 0x0F:  # data end
            break
        pos += 9 + length
    assert len(offsets) >= 6
    third = offsets[2]
    data[third + 9 + 40 + 100] ^= 0xFF  # inside the chunk's records, past its header
    damaged = tmp_path / "damaged.mcap"
    damaged.write_bytes(bytes(data))
    with pytest.raises(McapError, match="CRC mismatch"):
        _msgs(damaged)  # a strict read refuses it
    out = tmp_path / "out.mcap"
    rep = recover(damaged, out)
    assert rep.chunks_skipped == 1
    full = _msgs(src)
    got = _msgs(out)
    lost = [m for m in full if m not in got]
    assert 0 < len(lost) < len(full) / len(offsets) * 2  # about one chunk's worth
    assert got == [m for m in full if m not in lost]  # the rest, in order
    assert got[-1] == full[-1]  # the chunks after the damaged one are there


def test_a_damaged_first_chunk_keeps_the_later_chunks_through_the_summary(
    make_recording: Callable[..., Path], tmp_path: Path
) -> None:
    # The first chunk holds every schema and channel record: with it damaged, the later
    # chunks' messages were all "on an unknown channel" and nothing was recoverable. The
    # summary section repeats the definitions.
    src = make_recording(chunk_duration=0.25, compression="none")
    data = bytearray(src.read_bytes())
    pos = 8
    while True:
        op, length = struct.unpack_from("<BQ", data, pos)
        if op == 0x06:  # the first chunk
            break
        pos += 9 + length
    data[pos + 9 + 40 + 100] ^= 0xFF
    damaged = tmp_path / "damaged.mcap"
    damaged.write_bytes(bytes(data))
    out = tmp_path / "out.mcap"
    rep = recover(damaged, out)
    assert rep.chunks_skipped == 1
    full, got = _msgs(src), _msgs(out)
    lost = [m for m in full if m not in got]
    assert 0 < len(lost) < len(full) / 3 and got == [m for m in full if m not in lost]
    assert got[-1] == full[-1]
    # the schemas and channels were there before any message of the data section
    with McapStream(damaged, strict=False) as s:
        assert {c.topic for c in s.channels.values()} == {t for t, _, _ in full}
    # a summary that fails its CRC is not trusted: one changed byte of a channel's topic
    # there would have put the later messages on a topic the recording never had
    (summary_start,) = struct.unpack_from("<Q", data, len(data) - 8 - 29 + 9)
    topic = b"/imu_truth"
    at = bytes(data).index(topic, summary_start)
    data[at + 2] ^= 0x01
    both = tmp_path / "both.mcap"
    both.write_bytes(bytes(data))
    with McapStream(both, strict=False) as s:
        assert s.channels == {}
    with pytest.raises(McapError, match="nothing recoverable"):
        recover(both, tmp_path / "out2.mcap")


def test_recover_command_warns_of_skipped_chunks(
    make_recording: Callable[..., Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from vibrogyro_ros.cli.main import main

    src = make_recording(chunk_duration=0.25, compression="none")
    data = bytearray(src.read_bytes())
    pos, seen = 8, 0
    while True:  # to the third chunk (the first holds the channel records)
        op, length = struct.unpack_from("<BQ", data, pos)
        seen += op == 0x06
        if seen == 3:
            break
        pos += 9 + length
    data[pos + 9 + 40 + 100] ^= 0xFF
    damaged = tmp_path / "damaged.mcap"
    damaged.write_bytes(bytes(data))
    assert main(["mcap", "recover", str(damaged), str(tmp_path / "out.mcap")]) == 0
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "1 damaged chunk(s) passed over" in err[0], err
