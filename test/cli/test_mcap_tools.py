"""``vibrogyro mcap info`` and ``vibrogyro mcap recover``."""

from __future__ import annotations

import json
from pathlib import Path

from mcap_cli_helpers import DATA, assert_clean_error, vibrogyro


def test_info() -> None:
    proc = vibrogyro("mcap", "info", str(DATA / "rate.mcap"))
    assert proc.returncode == 0, proc.stderr
    info = json.loads(proc.stdout)
    assert info["profile"] == "ros2" and info["complete"]
    topics = {t["topic"]: t for t in info["topics"]}
    assert topics["/imu"]["type"] == "sensor_msgs/msg/Imu" and topics["/imu"]["count"] > 0
    assert "vibrogyro" in info["metadata"]


def test_recover_an_interrupted_file(tmp_path: Path) -> None:
    data = (DATA / "rate.mcap").read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: len(data) * 2 // 3])
    assert_clean_error(vibrogyro("mcap", "info", str(cut)), "truncated")
    part = vibrogyro("mcap", "info", "--partial", str(cut))
    assert part.returncode == 0 and not json.loads(part.stdout)["complete"]
    out = tmp_path / "fixed.mcap"
    proc = vibrogyro("mcap", "recover", str(cut), str(out))
    assert proc.returncode == 0, proc.stderr
    rep = json.loads(proc.stdout)
    assert rep["messages"] == json.loads(part.stdout)["message_count"] > 0
    info = json.loads(vibrogyro("mcap", "info", str(out)).stdout)
    assert info["complete"] and info["message_count"] == rep["messages"]


def test_recover_errors(tmp_path: Path) -> None:
    text = tmp_path / "t.mcap"
    text.write_text("x" * 100)
    out = tmp_path / "o.mcap"
    assert_clean_error(vibrogyro("mcap", "recover", str(text), str(out)), "not an MCAP file")
    assert not out.exists() and not list(tmp_path.glob("*.partial"))
    assert_clean_error(vibrogyro("mcap", "recover", str(tmp_path / "no"), str(out)), "no such")
