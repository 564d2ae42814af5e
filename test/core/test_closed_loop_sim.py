"""The closed-loop modes in the simulator's and the estimator's cores (no DDS).

Truth is independent of the code under test: a constant rate given as a parameter (FTR)
and, for an undamped ideal resonator in whole angle, the pattern fixed in inertial space
(the case angle is Ωz t exactly).
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from _closed_loop_sim import START, run_blocks, sim_config

from vibrogyro_ros import conversions as cv
from vibrogyro_ros.core.closed_loop_sim import (
    COLUMN,
    LOOP_FIELDS,
    LOOP_LABEL,
    LOOP_ROWS_LABEL,
    check_loop_rows,
)
from vibrogyro_ros.core.config import EstimatorNodeConfig, SimConfig
from vibrogyro_ros.core.control import LOOP_STATES
from vibrogyro_ros.core.estimator_stream import EstimatorCore
from vibrogyro_ros.core.estimators import Estimates
from vibrogyro_ros.core.sim_stream import SimCore

_sim = sim_config


def _run(cfg: SimConfig) -> tuple[np.ndarray, ...]:
    return run_blocks(SimCore(config=cfg), "t", "state", "loop")


def _estimate(cfg: SimConfig, **kw: object) -> tuple[Estimates, EstimatorCore]:
    est = EstimatorCore(
        config=EstimatorNodeConfig(
            mode=cfg.mode, eps=cfg.eps, control_amplitude=cfg.control_amplitude,
            control_bandwidth=cfg.control_bandwidth, **kw,  # type: ignore[arg-type]
        )
    )  # fmt: skip
    core = SimCore(config=cfg)
    out = []
    while (b := core.next_block()) is not None:
        est.feed(np.column_stack((b.t, b.state, b.force)))
        assert b.loop is not None
        out.append(est.feed_loop(b.loop).estimates)
    return Estimates.concat(out), est


def test_the_loop_state_layout_is_the_controllers() -> None:
    assert ("t", *LOOP_STATES) == LOOP_FIELDS
    assert ",".join(LOOP_FIELDS) == LOOP_LABEL


@pytest.mark.parametrize("mode", ["ftr", "whole_angle"])
def test_blocks_are_gap_free_one_row_per_update_and_batch_size_free(mode: str) -> None:
    cfg = _sim(mode)
    t, state, loop = _run(cfg)
    n = round(cfg.end_time / cfg.dt)
    assert np.array_equal(t, np.arange(n + 1) * cfg.dt)
    assert np.array_equal(state[0], START[mode])
    per = cfg.control_samples_per_update
    assert np.allclose(loop[:, 0], np.arange(1, n // per + 1) * per * cfg.dt, rtol=0, atol=1e-12)
    t2, state2, loop2 = _run(replace(cfg, batch_samples=77))
    assert np.array_equal(t2, t)
    # the same run to rounding, however cut into blocks
    assert np.max(np.abs(state2 - state), axis=0) == pytest.approx(
        0.0, abs=1e-12 * np.max(np.abs(state))
    )
    # each loop state to rounding of its own scale (the phases to 1e-12 rad)
    tol = 1e-10 * np.abs(loop).max(axis=0) + 1e-12
    assert np.all(np.abs(loop2 - loop).max(axis=0) <= tol)


def test_ftr_rate_is_the_constant_rate_after_settling() -> None:
    cfg = _sim("ftr")
    est, core = _estimate(cfg)
    ok = est.t >= cfg.settling_time
    assert ok.sum() > 50
    assert np.max(np.abs(est.rate[ok] - 1.5)) < 1.5e-6
    # the angle: the integral of the rate from 0 (the start-up errors are in its variance)
    err = est.angle[ok] - 1.5 * est.t[ok]
    assert np.all(np.abs(err) <= 3.0 * np.sqrt(est.angle_var[ok]))
    locked, message, values = core.loop_status()  # type: ignore[misc]
    assert locked and message == "locked" and values["saturated_updates"] == 0


def test_whole_angle_follows_the_case_of_an_ideal_resonator() -> None:
    # undamped, isotropic: the pattern stays put in inertial space, the case turns by Ωz t
    # (the start at rest in the case is slightly elliptic in inertial space, q/a = Ωz/ω:
    # nulling q leaves the pattern turned by 6.5e-8 rad, then it stays there)
    cfg = _sim("whole_angle", eps=0.0, control_bandwidth=0.0, duration=3.0)
    est, _ = _estimate(cfg)
    ok = est.t >= cfg.settling_time
    err = est.angle[ok] - 1.5 * est.t[ok]
    assert np.max(np.abs(err)) < 2e-7 and np.ptp(err) < 1e-9
    assert np.max(np.abs(est.rate[ok] - 1.5)) < 1e-8


def test_a_loop_beyond_its_rate_range_says_so() -> None:
    # the rebalance loop's range 0.5 rad/s, the rate 1.5 rad/s: never locked
    cfg = _sim("ftr", control_rate_range=0.5)
    est, core = _estimate(cfg, control_rate_range=0.5)
    late = est.t >= 1.0
    assert np.all(np.isnan(est.rate_var[late]))
    f = cv.imu_fields(t=1.0, rate=float(est.rate[-1]), angle=0.0, rate_variance=math.nan,
                      angle_variance=math.nan)  # fmt: skip
    assert f is not None and f.angular_velocity_covariance[8] == cv.UNMEASURED_VARIANCE
    locked, message, _ = core.loop_status()  # type: ignore[misc]
    assert not locked and ("beyond the loop's range" in message or "saturated" in message)


def test_a_clamped_force_says_so() -> None:
    cfg = _sim("ftr", control_max_force=1e-6)
    est, core = _estimate(cfg, control_max_force=1e-6)
    assert np.all(np.isnan(est.rate_var))
    locked, message, values = core.loop_status()  # type: ignore[misc]
    assert not locked and values["unlocked_updates"] == len(est)
    assert "saturated" in message or "amplitude" in message


def test_configuration_errors_name_the_parameter() -> None:
    with pytest.raises(ValueError, match="^control_amplitude"):
        _sim("ftr", control_amplitude=0.0)
    with pytest.raises(ValueError, match="^pickoff_position_density"):
        _sim("ftr", pickoff_position_density=-1e-9)
    with pytest.raises(ValueError, match="^loop_state"):
        EstimatorCore(config=EstimatorNodeConfig(mode="rate")).feed_loop(np.zeros((1, 14)))


def test_loop_rows_are_checked() -> None:
    rows = np.arange(2.0 * len(LOOP_FIELDS)).reshape(2, -1)
    assert np.array_equal(check_loop_rows([LOOP_ROWS_LABEL, LOOP_LABEL], rows.ravel()), rows)
    with pytest.raises(ValueError, match="^layout"):
        check_loop_rows(["samples", LOOP_LABEL], rows.ravel())
    with pytest.raises(ValueError, match="^data"):
        check_loop_rows([LOOP_ROWS_LABEL, LOOP_LABEL], rows.ravel()[:-1])
    bad = rows.copy()
    bad[1, COLUMN["rate"]] = math.nan
    with pytest.raises(ValueError, match="^data"):
        check_loop_rows([LOOP_ROWS_LABEL, LOOP_LABEL], bad.ravel())
