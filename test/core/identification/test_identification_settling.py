"""Identification tests sized from the damping; a test too short says why and what to set.

Issue 17, finding 5: ``vibrogyro identify --k-xx 15.2 --k-yy 11.6 --k-xy -1.7 --eps 0.5 --f 1
--omega 2.9 4.6`` with the old default of 30 periods reported ``no_common_triple``: the free
transient e^{−εt/2} is still 3.6e-5 at ω = 4.6 after 30 periods. The truth here is the
simulated suspension itself (the inputs), not an estimate.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from vibrogyro_ros.core.config import EstimatorNodeConfig, SimConfig
from vibrogyro_ros.core.estimator_stream import EstimatorCore
from vibrogyro_ros.core.identification import (
    DEFAULT_MATCH_TOL,
    SETTLE_MARGIN,
    TRANSIENT_NOT_SETTLED,
    default_periods,
    settling_periods,
)
from vibrogyro_ros.core.identification.campaign import plan_campaign, run_campaign
from vibrogyro_ros.core.sim_stream import SimCore

ISSUE = {"k_xx": 15.2, "k_yy": 11.6, "k_xy": -1.7, "eps": 0.5, "f": 1.0}
OMEGAS = [2.9, 4.6]


def test_settling_periods_from_the_decay() -> None:
    n = settling_periods(eps=0.5, omegas=OMEGAS, tol=DEFAULT_MATCH_TOL)
    # e^{−εt/2} = tol / margin at t = 2 ln(margin / tol) / ε, in periods of the faster drive
    t = 2.0 * math.log(SETTLE_MARGIN / DEFAULT_MATCH_TOL) / 0.5
    assert n == math.ceil(t * 4.6 / (2.0 * math.pi))
    assert math.exp(-0.25 * n * 2.0 * math.pi / 4.6) <= DEFAULT_MATCH_TOL / SETTLE_MARGIN
    assert default_periods(eps=0.5, omegas=OMEGAS, tol=DEFAULT_MATCH_TOL) == 2 * n
    # the paper's experiment (ε = 2, ω = 3, 4): its 30 periods are the default
    assert default_periods(eps=2.0, omegas=[3.0, 4.0], tol=DEFAULT_MATCH_TOL) == 30
    with pytest.raises(ValueError, match="^eps"):
        settling_periods(eps=0.0, omegas=OMEGAS, tol=1e-6)


def test_the_issue_s_command_succeeds_by_default() -> None:
    result = run_campaign(plan_campaign(**ISSUE, omegas=OMEGAS))
    assert result.plan.periods == default_periods(eps=0.5, omegas=OMEGAS, tol=DEFAULT_MATCH_TOL)
    sol = result.paper.solution
    assert result.paper.status == "ok" and sol is not None
    assert (sol.k_xx, sol.k_yy, sol.k_xy) == pytest.approx((15.2, 11.6, -1.7), abs=1e-9)
    ls = result.least_squares
    assert (ls.k_xx, ls.k_yy, ls.k_xy) == pytest.approx((15.2, 11.6, -1.7), abs=1e-9)


def test_a_test_too_short_names_the_cause_and_the_fix() -> None:
    plan = plan_campaign(**ISSUE, omegas=OMEGAS, periods=30, label=lambda n: f"--{n}")
    paper = run_campaign(plan).paper
    need = settling_periods(eps=0.5, omegas=OMEGAS, tol=DEFAULT_MATCH_TOL)
    assert paper.status == TRANSIENT_NOT_SETTLED
    assert paper.message.startswith("transient not settled: e^(-eps t/2) = 3.6e-05 > tolerance")
    assert "omega=4.6 after 30 periods" in paper.message
    assert paper.message.endswith(f"use --periods >= {need}")
    # with that many the paper's procedure succeeds
    ok = run_campaign(plan_campaign(**ISSUE, omegas=OMEGAS, periods=need)).paper
    assert ok.status == "ok"


def test_the_identify_mode_says_the_same_over_its_stream() -> None:
    """estimator_node's identify mode: too few ``identify_periods`` name the parameter."""
    kw = {
        "mode": "identify",
        "omega_n": math.sqrt(13.4),
        "h": 1.8,
        "k_xy": -1.7,
        "eps": 0.5,
        "drive_amplitude": 1.0,
        "identify_omegas": (2.9, 4.6),
        "initial_state": (0.0, 0.0, 0.0, 0.0),
    }
    results = {}
    for periods in (30.0, 0.0):  # 0: from the damping
        sim = SimConfig(**kw, identify_periods=periods, batch_samples=4000)  # type: ignore[arg-type]
        core = EstimatorCore(config=EstimatorNodeConfig(**kw, identify_periods=periods))  # type: ignore[arg-type]
        sc = SimCore(config=sim)
        while (b := sc.next_block()) is not None:
            step = core.feed(np.column_stack((b.t, b.state, b.force)))
            if step.identify is not None and step.identify.result is not None:
                results[periods] = step.identify.result
    bad, good = results[30.0], results[0.0]
    need = settling_periods(eps=0.5, omegas=OMEGAS, tol=DEFAULT_MATCH_TOL)
    assert bad.status == TRANSIENT_NOT_SETTLED
    assert bad.message.endswith(f"use identify_periods >= {need}")
    assert good.status == "ok" and good.solution is not None
    assert good.solution.k_xx == pytest.approx(15.2, abs=1e-8)
