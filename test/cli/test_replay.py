"""``vibrogyro replay`` over a committed recording."""

from __future__ import annotations

import json
from pathlib import Path

from mcap_cli_helpers import DATA, assert_clean_error, vibrogyro

from vibrogyro_ros.mcap_io.reader import McapStream

CONFIG = Path(__file__).resolve().parents[2] / "vibrogyro_ros" / "config"


def _imu(path: Path) -> list[bytes]:
    with McapStream(path) as s:
        return [m.data for m in s.messages(topics={"/imu"})]


def test_replay_writes_a_new_recording(tmp_path: Path) -> None:
    out = tmp_path / "replayed.mcap"
    args = ["replay", str(DATA / "rate.mcap"), "--out", str(out)]
    proc = vibrogyro(*args, "--params-file", str(CONFIG / "rate.yaml"))
    assert proc.returncode == 0, proc.stderr
    rep = json.loads(proc.stdout)
    assert rep["imu_messages"] == len(_imu(DATA / "rate.mcap")) > 0
    assert _imu(out) == _imu(DATA / "rate.mcap")
    # other parameters: a different (coarser) estimate of the same motion
    coarse = tmp_path / "coarse.yaml"
    coarse.write_text(
        (CONFIG / "rate.yaml").read_text()
        + "estimator_node:\n  ros__parameters:\n    decimation: 64\n"
    )
    out2 = tmp_path / "coarse.mcap"
    proc = vibrogyro(*args[:2], "--out", str(out2), "--params-file", str(coarse))
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout)["parameters"]["decimation"] == 64
    n_live, n_coarse = len(_imu(DATA / "rate.mcap")), len(_imu(out2))
    assert abs(n_coarse - n_live / 2) <= 1


def test_replay_errors(tmp_path: Path) -> None:
    out = tmp_path / "o.mcap"
    bad = tmp_path / "bad.yaml"
    bad.write_text("estimator_node:\n  ros__parameters:\n    decimation: 0\n")
    src = str(DATA / "rate.mcap")
    assert_clean_error(
        vibrogyro("replay", src, "--out", str(out), "--params-file", str(bad)), "decimation"
    )
    assert not out.exists() and not list(tmp_path.glob("*.partial"))
    assert_clean_error(vibrogyro("replay", src, "--out", src), "must differ")
    # an input named like the output's temporary file (OUT.partial) is refused, untouched
    work = tmp_path / "work"
    work.mkdir()
    named = work / "r.mcap.partial"
    named.write_bytes((DATA / "rate.mcap").read_bytes())
    assert_clean_error(
        vibrogyro("replay", str(named), "--out", str(work / "r.mcap")), "must differ"
    )
    assert named.read_bytes() == (DATA / "rate.mcap").read_bytes()
    # an output that cannot be renamed into place (a non-empty directory): no temporary
    (work / "dir" / "inside").mkdir(parents=True)
    proc = vibrogyro("replay", src, "--out", str(work / "dir"))
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert not (work / "dir.partial").exists()
    broken = tmp_path / "broken.mcap"
    broken.write_bytes((DATA / "rate.mcap").read_bytes()[:40_000])
    assert_clean_error(vibrogyro("replay", str(broken), "--out", str(out)), "truncated")
    assert not out.exists() and not list(tmp_path.glob("*.partial"))
    yaml_bad = tmp_path / "y.yaml"
    yaml_bad.write_text("[unclosed")
    assert_clean_error(
        vibrogyro("replay", src, "--out", str(out), "--params-file", str(yaml_bad)), "YAML"
    )


