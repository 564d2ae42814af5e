"""MCAP replay tests on the committed recordings of the real pipeline (test/data/*.mcap).

For each operating mode: the recording opens in rosbags and mcap_ros2 (every message
deserialized), replaying it reproduces the committed live ``imu`` / ``identification``
messages byte for byte (a change in the estimator shows up here — regenerate the fixtures
with ``test/data/regenerate.sh`` when it is intended), the replayed estimates agree with the
recorded truth, and ``vibrogyro analyze`` agrees with the same figures computed from the
messages as rosbags decodes them.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rosbags.rosbag2.storage_mcap import McapReader
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from scipy.optimize import brentq

from vibrogyro_ros.analysis import analyze_file
from vibrogyro_ros.contract import MODES
from vibrogyro_ros.mcap_io import cdr
from vibrogyro_ros.mcap_io.reader import McapStream, read_statistics
from vibrogyro_ros.mcap_io.runconfig import load_params_file, true_stiffness
from vibrogyro_ros.replay import replay

DATA = Path(__file__).resolve().parents[1] / "data"
CONFIG = Path(__file__).resolve().parents[2] / "vibrogyro_ros" / "config"
SEP = "\n" + "=" * 80 + "\n"


def _fixture(mode: str) -> Path:
    p = DATA / f"{mode}.mcap"
    if not p.exists():
        pytest.fail(f"missing fixture {p}: run test/data/regenerate.sh")
    return p


def _by_topic(path: Path, topic: str) -> list[tuple[int, bytes]]:
    with McapStream(path) as s:
        return [(m.log_time, m.data) for m in s.messages(topics={topic})]


def _overrides(path: Path, mode: str) -> dict[str, object] | None:
    # Recordings made before the run configuration was stored need the mode's file.
    with McapStream(path) as s:
        for _ in s.messages():
            break
        cfg = json.loads(s.metadata.get("vibrogyro", {}).get("config_json", "{}"))
    has = any(k in cfg for k in ("estimator_node", "/**", "nodes"))
    return None if has else load_params_file(CONFIG / f"{mode}.yaml")


@pytest.mark.parametrize("mode", MODES)
def test_fixture_is_small_complete_and_opens_everywhere(mode: str) -> None:
    path = _fixture(mode)
    assert path.stat().st_size < 1_000_000
    assert read_statistics(path) is not None
    # every message deserializes in rosbags (an independent reader)
    n = sum(len(v) for v in _rosbags_messages(path).values())
    with open(path, "rb") as f:
        decoded = sum(
            1 for _ in make_reader(f, decoder_factories=[DecoderFactory()]).iter_decoded_messages()
        )
    assert n == decoded > 0


@pytest.mark.parametrize("mode", MODES)
def test_replay_reproduces_the_live_estimates_exactly(mode: str, tmp_path: Path) -> None:
    path = _fixture(mode)
    out = tmp_path / f"{mode}_replay.mcap"
    report = replay(path, out, overrides=_overrides(path, mode))
    assert report.rejected_batches == 0 and report.gaps == 0
    for topic in ("/imu", "/identification"):
        live = _by_topic(path, topic)
        again = _by_topic(out, topic)
        if topic == "/identification":
            # values and stamps; DDS adds no padding difference here but keep it semantic
            live_v = [cdr.decode_diagnostic_array(d) for _, d in live]
            again_v = [cdr.decode_diagnostic_array(d) for _, d in again]
            assert again_v == live_v, "identification changed: regenerate fixtures if intended"
        else:
            assert len(again) == len(live)
            assert again == live, "imu changed: regenerate test/data with regenerate.sh if intended"
    # the replayed recording opens in rosbags too, and its imu values are what the
    # project's own decoder reads
    ours = [cdr.decode_imu(d) for _, d in _by_topic(out, "/imu")]
    theirs = [m for _, m in _rosbags_messages(out).get("imu", [])]
    assert len(theirs) == len(ours)
    assert ours or mode == "identify"  # (identification publishes no imu)
    for a, b in zip(ours, theirs, strict=True):
        assert a.stamp_ns == b.header.stamp.sec * 10**9 + b.header.stamp.nanosec
        assert a.angular_velocity[2] == b.angular_velocity.z
        assert list(a.orientation) == [
            b.orientation.x,
            b.orientation.y,
            b.orientation.z,
            b.orientation.w,
        ]
    # every topic the estimator does not publish was copied untouched (times and bytes)
    for topic in ("/mass_state_batch", "/mass_state", "/imu_truth", "/angular_rate_profile"):
        assert _by_topic(out, topic) == _by_topic(path, topic), topic
    assert _by_topic(out, "/clock") == _by_topic(path, "/clock")


@pytest.mark.parametrize("mode", ["rate", "angle"])
def test_replay_with_the_free_estimator_options_keeps_the_accuracy(
    mode: str, tmp_path: Path
) -> None:
    # A researcher's replay with other estimator settings: angle_average and rate_fusion
    # (the estimators that reach the Cramér–Rao bounds under noise) over the recorded
    # noise-free batches keep the paper estimators' accuracy against the recorded truth.
    from vibrogyro_ros.analysis import AnalysisOptions

    out = tmp_path / f"{mode}_options.mcap"
    opts = {"/**": {"ros__parameters": {"angle_average": True, "rate_fusion": True}}}
    report = replay(_fixture(mode), out, overrides=opts)
    assert report.rejected_batches == 0 and report.gaps == 0
    assert report.parameters["angle_average"] and report.parameters["rate_fusion"]
    assert _by_topic(out, "/imu") != _by_topic(_fixture(mode), "/imu")  # they took effect
    res = analyze_file(out, options=AnalysisOptions(settle=None)).summary
    assert res["counts"]["paired"] >= 20
    assert res["rate_error"]["rms"] < 1e-9
    assert res["angle_error"]["max_abs"] < 1e-9


# Accuracy of the estimates against the recorded truth, per mode (after settling).
TOLERANCE = {"rate": (1e-9, 1e-9), "angle": (1e-9, 1e-9), "forced": (1e-3, None)}
SETTLE = {"rate": None, "angle": None, "forced": 1.2}


@pytest.mark.parametrize("mode", ["rate", "angle", "forced"])
def test_estimates_agree_with_the_recorded_truth(mode: str) -> None:
    from vibrogyro_ros.analysis import AnalysisOptions

    res = analyze_file(_fixture(mode), options=AnalysisOptions(settle=SETTLE[mode])).summary
    rate_tol, angle_tol = TOLERANCE[mode]
    assert res["counts"]["paired"] >= 20
    assert res["rate_error"]["rms"] < rate_tol
    if angle_tol is not None:
        assert res["angle_error"]["max_abs"] < angle_tol


def test_identification_finds_the_configured_stiffness() -> None:
    res = analyze_file(_fixture("identify")).summary
    est = res["identification"]["estimated"]
    true = true_stiffness(load_params_file(CONFIG / "identify.yaml"))
    assert true is not None
    for k in ("k_xx", "k_yy", "k_xy"):
        assert est[k] == pytest.approx(true[k], abs=1e-9)


def _rosbags_messages(path: Path) -> dict[str, list[tuple[int, Any]]]:
    """Every message of ``path`` decoded by rosbags (an independent reader), per topic."""
    reader = McapReader(path)
    reader.open()
    try:
        store = get_typestore(Stores.EMPTY)
        for c in reader.connections:
            head, *deps = c.msgdef.data.split(SEP)
            types = get_types_from_msg(head, c.msgtype)
            for d in deps:
                name, _, body = d.partition("\n")
                types.update(get_types_from_msg(body, name.removeprefix("MSG: ")))
            store.register(types)
        out: dict[str, list[tuple[int, Any]]] = {}
        for conn, t, data in reader.messages(reader.connections):
            out.setdefault(conn.topic.lstrip("/"), []).append(
                (t, store.deserialize_cdr(data, conn.msgtype))
            )
        return out
    finally:
        reader.close()


def _imu_arrays(msgs: list[tuple[int, Any]]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Stamps (s), Ωz and yaw (from the quaternion) of rosbags-decoded Imu messages."""
    t = np.array([m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec for _, m in msgs])
    rate = np.array([m.angular_velocity.z for _, m in msgs])
    yaw = np.array([2.0 * math.atan2(m.orientation.z, m.orientation.w) for _, m in msgs])
    return t, rate, yaw


