"""The Foxglove layout (docs/foxglove/vibrogyro_layout.json) against the messages it reads.

Every path a panel plots must name a topic of the recordings or of the live view and a field
chain that exists in that topic's message definition (rosbags' ROS 2 Kilted type store, not
the project's code), or a field the layout's user scripts output; the panel tree and the
panel configurations must be the same set. The matplotlib preview that docs/foxglove.md
shows instead of a screenshot is drawn from a recorded fixture.
"""

from __future__ import annotations

import json
import math
import re
from pathlib import Path
from typing import Any

import pytest
from rosbags.typesys import Stores, get_typestore

from vibrogyro_ros.contract import LIVE_TOPICS, RECORD_TOPICS, TOPICS
from vibrogyro_ros.layout_preview import (
    LAYOUT,
    load_messages,
    render,
    script_amplitude,
    script_errors,
    split_path,
)

ROOT = Path(__file__).resolve().parents[1]
FIXTURE = ROOT / "test" / "data" / "angle.mcap"
LAYOUT_DOC = json.loads(LAYOUT.read_text(encoding="utf-8"))
STORE = get_typestore(Stores.ROS2_KILTED)


def _leaves(node: Any) -> list[str]:
    if isinstance(node, str):
        return [node]
    return _leaves(node["first"]) + _leaves(node["second"])


def _paths() -> list[str]:
    out = []
    for cfg in LAYOUT_DOC["configById"].values():
        out += [p["value"] for p in cfg.get("paths", [])]
        if "xAxisPath" in cfg:
            out.append(cfg["xAxisPath"]["value"])
    return out


def _script_outputs() -> dict[str, set[str]]:
    """``{output topic: fields of its Output type}`` of every user script."""
    out = {}
    for node in LAYOUT_DOC["userNodes"].values():
        src = node["sourceCode"]
        topic = re.search(r'export const output = "([^"]+)"', src)
        body = re.search(r"type Output = \{(.*?)\n\};", src, re.S)
        assert topic and body, node["name"]
        out[topic.group(1)] = set(re.findall(r"^\s{2}(\w+):", body.group(1), re.M))
    return out


def test_the_panel_tree_holds_every_configured_panel_once() -> None:
    leaves = _leaves(LAYOUT_DOC["layout"])
    assert sorted(leaves) == sorted(LAYOUT_DOC["configById"]) and len(set(leaves)) == len(leaves)
    kinds = {p.split("!")[0] for p in leaves}
    assert kinds == {"Plot", "RawMessages", "DiagnosticSummary"}


def test_user_scripts_read_contract_topics_and_write_script_topics() -> None:
    for node in LAYOUT_DOC["userNodes"].values():
        src = node["sourceCode"]
        inputs = json.loads(re.search(r"export const inputs = (\[[^\]]*\]);", src).group(1))
        assert inputs and all(t.lstrip("/") in TOPICS for t in inputs)
        assert "export default function script(" in src
    assert all(t.startswith("/studio_script/") for t in _script_outputs())


def _resolve(type_name: str, parts: list[str]) -> str:
    """Walk ``parts`` through the definition of ``type_name``; the leaf's base type."""
    t: Any = (2, type_name)  # Nodetype.NAME
    for part in parts:
        m = re.fullmatch(r"(\w+)(?:\[(-?\d+)\])?", part)
        assert m, part
        assert t[0] == 2, f"{part}: not a message"
        fields = dict(STORE.fielddefs[t[1]][1])
        assert m.group(1) in fields, f"{type_name}: no field {m.group(1)!r}"
        kind, sub = fields[m.group(1)]
        t = (kind, sub)
        if m.group(2) is not None:
            assert kind in (3, 4), f"{part}: not an array"  # ARRAY, SEQUENCE
            t = sub[0]
    assert t[0] == 1, f"{parts}: not a number"  # BASE
    return str(t[1][0])


@pytest.mark.parametrize("path", _paths())
def test_every_plotted_path_exists(path: str) -> None:
    scripts = _script_outputs()
    served = {f"/{t}" for t in (*RECORD_TOPICS, *LIVE_TOPICS)}
    topic, parts = split_path(path, served | set(scripts))
    if topic in scripts:
        assert len(parts) == 1 and parts[0] in scripts[topic], path
        return
    assert _resolve(TOPICS[topic.lstrip("/")].type_name, parts) == "float64"


def test_the_panels_on_diagnostics_read_the_identification_topic() -> None:
    cfg = LAYOUT_DOC["configById"]
    assert cfg["DiagnosticSummary!vg_tests"]["topicToRender"] == "/identification"
    assert cfg["RawMessages!vg_solution"]["topicPath"].startswith("/identification.status[:]")


def test_the_preview_draws_a_recording(tmp_path: Path) -> None:
    out = tmp_path / "preview.png"
    render(FIXTURE, out)
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and out.stat().st_size > 20_000


def test_the_preview_scripts_against_closed_forms() -> None:
    messages = load_messages(FIXTURE)
    errors = script_errors(messages)
    imu = {t: m for t, m in messages["/imu"]}
    truth = {t: m for t, m in messages["/imu_truth"]}
    assert len(errors) == len(set(imu) & set(truth)) > 10
    for t, e in errors:
        assert e["rate_error"] == imu[t].angular_velocity.z - truth[t].angular_velocity.z
        q = imu[t].orientation
        assert e["angle"] == pytest.approx(2 * math.atan2(q.z, q.w), abs=1e-15)
        assert -math.pi < e["angle_error"] <= math.pi
    # a line oscillation x = a cos(wt) has amplitude a at every phase: x² + (vx/w)² = a²
    wn = 2.0
    a = 1e-6
    fake = {
        "/mass_state": [
            (t, _joint(a * math.cos(wn * t), 0.0, -a * wn * math.sin(wn * t), 0.0))
            for t in (0.0, 0.3, 1.1, 2.9)
        ]
    }
    for _, out in script_amplitude(fake, wn):
        assert out["amplitude"] == pytest.approx(a, rel=1e-12)


def _joint(x: float, y: float, vx: float, vy: float) -> Any:
    msg = STORE.types["sensor_msgs/msg/JointState"]
    header = STORE.types["std_msgs/msg/Header"](
        stamp=STORE.types["builtin_interfaces/msg/Time"](sec=0, nanosec=0), frame_id=""
    )
    return msg(header=header, name=["x", "y"], position=[x, y], velocity=[vx, vy], effort=[])
