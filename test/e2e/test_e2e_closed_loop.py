"""End to end, closed loop: ``vibrogyro run --mode ftr`` / ``--mode whole_angle`` over DDS.

Each run goes through :class:`vibrogyro_ros.runner.Runner` (the code behind ``vibrogyro
run``) with a recording: profile_node -> sim_node (the controller inside) -> estimator_node
(+ recorder_node) as child processes, over loopback DDS. Then:

* the live Imu equals, bit for bit, the pure core's (SimCore + EstimatorCore.feed_loop, no
  DDS), and the replay of the recording reproduces the recorded ``imu`` byte for byte;
* the rate and angle errors are taken against the profile's closed form (config/*.yaml:
  Ωz = 2 sin(2π·0.25 t), φ the exact integral of its knots joined linearly, as the sim
  follows them), not against anything the pipeline computed;
  bounds: the figures measured (FTR max 6.5e-3 rad/s, whole angle 3.0e-4 rad/s) with
  margin, and every error within 3 σ of the Imu's own covariance;
* ``analyze`` reads the loop states: locked at the end, no saturation after settling,
  amplitude on its set point.

About 6 s wall each (process start-up and discovery; 2 s simulated at 100 Hz).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from vibrogyro_ros import conversions as cv
from vibrogyro_ros.analysis import analyze_file
from vibrogyro_ros.core.config import EstimatorNodeConfig, SimConfig, sim_config_from_parameters
from vibrogyro_ros.core.estimator_stream import EstimatorCore
from vibrogyro_ros.core.profile import KnotStream
from vibrogyro_ros.core.sim_stream import SimCore
from vibrogyro_ros.mcap_io import cdr
from vibrogyro_ros.mcap_io.reader import McapStream
from vibrogyro_ros.nodes.estimator_node import estimator_outputs
from vibrogyro_ros.nodes.profile_node import PROFILE_PARAMS
from vibrogyro_ros.nodes.profile_node import build_config as build_profile
from vibrogyro_ros.replay import replay
from vibrogyro_ros.runner import Runner, RunOptions, merged_parameters

pytestmark = [pytest.mark.e2e, pytest.mark.timeout(300)]

#: The profile of config/ftr.yaml and config/whole_angle.yaml, in closed form.
AMP, FREQ = 2.0, 0.25
#: Their knot_spacing: sim_node follows the knots linearly.
KNOT = 0.02
#: Max |rate error| after settling per mode (rad/s): the measured figure with margin.
RATE_BOUND = {"ftr": 1.0e-2, "whole_angle": 5.0e-4}
ANGLE_BOUND = {"ftr": 1.0e-2, "whole_angle": 5.0e-4}


def _true_rate(t: np.ndarray) -> np.ndarray:
    return AMP * np.sin(2.0 * math.pi * FREQ * t)


def _true_angle(t: np.ndarray) -> np.ndarray:
    """φ the sim turns: the exact integral of the closed form's knots joined linearly.

    (The sim follows the knots k·KNOT linearly; the closed form's own integral is off by
    (KNOT²/12)(Ω̇(t) − Ω̇(0)), 2e-4 rad at the rate's turn, more than the angle's σ there.)
    """
    k = np.floor(t / KNOT).astype(int)
    knots = KNOT * np.arange(int(k.max()) + 2)
    v = _true_rate(knots)
    at_knot = np.concatenate([[0.0], np.cumsum(0.5 * KNOT * (v[:-1] + v[1:]))])
    tau = t - knots[k]
    return at_knot[k] + v[k] * tau + 0.5 * (v[k + 1] - v[k]) * tau * tau / KNOT


def _values(opts: RunOptions, node: str) -> dict[str, object]:
    vals = merged_parameters(opts.files(), node)
    vals.update(opts.node_overrides(node))
    return vals


def _offline(opts: RunOptions) -> list[tuple[int, float, float]]:
    """The Imu the nodes should publish, by the core alone (no DDS)."""
    sim_cfg = sim_config_from_parameters(_values(opts, "sim_node"))
    est_v = _values(opts, "estimator_node")
    names = set(EstimatorNodeConfig.__dataclass_fields__)
    tup = ("initial_state", "identify_omegas")
    est = EstimatorCore(
        config=EstimatorNodeConfig(
            **{k: tuple(v) if k in tup else v for k, v in est_v.items() if k in names}  # type: ignore[arg-type]
        )
    )
    sim = _fed_sim(opts, sim_cfg)
    out: list[tuple[int, float, float]] = []
    while (blk := sim.next_block()) is not None:
        assert blk.loop is not None
        # the node's own mapping from estimates to Imu messages
        step = est.feed_loop(blk.loop)
        for _, msg, _ in estimator_outputs(step, frame_id="x", hardware_id="x", last_t=0.0):
            out.append(cv.imu_rate_angle(msg))
    return out


def _fed_sim(opts: RunOptions, sim_cfg: SimConfig) -> SimCore:
    """A SimCore of ``sim_cfg`` holding the run's profile knots, as sim_node receives them."""
    pv = {p.name: p.default for p in PROFILE_PARAMS}
    pv.update(_values(opts, "profile_node"))
    pcfg = build_profile(pv)
    times, values = KnotStream(profile=pcfg.profile, spacing=pcfg.knot_spacing).advance(
        sim_cfg.end_time + 1.0
    )
    sim = SimCore(config=sim_cfg)
    for t, v in zip(times, values, strict=True):
        assert sim.push_knot(cv.stamp_seconds(cv.time_msg(float(t))), float(v)) is None
    return sim


