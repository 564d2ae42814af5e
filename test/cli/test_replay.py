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
    broken = tmp_path / "broken.mcap"
    broken.write_bytes((DATA / "rate.mcap").read_bytes()[:40_000])
    assert_clean_error(vibrogyro("replay", str(broken), "--out", str(out)), "truncated")
    assert not out.exists() and not list(tmp_path.glob("*.partial"))
    yaml_bad = tmp_path / "y.yaml"
    yaml_bad.write_text("[unclosed")
    assert_clean_error(
        vibrogyro("replay", src, "--out", str(out), "--params-file", str(yaml_bad)), "YAML"
    )