@pytest.mark.parametrize("mode", ["rate", "angle", "forced"])
def test_analysis_agrees_with_an_independent_reading(mode: str) -> None:
    # vibrogyro analyze's counts, settling time and errors, recomputed from the messages as
    # rosbags decodes them: truth interpolated linearly at the estimates' stamps, angles
    # compared modulo 2π, after the forced transient's fall to 1e-5 ((1 + u) e^-u = 1e-5 at
    # u = εt/2, solved here by brentq; none in the free modes).
    path = _fixture(mode)
    s = analyze_file(path).summary
    msgs = _rosbags_messages(path)
    for topic in ("imu", "imu_truth", "identification", "mass_state"):
        assert s["counts"][topic] == len(msgs.get(topic, [])), topic
    eps = float(load_params_file(CONFIG / f"{mode}.yaml")["/**"]["ros__parameters"]["eps"])
    u = brentq(lambda u: (1.0 + u) * math.exp(-u) - 1e-5, 1.0, 50.0, xtol=1e-14)
    settle = 2.0 * u / eps if mode == "forced" else 0.0
    assert s["settle_s"] == pytest.approx(settle, rel=1e-6)
    te, re, ye = _imu_arrays(msgs["imu"])
    tt, rt, yt = _imu_arrays(msgs["imu_truth"])
    order = np.argsort(tt, kind="stable")
    tt, rt, yt = tt[order], rt[order], np.unwrap(yt[order])
    inside = (te >= tt[0]) & (te <= tt[-1])
    assert s["counts"]["unmatched"] == int(np.sum(~inside))
    use = inside & (te >= tt[0] + settle)
    rate_err = re[use] - np.interp(te[use], tt, rt)
    angle_err = (ye[use] - np.interp(te[use], tt, yt) + math.pi) % (2 * math.pi) - math.pi
    for key, err in (("rate_error", rate_err), ("angle_error", angle_err)):
        got = s[key]
        assert got["n"] == err.size >= 20
        assert got["rms"] == pytest.approx(math.sqrt(np.mean(err**2)), rel=1e-6, abs=1e-14)
        assert got["max_abs"] == pytest.approx(np.max(np.abs(err)), rel=1e-6, abs=1e-14)
        assert got["mean"] == pytest.approx(np.mean(err), rel=1e-6, abs=1e-14)
    assert s["limits"] is None  # noise-free recordings: no limit to compare with