def test_replay_of_rejected_batches_warns_and_exits_1(tmp_path: Path) -> None:
    # One batch of the recording with a NaN in it: replayed without it, the output complete,
    # one warning line, exit code 1 (not 0: something of the input was not used).
    import numpy as np

    from vibrogyro_ros import batch_codec
    from vibrogyro_ros.mcap_io.writer import RecordingWriter

    src = tmp_path / "nan.mcap"
    with McapStream(DATA / "rate.mcap") as s, RecordingWriter(src) as w:
        seen: set[str] = set()
        k = 0
        for m in s.messages():
            topic = m.channel.topic
            if topic not in seen:
                w.add_channel(topic, s.schemas[m.channel.schema_id].name)
                seen.add(topic)
            data = m.data
            if topic.endswith("mass_state_batch"):
                k += 1
                if k == 10:
                    rows = np.array(batch_codec.decode(data))
                    rows[3, 1] = np.nan
                    data = batch_codec.encode(rows[:, 0], rows[:, 1:5], rows[:, 5:7])
            w.write(topic, bytes(data), log_time=m.log_time, publish_time=m.publish_time)
    out = tmp_path / "out.mcap"
    proc = vibrogyro("replay", str(src), "--out", str(out))
    assert proc.returncode == 1, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "1 of" in lines[0] and "rejected" in lines[0], proc.stderr
    assert "Traceback" not in proc.stderr
    rep = json.loads(proc.stdout)
    assert rep["rejected_batches"] == 1
    assert 0 < rep["imu_messages"] < len(_imu(DATA / "rate.mcap"))
    with McapStream(out) as s:  # a complete, valid recording
        assert sum(1 for _ in s.messages()) > 0 and s.complete


def test_replay_parameter_files_out_of_range_or_mistyped(tmp_path: Path) -> None:
    # Each was a traceback (omega_n² overflowing, tuple() of an int), a silently wrong
    # output (frame_id "None", eps 1e308 giving no imu at exit 0) or an ignored section.
    src = str(DATA / "rate.mcap")
    cases = {
        "estimator_node:\n  ros__parameters:\n    omega_n: 1.0e200\n": r"^.*omega_n: must be in",
        "estimator_node:\n  ros__parameters:\n    eps: 1.0e308\n": r"^.*eps: must be in",
        "estimator_node:\n  ros__parameters:\n    identify_omegas: 5\n": (
            r"^.*identify_omegas: must be a list of numbers, got 5"
        ),
        "estimator_node:\n  ros__parameters:\n    frame_id: null\n": (
            r"^.*frame_id: must be a string, got None"
        ),
        "estimator_node: hello\n": r"^.*section 'estimator_node' is not a mapping",
        "estimator_node:\n  ros__parameters: [1, 2]\n": r"^.*ros__parameters is not a mapping",
    }
    for k, (text, pattern) in enumerate(cases.items()):
        f = tmp_path / f"p{k}.yaml"
        f.write_text(text, encoding="utf-8")
        out = tmp_path / f"o{k}.mcap"
        assert_clean_error(
            vibrogyro("replay", src, "--out", str(out), "--params-file", str(f)), pattern
        )
        assert not out.exists()
    raw = tmp_path / "latin1.yaml"
    raw.write_bytes(b"\xff\xfe\x00garbage")
    assert_clean_error(
        vibrogyro("replay", src, "--out", str(tmp_path / "x.mcap"), "--params-file", str(raw)),
        r"latin1\.yaml is not UTF-8 text",
    )


def test_replay_with_another_grid_says_why_its_batches_are_rejected(tmp_path: Path) -> None:
    # another omega_n, so another dt than the recording's batches: every batch rejected,
    # and the warning gives the estimator's reason instead of "malformed"
    f = tmp_path / "other.yaml"
    f.write_text("estimator_node:\n  ros__parameters:\n    omega_n: 300.0\n", encoding="utf-8")
    out = tmp_path / "o.mcap"
    proc = vibrogyro("replay", str(DATA / "rate.mcap"), "--out", str(out), "--params-file", str(f))
    assert proc.returncode == 1, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "(first: rows: times must step by dt" in lines[0], proc.stderr
    rep = json.loads(proc.stdout)
    # (all but a first one-sample batch, which has no step to check)
    assert rep["rejected_batches"] >= rep["batches"] - 1 > 0
    assert rep["first_rejection"].startswith("rows: times must step by dt")


def test_outputs_that_cannot_be_written_are_refused_before_any_work(tmp_path: Path) -> None:
    # a directory failed only after the whole replay; a missing directory was reported as
    # its temporary OUT.partial; an empty name as "PosixPath('.') has an empty name"
    src = str(DATA / "rate.mcap")
    for cmd in (["replay", src, "--out"], ["mcap", "recover", src]):
        assert_clean_error(vibrogyro(*cmd, str(tmp_path)), r"is a directory, not an output")
        assert_clean_error(
            vibrogyro(*cmd, str(tmp_path / "nodir" / "x.mcap")), r"nodir does not exist"
        )
        assert_clean_error(vibrogyro(*cmd, ""), r"not a file name for the output")
    assert list(tmp_path.iterdir()) == []
