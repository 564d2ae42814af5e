"""runner.summary: ``vibrogyro run`` reports the errors ``vibrogyro analyze`` reports.

Both go through :mod:`vibrogyro_ros.core.error_stats`. Here the messages of a recording are
fed to the runner's own subscriber callbacks (:class:`~vibrogyro_ros.runner.Monitor`, as
rclpy hands them over) and the runner's figures are compared with the analysis of the same
file: equal, bit for bit, on the same time window, NaN samples included.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import pytest
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import Imu

from vibrogyro_ros import conversions as cv
from vibrogyro_ros.analysis import AnalysisOptions, analyze_file
from vibrogyro_ros.mcap_io.reader import McapStream
from vibrogyro_ros.mcap_io.writer import RecordingWriter
from vibrogyro_ros.runner import Monitor, compare_with_truth, comparison_summary, format_summary

DATA = Path(__file__).resolve().parents[1] / "data"


def _monitor_of(path: Path, settle: float = 0.0) -> Monitor:
    """What the runner's subscriber would have seen of the recording's imu and imu_truth."""
    mon = Monitor(settle=settle, keep_messages=True)
    with McapStream(path) as stream:
        for m in stream.messages(topics=lambda t: t.rsplit("/", 1)[-1] in ("imu", "imu_truth")):
            msg = deserialize_message(m.data, Imu)
            if m.channel.topic.endswith("imu_truth"):
                mon.on_truth(msg)
            else:
                mon.on_imu(msg)
    return mon


def _streamed(path: Path, settle: float) -> dict[str, Any]:
    """The run's error figures as its monitor streams them (the summary's computation)."""
    return comparison_summary(_monitor_of(path, settle).comparison())


def _agree(run: dict[str, Any], analysis: dict[str, Any]) -> None:
    counts = analysis["counts"]
    assert run["matched"] == counts["paired"] == analysis["rate_error"]["n"]
    assert run["rate_error_rms"] == analysis["rate_error"]["rms"]
    assert run["rate_error_max"] == analysis["rate_error"]["max_abs"]
    assert run["angle_error_rms"] == analysis["angle_error"]["rms"]
    assert run["angle_error_max"] == analysis["angle_error"]["max_abs"]
    for key in ("no_rate_estimate", "no_angle_estimate", "nonfinite_truth"):
        assert run[key] == counts[key], key


@pytest.mark.parametrize("mode", ["rate", "angle", "forced"])
def test_run_and_analyze_report_the_same_errors_of_a_recorded_run(mode: str) -> None:
    path = DATA / f"{mode}.mcap"
    recorded = json.loads((DATA / f"{mode}.run.json").read_text())  # the run's own summary
    mon = _monitor_of(path)
    assert mon.imu_count == recorded["imu_messages"]
    assert mon.truth_count == recorded["imu_truth_messages"]
    # both windows open settle s after the first truth sample; the recorded run opened its
    # own at error_from_t (sim time), where no estimate before the first truth is paired
    t_first = mon.truth_rows[0][0] * 1e-9
    settle = max(0.0, float(recorded["error_from_t"]) - t_first)
    for s in (0.0, settle, 0.25):
        a = analyze_file(path, options=AnalysisOptions(settle=s)).summary
        r = _streamed(path, s)
        _agree(r, a)
        assert r["matched"] >= 20
    # and what the run printed then: the same counts and rate figures; the angle figures
    # to rounding (the run unwrapped and wrapped angles by other formulas then)
    r = _streamed(path, settle)
    assert r["error_from_t"] == pytest.approx(
        max(t_first, recorded["error_from_t"]), rel=1e-15, abs=1e-15
    )
    for key in ("matched", "rate_error_rms", "rate_error_max", "rate_true_max"):
        assert r[key] == recorded[key], key
    for key in ("angle_error_rms", "angle_error_max"):
        assert r[key] == pytest.approx(recorded[key], rel=1e-12, abs=1e-15), key
    # on their defaults, run and analyze leave out the same start-up time
    a = analyze_file(path).summary
    r = _streamed(path, a["settle_s"])
    _agree(r, a)


def _imu_msg(t: float, rate: float, yaw: float, *, no_rate: bool = False) -> Imu:
    m = cv.imu_truth_msg(t=t, omega=(0.0, 0.0, rate), phi=yaw, frame_id="g")
    if no_rate:
        m.angular_velocity_covariance[0] = -1.0  # REP 145: not provided
    return m


def test_run_and_analyze_leave_out_and_count_the_same_nan_samples(tmp_path: Path) -> None:
    path = tmp_path / "nan.mcap"
    with RecordingWriter(path, config={}) as w:
        w.add_channel("/imu", "sensor_msgs/msg/Imu")
        w.add_channel("/imu_truth", "sensor_msgs/msg/Imu")
        for k in range(200):
            t = 0.01 * k
            true_rate, true_yaw = 1.0 + 0.5 * math.sin(t), 3.0 * t  # the yaw wraps
            truth = _imu_msg(t, true_rate, true_yaw if k != 50 else math.nan)
            w.write("/imu_truth", bytes(serialize_message(truth)))
            te = t + 0.002  # between truth samples
            est_rate = 1.0 + 0.5 * math.sin(te) + 1e-4 * math.cos(7 * k)
            est_yaw = 3.0 * te + 1e-5 * math.sin(5 * k)
            est = _imu_msg(
                te,
                math.nan if k % 17 == 3 else est_rate,
                math.nan if k % 23 == 5 else est_yaw,
                no_rate=k % 31 == 7,
            )
            w.write("/imu", bytes(serialize_message(est)))
    t_first = _monitor_of(path).truth_rows[0][0] * 1e-9
    for s in (0.0, 0.5):
        a = analyze_file(path, options=AnalysisOptions(settle=s)).summary
        r = _streamed(path, t_first + s)
        _agree(r, a)
        assert r["no_rate_estimate"] > 5 and r["no_angle_estimate"] > 5
        assert r["nonfinite_truth"] == 1
        assert math.isfinite(r["rate_error_rms"]) and math.isfinite(r["angle_error_rms"])
        assert r["rate_error_max"] < 2e-4 and r["angle_error_max"] < 1e-4
    text = format_summary({**_base_summary(), **r})
    assert f"left out: {r['no_rate_estimate']} without a rate" in text
    assert "1 non-finite truth samples" in text


def _base_summary() -> dict[str, Any]:
    return {
        "mode": "rate",
        "sim_time": 2.0,
        "dt": 1e-3,
        "samples": 2001,
        "samples_expected": 2001,
        "batches": 2,
        "dropped_batches": 0,
        "missing_samples": 0,
        "logs": "logs",
        "exit_codes": {},
    }


def test_no_estimate_to_compare() -> None:
    assert compare_with_truth([], [(0.0, 1.0, 0.0), (1.0, 1.0, 0.0)], settle=0.0) == {"matched": 0}
    text = format_summary({**_base_summary(), "matched": 0})
    assert "error vs imu_truth" not in text


@pytest.mark.parametrize("mode", ["ftr", "whole_angle"])
def test_run_summary_reports_the_loop_as_analyze_does(mode: str) -> None:
    """``vibrogyro run``'s summary has the loop's figures, by analyze's own LoopStats.

    The recording's ``loop_state`` messages fed to the runner's subscriber callback (as
    rclpy hands them over, serialized), with the LoopStats the runner builds from the run's
    parameters (``loop_stats_for``): the summary's ``loop`` equals analyze's of the file,
    and the printed summary says it.
    """
    from vibrogyro_ros.core.closed_loop_stats import loop_stats_for
    from vibrogyro_ros.core.config import sim_config_from_parameters
    from vibrogyro_ros.mcap_io.runconfig import node_parameters, read_config
    from vibrogyro_ros.runner import summarize

    path = DATA / f"{mode}.mcap"
    mon = Monitor()
    with McapStream(path) as stream:
        for m in stream.messages(topics=lambda t: t.rsplit("/", 1)[-1] == "loop_state"):
            if mon.loop is None:  # (the run's parameters: the recording's, as analyze reads them)
                config = read_config(stream.metadata, path)
                sim = node_parameters(config, "sim_node")
                mon.loop = loop_stats_for(sim, node_parameters(config, "estimator_node"))
                assert mon.loop is not None
            mon.on_loop(bytes(m.data))
    out = summarize(mon, sim_config_from_parameters(sim), t_start=0.0, t_done=1.0, recording=None)
    loop = analyze_file(path).summary["loop"]
    assert out["loop"] == loop and loop["updates"] > 100 and loop["locked_at_end"]
    text = format_summary({**_base_summary(), **out})
    assert f"loop: locked at the end (lock time {loop['lock_time_s']:.3g} s)" in text
    assert f"over {loop['updates']} updates" in text
    # not a closed-loop run: no loop
    assert loop_stats_for({"mode": "rate"}, {"mode": "rate"}) is None
    assert "loop" not in summarize(
        Monitor(), sim_config_from_parameters(sim), t_start=0.0, t_done=1.0, recording=None
    )
