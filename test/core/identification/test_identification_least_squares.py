"""Tests of the phase-keeping least-squares identification, :mod:`...identification.least_squares`.

Expected values: the true stiffness and closed-form steady states (a 2x2 complex solve).
"""

from __future__ import annotations

import math

import pytest
from _identification_cases import EPS, F, steady_amplitudes

from vibrogyro_ros.core import identification as ident
from vibrogyro_ros.core.params import Drive, ResonatorParams


def test_least_squares_never_reports_a_non_finite_solution_as_ok():
    # responses so extreme that the products overflow or underflow (a drive at 1e200 rad/s,
    # an amplitude of 1e-320): the solution is not finite, and not "ok"
    for r in (
        ident.Response(omega=1e200, x=1e-3 + 1e-3j, y=2e-3 - 1e-3j),
        ident.Response(omega=3.0, x=1e-320 + 0j, y=1e-320 + 0j),
    ):
        ls = ident.identify_least_squares([r], f=F, eps=EPS)
        finite = all(v is not None and math.isfinite(v) for v in (ls.k_xx, ls.k_yy, ls.k_xy))
        assert finite or ls.status != "ok", (ls.status, ls.k_xx, ls.k_yy, ls.k_xy)


def test_argument_validation_names_the_field():
    with pytest.raises(ValueError, match=r"^responses"):
        ident.identify_least_squares([], f=1.0, eps=1.0)
    with pytest.raises(ValueError, match=r"^eps"):
        ident.identify_least_squares([ident.Response(omega=1.0, x=1j, y=1)], f=1.0)
    with pytest.raises(ValueError, match=r"^t"):
        ident.demodulate(t=[0, 1], x=[0, 1], y=[0, 1], omega=1.0)


def test_demodulation_and_single_state_give_the_closed_form_amplitudes():
    omega = 3.0
    params = ResonatorParams.identification(h=0.5, omega_n_sq=10.45, k_xy=0.5, eps=EPS)
    run = ident.simulate_forced(params, drive=Drive.identification(omega=omega, f=F), periods=30)
    X = steady_amplitudes(k_xx=10.95, k_yy=9.95, k_xy=0.5, eps=EPS, f=F, omega=omega)
    t, s = run.last_periods(10)
    assert t.size == 10 * run.samples_per_period
    r = ident.demodulate(t=t, x=s[:, 0], y=s[:, 1], omega=omega)
    assert abs(r.x - X[0]) < 1e-12 and abs(r.y - X[1]) < 1e-12
    assert r.fit_residual < 1e-12
    r1 = ident.response_from_state(state=run.state[-1], t=float(run.t[-1]), omega=omega)
    assert abs(r1.x - X[0]) < 1e-12 and abs(r1.y - X[1]) < 1e-12


def test_least_squares_one_frequency_is_enough_for_the_stiffness():
    omega = 3.0
    X = steady_amplitudes(k_xx=10.95, k_yy=9.95, k_xy=0.5, eps=EPS, f=F, omega=omega)
    res = ident.identify_least_squares([ident.Response(omega=omega, x=X[0], y=X[1])], f=F, eps=EPS)
    assert res.status == "ok"
    assert (res.k_xx, res.k_yy, res.k_xy) == pytest.approx((10.95, 9.95, 0.5), abs=1e-10)
    assert res.n_equations == 4 and res.n_unknowns == 3 and res.rank == 3
    assert res.residual < 1e-12 and math.isfinite(res.condition)


def test_least_squares_damping_needs_two_frequencies():
    resp = []
    for omega in (3.0, 4.0):
        X = steady_amplitudes(k_xx=10.95, k_yy=9.95, k_xy=0.5, eps=EPS, f=F, omega=omega)
        resp.append(ident.Response(omega=omega, x=X[0], y=X[1]))
    one = ident.identify_least_squares(resp[:1], f=F, estimate_damping=True)
    assert one.status == "underdetermined" and one.k_xx is None and one.rank < 6
    two = ident.identify_least_squares(resp, f=F, estimate_damping=True)
    assert two.status == "ok"
    assert (two.k_xx, two.k_yy, two.k_xy) == pytest.approx((10.95, 9.95, 0.5), abs=1e-9)
    assert (two.c_xx, two.c_yy, two.c_xy) == pytest.approx((EPS, EPS, 0.0), abs=1e-9)


def test_least_squares_residual_flags_inconsistent_data():
    X = steady_amplitudes(k_xx=10.95, k_yy=9.95, k_xy=0.5, eps=EPS, f=F, omega=3.0)
    good = ident.identify_least_squares([ident.Response(omega=3.0, x=X[0], y=X[1])], f=F, eps=EPS)
    bad = ident.identify_least_squares(
        [ident.Response(omega=3.0, x=X[0] * 1.01, y=X[1])], f=F, eps=EPS
    )
    assert bad.relative_residual > 1e3 * good.relative_residual
    assert bad.relative_residual > 1e-4
