"""End to end: real nodes in separate processes over DDS (loopback), one run per mode.

Each run goes through :class:`vibrogyro_ros.runner.Runner` (the code behind ``vibrogyro run``):
profile_node -> sim_node -> estimator_node as child processes, the test process only
subscribes. Accuracy is judged against ``imu_truth`` and, bit for bit, against the same
parameters pushed through the pure core offline (no DDS): what DDS delivers must be exactly
what the core computes, whatever the scheduling.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from scipy.optimize import brentq

from vibrogyro_ros import conversions as cv
from vibrogyro_ros.core.config import EstimatorNodeConfig, sim_config_from_parameters
from vibrogyro_ros.core.estimator_stream import EstimatorCore
from vibrogyro_ros.core.profile import KnotStream
from vibrogyro_ros.core.sim_stream import SimCore
from vibrogyro_ros.nodes.profile_node import PROFILE_PARAMS
from vibrogyro_ros.nodes.profile_node import build_config as build_profile
from vibrogyro_ros.runner import Runner, RunOptions, merged_parameters

pytestmark = [pytest.mark.e2e, pytest.mark.timeout(300)]

# The paper's tables (DIGEST section 6): (h, ωn², k_xy/m) per test frequency.
PAPER_CASE_1 = {
    3.0: [(0.5, 8.5064, -1.4436), (0.5, 10.45, 0.5), (-0.5, 7.55, -0.5), (-0.5, 9.4936, 1.4436)],
    4.0: [(0.5, 10.45, 0.5), (0.5, 15.485, 5.535), (-0.5, 16.515, -5.535), (-0.5, 21.55, -0.5)],
}
PAPER_CASE_2 = {
    3.0: [(0.5, 7.55, -0.5), (0.5, 9.4936, 1.4436), (-0.5, 8.5064, -1.4436), (-0.5, 10.45, 0.5)],
    4.0: [(0.5, 16.515, -5.535), (0.5, 21.55, -0.5), (-0.5, 10.45, 0.5), (-0.5, 15.485, 5.535)],
}


def _run(opts: RunOptions, *, keep: bool = True) -> tuple[Runner, dict[str, Any]]:
    runner = Runner(opts, keep_messages=keep)
    summary = runner.run()
    assert all(code == 0 for code in summary["exit_codes"].values()), summary
    return runner, summary


def _node_values(files: list[Path], node: str, extra: dict[str, Any]) -> dict[str, Any]:
    vals = merged_parameters(files, node)
    vals.update(extra)
    return vals


def offline_imu(opts: RunOptions) -> list[tuple[int, float, float]]:
    """The Imu stream the nodes should publish, computed by the core alone."""
    files = opts.files()
    sim_v = _node_values(files, "sim_node", opts.node_overrides("sim_node"))
    est_v = _node_values(files, "estimator_node", opts.node_overrides("estimator_node"))
    est_fields = set(EstimatorNodeConfig.__dataclass_fields__)
    tup = ("initial_state", "identify_omegas")
    sim_cfg = sim_config_from_parameters(sim_v)
    est_cfg = EstimatorNodeConfig(
        **{k: tuple(v) if k in tup else v for k, v in est_v.items() if k in est_fields}
    )
    sim = SimCore(config=sim_cfg)
    if sim_cfg.follows_profile:
        pv = {p.name: p.default for p in PROFILE_PARAMS}
        pv.update(_node_values(files, "profile_node", opts.node_overrides("profile_node")))
        pcfg = build_profile(pv)
        times, values = KnotStream(profile=pcfg.profile, spacing=pcfg.knot_spacing).advance(
            sim_cfg.end_time + 1.0
        )
        for t, v in zip(times, values, strict=True):
            # the stamp as the simulator receives it: builtin_interfaces/Time, ns
            assert sim.push_knot(cv.stamp_seconds(cv.time_msg(float(t))), float(v)) is None
    est = EstimatorCore(config=est_cfg)
    out: list[tuple[int, float, float]] = []
    while (blk := sim.next_block()) is not None:
        e = est.feed(np.column_stack((blk.t, blk.state, blk.force))).estimates
        for i in range(len(e)):
            f = cv.imu_fields(
                t=float(e.t[i]),
                rate=float(e.rate[i]),
                angle=float(e.angle[i]),
                rate_variance=float(e.rate_var[i]),
                angle_variance=float(e.angle_var[i]),
            )
            if f is not None:
                out.append(cv.imu_rate_angle(cv.imu_msg(f, frame_id="x")))
    return out


def _live(runner: Runner) -> list[tuple[int, float, float]]:
    return sorted(runner.mon.imu_rows)


def _errors(runner: Runner, *, settle: float) -> tuple[int, float, float]:
    """(count, max |rate error|, max |angle error|) of the live estimates after ``settle``.

    Computed here from what the runner's subscriber received, not by the runner's own
    comparison: the truth interpolated linearly at each estimate's stamp, angles modulo 2π.
    """
    truth = np.array(sorted(runner.mon.truth_rows))
    tt, wt, at = truth[:, 0] * 1e-9, truth[:, 1], np.unwrap(truth[:, 2])
    est = np.array([(ns * 1e-9, w, a) for ns, w, a in _live(runner)])
    use = (est[:, 0] >= max(tt[0], settle)) & (est[:, 0] <= tt[-1])
    ew = est[use, 1] - np.interp(est[use, 0], tt, wt)
    ea = (est[use, 2] - np.interp(est[use, 0], tt, at) + np.pi) % (2 * np.pi) - np.pi
    return int(np.sum(use)), float(np.max(np.abs(ew))), float(np.max(np.abs(ea)))


def _complete(s: dict[str, Any]) -> None:
    assert s["samples"] == s["samples_expected"]
    assert s["dropped_batches"] == 0 and s["missing_samples"] == 0


def test_rate_mode_accurate_and_deterministic_over_dds() -> None:
    opts = RunOptions(mode="rate", duration=1.5, timeout=240)
    r1, s1 = _run(opts)
    r2, s2 = _run(opts)
    _complete(s1)
    _complete(s2)
    live1, live2 = _live(r1), _live(r2)
    # same parameters and profile -> the same estimates sample for sample, and exactly the
    # numbers of the core without DDS
    assert live1 == live2
    assert live1 == offline_imu(opts)
    assert len(live1) == s1["imu_messages"] >= 140
    # eq. (22) with h integrated is exact up to rounding for this smooth profile
    n, rate_err, angle_err = _errors(r1, settle=0.0)
    assert n >= 140 and rate_err < 1e-6 and angle_err < 1e-9
    assert max(abs(w) for _, w, _ in r1.mon.truth_rows) > 1.5
    assert s1["matched"] == n and s1["rate_error_max"] == pytest.approx(rate_err, abs=1e-15)


def test_angle_mode_over_dds() -> None:
    opts = RunOptions(mode="angle", duration=2.0, timeout=240)
    runner, s = _run(opts)
    _complete(s)
    assert _live(runner) == offline_imu(opts)
    # the case turned by up to 3/(2π·0.25)·2 ≈ 3.8 rad: eq. (8) with inertial velocities
    # follows it through several half-turns of the pattern
    n, rate_err, angle_err = _errors(runner, settle=0.0)
    assert n >= 100 and angle_err < 1e-9 and rate_err < 1e-6


def test_forced_mode_over_dds() -> None:
    opts = RunOptions(mode="forced", duration=2.5, timeout=240)
    runner, s = _run(opts)
    _complete(s)
    assert _live(runner) == offline_imu(opts)
    # after the start-up transient ((1 + u) e^-u = 1e-5, u = εt/2, ε = 20 in forced.yaml:
    # the time after which the estimator stops flagging UNSETTLED) the inversion of (4)
    # gives Ωz = 1.5 rad/s
    u = brentq(lambda u: (1.0 + u) * math.exp(-u) - 1e-5, 1.0, 50.0, xtol=1e-14)
    settle = 2.0 * u / 20.0
    # the error window opens that long after the first truth sample
    t_first = min(ns for ns, *_ in runner.mon.truth_rows) * 1e-9
    assert s["error_from_t"] == pytest.approx(t_first + settle, rel=1e-12)
    n, rate_err, _ = _errors(runner, settle=settle)
    assert n > 50 and rate_err < 1e-3
    assert all(abs(w - 1.5) < 1e-12 for _, w, _ in runner.mon.truth_rows)


def _paper_rows(ident: dict[str, dict[str, str]], omega: float) -> list[tuple[float, ...]]:
    rows = []
    for i in range(4):
        v = ident[f"identification/omega={omega!r}/candidate{i}"]
        rows.append((float(v["h"]), float(v["omega_n_sq"]), float(v["k_xy"])))
    return rows


@pytest.mark.parametrize(("h", "table"), [(0.5, PAPER_CASE_1), (-0.5, PAPER_CASE_2)])
def test_identify_mode_reproduces_paper_tables(
    tmp_path: Path, h: float, table: dict[float, list[tuple[float, float, float]]]
) -> None:
    params = tmp_path / "case.yaml"
    params.write_text(f"/**:\n  ros__parameters:\n    h: {h!r}\n")
    _, s = _run(RunOptions(mode="identify", params_file=str(params), timeout=240))
    _complete(s)
    ident = s["identification"]
    for omega, expected in table.items():
        got = _paper_rows(ident, omega)
        # the paper prints 4-5 significant digits
        assert np.allclose(got, expected, atol=6e-5), (omega, got)
    sol = ident["identification/solution"]
    assert sol["status"] == "ok"
    assert float(sol["h"]) == pytest.approx(h, abs=1e-9)
    assert float(sol["omega_n_sq"]) == pytest.approx(10.45, abs=1e-9)
    assert float(sol["k_xy"]) == pytest.approx(0.5, abs=1e-9)
    assert float(sol["k_xx"]) == pytest.approx(10.45 + h, abs=1e-9)
    # values travel at full precision (repr of the float)
    assert len(sol["omega_n_sq"]) > 8


def test_imu_follows_rep145() -> None:
    runner, s = _run(RunOptions(mode="rate", duration=0.5, timeout=240))
    msgs = runner.mon.imu_msgs
    assert len(msgs) == s["imu_messages"] > 40
    dt_ns = s["dt"] * 1e9
    last = -1
    for m in msgs:
        assert m.header.frame_id == "gyro_link"
        ns = cv.stamp_ns(m.header.stamp)
        assert ns > last  # sim time, increasing
        last = ns
        # the stamp is the simulation time of a sample (a multiple of dt)
        assert abs(ns / dt_ns - round(ns / dt_ns)) < 1e-3
        q = m.orientation
        assert q.x == 0.0 and q.y == 0.0
        assert math.isclose(q.z * q.z + q.w * q.w, 1.0, rel_tol=1e-12)
        assert m.linear_acceleration_covariance[0] == -1.0
        oc = np.asarray(m.orientation_covariance).reshape(3, 3)
        wc = np.asarray(m.angular_velocity_covariance).reshape(3, 3)
        for c in (oc, wc):
            assert np.all(np.isfinite(c)) and np.all(np.diag(c) >= 0.0)
            assert np.count_nonzero(c - np.diag(np.diag(c))) == 0
            assert c[0, 0] == c[1, 1] == cv.UNMEASURED_VARIANCE  # x, y not measured
            assert c[2, 2] < 1e-3  # the estimator's own figure, small here
        assert m.angular_velocity.x == 0.0 and m.angular_velocity.y == 0.0
        assert m.linear_acceleration.x == 0.0