def _imu(path: Path) -> list[tuple[int, bytes]]:
    with McapStream(path) as s:
        return [(m.log_time, bytes(m.data)) for m in s.messages(topics={"/imu"})]


@pytest.mark.parametrize("mode", ["ftr", "whole_angle"])
def test_closed_loop_run_recorded_replayed_and_analyzed(mode: str, tmp_path: Path) -> None:
    out = tmp_path / f"{mode}.mcap"
    opts = RunOptions(mode=mode, duration=2.0, out=str(out), timeout=240)
    runner = Runner(opts, keep_messages=True)
    s = runner.run()
    assert all(code == 0 for code in s["exit_codes"].values()), s
    assert s["samples"] == s["samples_expected"] and s["dropped_batches"] == 0

    # what DDS delivered is exactly what the core computes
    live = sorted(runner.mon.imu_rows)
    assert live == _offline(opts)
    # one estimate per control update (whole angle: from the second on)
    updates = round(2.0 / (32 * sim_config_from_parameters(_values(opts, "sim_node")).dt))
    assert len(live) == updates - (mode == "whole_angle")

    # against the profile's closed form, after the loops settled (25/ω_L)
    settle = sim_config_from_parameters(_values(opts, "sim_node")).settling_time
    assert 0.5 < settle < 1.0
    # read back from the recording by rosbags (an independent decoder)
    recorded = [cdr.deserialize(d, "sensor_msgs/msg/Imu") for _, d in _imu(out)]
    assert len(recorded) == len(live)
    t = np.array([m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec for m in recorded])
    rate = np.array([m.angular_velocity.z for m in recorded])
    q = [m.orientation for m in recorded]
    angle = np.array([2.0 * math.atan2(o.z, o.w) for o in q])  # a rotation about z only
    rate_sd = np.sqrt([m.angular_velocity_covariance[8] for m in recorded])
    angle_sd = np.sqrt([m.orientation_covariance[8] for m in recorded])
    use = t >= settle
    assert use.sum() >= 100
    rate_err = rate[use] - _true_rate(t[use])
    angle_err = (angle[use] - _true_angle(t[use]) + math.pi) % (2 * math.pi) - math.pi
    assert np.max(np.abs(rate_err)) < RATE_BOUND[mode]
    assert np.max(np.abs(angle_err)) < ANGLE_BOUND[mode]
    # honest covariances: every error within 3 σ, and σ not the unmeasured placeholder
    assert np.all(np.abs(rate_err) <= 3.0 * rate_sd[use])
    assert np.all(np.abs(angle_err) <= 3.0 * angle_sd[use])
    assert np.all(rate_sd[use] ** 2 < cv.UNMEASURED_VARIANCE)

    # replayed identically, byte for byte
    again = tmp_path / f"{mode}.replay.mcap"
    report = replay(out, again)
    assert report.rejected_batches == 0 and report.imu_messages == len(live)
    assert _imu(again) == _imu(out)

    # analyze knows the loop states
    summary = analyze_file(out).summary
    loop = summary["loop"]
    assert loop["mode"] == mode and loop["updates"] == updates
    assert loop["locked_at_end"] and loop["saturated_after_settle"] == 0
    assert loop["unlocked_after_settle"] == 0
    assert loop["after_settle"]["amplitude_error"]["max_abs"] < 1e-3
    # and the run's own summary says the same of the loop (every row it received over DDS)
    assert s["loop"] == loop
    assert summary["rate_error"]["max_abs"] < RATE_BOUND[mode]


def test_a_loop_that_cannot_lock_says_so_in_the_imu_covariance() -> None:
    # the rebalance loop's range 0.5 rad/s against the profile's 2 rad/s: once |Ωz| leaves
    # the range the loop is not locked, and the Imu says so (the unmeasured covariance)
    both = {"control_rate_range": 0.5}
    opts = RunOptions(
        mode="ftr", duration=2.0, timeout=240, overrides={"sim_node": both, "estimator_node": both}
    )
    runner = Runner(opts, keep_messages=True)
    s = runner.run()
    assert all(code == 0 for code in s["exit_codes"].values()), s
    msgs = runner.mon.imu_msgs
    t = np.array([m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec for m in msgs])
    var = np.array([m.angular_velocity_covariance[8] for m in msgs])
    beyond = np.abs(_true_rate(t)) > 0.6
    assert beyond.sum() > 50
    assert np.all(var[beyond] == cv.UNMEASURED_VARIANCE)
    assert np.all(np.array([m.orientation_covariance[8] for m in msgs])[beyond] == 1e6)
    within = (np.abs(_true_rate(t)) < 0.4) & (t > 0.9)
    assert np.any(var[within] < 1e-2)  # locked again where the rate is within range
