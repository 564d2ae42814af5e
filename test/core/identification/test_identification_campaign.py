"""Tests of the whole identification campaign, :mod:`...identification.campaign`.

Expected values: the true stiffness and damping of the simulated suspension, the grid sizes
from the resonance (8 samples per period of the fastest mode), and the inputs themselves.
"""

from __future__ import annotations

import pytest

from vibrogyro_ros.core.identification.campaign import (
    MAX_SAMPLES,
    plan_campaign,
    run_campaign,
)

CASE_1 = dict(k_xx=10.95, k_yy=9.95, k_xy=0.5, eps=2.0, f=1.0)


def test_the_paper_case_is_identified_by_both_methods() -> None:
    result = run_campaign(plan_campaign(**CASE_1, omegas=[3.0, 4.0], periods=30))
    sol = result.paper.solution
    assert result.paper.ok and sol is not None
    assert (sol.k_xx, sol.k_yy, sol.k_xy) == pytest.approx((10.95, 9.95, 0.5), abs=1e-9)
    ls, lsd = result.least_squares, result.with_damping
    assert (ls.k_xx, ls.k_yy, ls.k_xy) == pytest.approx((10.95, 9.95, 0.5), abs=1e-9)
    assert (lsd.c_xx, lsd.c_yy, lsd.c_xy) == pytest.approx((2.0, 2.0, 0.0), abs=1e-9)
    assert len(result.states) == 2 and all(s.shape == (4,) for s in result.states)
    assert [t.omega for t in result.paper.tests] == [3.0, 4.0]


def test_plan_sizes_the_grids_and_the_demodulation() -> None:
    plan = plan_campaign(**CASE_1, omegas=[0.4, 3.0], periods=31)
    # the fastest mode, sqrt(10.45 + hypot(0.5, 0.5)) = 3.3402 rad/s, at 8 samples per its
    # period: ceil(8 * 3.3402 / 0.4) = 67 per period of the 0.4 rad/s drive; 64 otherwise
    assert plan.samples_per_period == (67, 64)
    assert plan.demod_periods == 15
    assert (plan.h, plan.omega_n_sq) == pytest.approx((0.5, 10.45), abs=1e-15)
    assert plan_campaign(**CASE_1, omegas=[3.0], periods=1).demod_periods == 1
    fixed = plan_campaign(**CASE_1, omegas=[3.0], periods=4, samples_per_period=100)
    assert fixed.samples_per_period == (100,)


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"eps": 0.0}, "eps: must be > 0"),
        ({"eps": 1e308}, "eps: must be in [0, 1e+07] (as eps)"),
        ({"f": -1.0}, "f: must be > 0"),
        ({"f": 1e308}, "f: must be in [-1e+09, 1e+09] (as drive_amplitude)"),
        ({"omegas": [3.0, 3.0]}, "omegas: frequencies must be distinct, got [3.0, 3.0]"),
        ({"k_xx": 1e300}, "k_xx: must be within"),
        ({"k_xy": 20.0}, "k_xy: stiffness matrix must be positive definite"),
        ({"periods": 0}, "periods: must be >= 1"),
        ({"samples_per_period": 4}, "samples_per_period: must be >= 8"),
        ({"demod_periods": 31}, "demod_periods: must be between 1 and periods (30)"),
        ({"tol": 0.0}, "tol: must be > 0"),
        ({"periods": 10**11}, f"periods: 100000000000 periods at omega=3 need 6.4e+12 samples, "
                              f"more than {MAX_SAMPLES:.0e}"),
        ({"omegas": [0.5], "samples_per_period": 32}, "samples_per_period: 32 is too coarse"),
    ],
)  # fmt: skip
def test_bad_inputs_are_named(change: dict[str, object], message: str) -> None:
    inputs: dict[str, object] = {**CASE_1, "omegas": [3.0], "periods": 30, **change}
    with pytest.raises(ValueError) as info:
        plan_campaign(**inputs)  # type: ignore[arg-type]
    assert str(info.value).startswith(message)


def test_messages_use_the_callers_names() -> None:
    def label(name: str) -> str:
        return f"<{name}>"

    with pytest.raises(ValueError, match=r"^<demod_periods>: must be between 1 and <periods>"):
        plan_campaign(**CASE_1, omegas=[3.0], periods=2, demod_periods=3, label=label)
    with pytest.raises(ValueError, match=r"^<k_xy>: stiffness matrix"):
        plan_campaign(**{**CASE_1, "k_xy": 20.0}, omegas=[3.0], periods=2, label=label)
    with pytest.raises(ValueError, match=r"faster <omegas>\)$"):
        plan_campaign(**CASE_1, omegas=[3.0], periods=10**9, label=label)
