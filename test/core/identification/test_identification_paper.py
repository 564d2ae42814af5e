"""Tests of the paper's procedure of section 6 (eqs. 26-43), :mod:`...identification.paper`.

Expected values come from outside the code under test: the paper's printed tables (digest §6),
the true stiffness of the simulated suspension, closed-form steady states, explicit ellipse
parametrizations (30)/(41). The tests that run both methods on simulated runs are here too.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from _identification_cases import EPS, PERIODS, F, paper_state, steady_amplitudes, steady_state_at
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from vibrogyro_ros.core import identification as ident
from vibrogyro_ros.core.params import Drive, ResonatorParams

# Digest §6, rows in the printed order: (omega, h, omega_n^2, k_xy/m), as printed strings so
# that the comparison is "to every printed digit". Case 2 row 2 carries the digest's
# correction 9.4936 (printed 9.4636).
CASE_1 = [
    ("3", "0.5", "8.5064", "-1.4436"),
    ("3", "0.5", "10.45", "0.5"),
    ("3", "-0.5", "7.55", "-0.5"),
    ("3", "-0.5", "9.4936", "1.4436"),
    ("4", "0.5", "10.45", "0.5"),
    ("4", "0.5", "15.485", "5.535"),
    ("4", "-0.5", "16.515", "-5.535"),
    ("4", "-0.5", "21.55", "-0.5"),
]


CASE_2 = [
    ("3", "0.5", "7.55", "-0.5"),
    ("3", "0.5", "9.4936", "1.4436"),
    ("3", "-0.5", "8.5064", "-1.4436"),
    ("3", "-0.5", "10.45", "0.5"),
    ("4", "0.5", "16.515", "-5.535"),
    ("4", "0.5", "21.55", "-0.5"),
    ("4", "-0.5", "10.45", "0.5"),
    ("4", "-0.5", "15.485", "5.535"),
]


def _decimals(text: str) -> int:
    return len(text.split(".")[1]) if "." in text else 0


def _printed(value: float, like: str) -> str:
    out = f"{value:.{_decimals(like)}f}"
    return "0" + out[2:] if out.startswith("-0") and float(out) == 0.0 else out


@pytest.mark.parametrize(("h_true", "table"), [(0.5, CASE_1), (-0.5, CASE_2)])
def test_paper_tables_reproduced_to_every_printed_digit(h_true, table):
    for omega in (3.0, 4.0):
        cs = ident.candidates_from_state(
            state=paper_state(h_true, omega), omega=omega, eps=EPS, f=F
        )
        assert cs.status == "ok"
        rows = [r for r in table if float(r[0]) == omega]
        assert len(cs.triples) == len(rows) == 4
        for tri, (_, h_s, wn_s, kxy_s) in zip(cs.triples, rows, strict=True):
            got = (
                _printed(tri.h, h_s),
                _printed(tri.omega_n_sq, wn_s),
                _printed(tri.k_xy, kxy_s),
            )
            assert got == (h_s, wn_s, kxy_s), f"omega={omega}: {tri}"
            assert tri.family == (1 if float(h_s) > 0 else -1)


def test_case_2_printed_9_4636_is_a_misprint():
    cs = ident.candidates_from_state(state=paper_state(-0.5, 3.0), omega=3.0, eps=EPS, f=F)
    assert _printed(cs.triples[1].omega_n_sq, "9.4636") != "9.4636"
    # the mirror image of case 1's 8.5064 about omega^2 = 9: 18 - 8.5064
    assert _printed(cs.triples[1].omega_n_sq, "9.4936") == "9.4936"


@pytest.mark.parametrize(("h_true", "k_xx", "k_yy"), [(0.5, 10.95, 9.95), (-0.5, 9.95, 10.95)])
def test_paper_selection_gives_true_suspension(h_true, k_xx, k_yy):
    states = [paper_state(h_true, w) for w in (3.0, 4.0)]
    res = ident.identify_paper(omegas=[3.0, 4.0], states=states, eps=EPS, f=F)
    assert res.status == "ok", res.message
    sol = res.solution
    assert sol is not None
    assert sol.h == pytest.approx(h_true, abs=1e-9)
    assert sol.omega_n_sq == pytest.approx(10.45, abs=1e-9)
    assert sol.k_xy == pytest.approx(0.5, abs=1e-9)
    assert sol.k_xx == pytest.approx(k_xx, abs=1e-9)
    assert sol.k_yy == pytest.approx(k_yy, abs=1e-9)
    assert res.mismatch < 1e-10
    # the direction of travel (sign of H) picks the family without a second test
    assert all(t.preferred_family == sol.family for t in res.tests)


_formula_params = st.tuples(
    st.floats(-1.5, 1.5),  # h
    st.floats(5.0, 20.0),  # omega_n^2
    st.floats(-1.5, 1.5),  # k_xy
    st.floats(0.5, 3.0),  # eps
    st.floats(0.5, 2.0),  # f
    st.floats(1.5, 6.0),  # omega
    st.floats(0.0, 10.0),  # sample time
)


@settings(max_examples=60, deadline=None, derandomize=True)
@given(_formula_params)
def test_printed_section_6_formulas_hold(p):
    h, wn2, kxy, eps, f, w, t = p
    if abs(h) < 0.1:
        return  # h = 0 makes the (1, 1) drive a line: a*b -> 0 and the printed b loses digits
    kxx, kyy = wn2 + h, wn2 - h
    state = steady_state_at(
        steady_amplitudes(k_xx=kxx, k_yy=kyy, k_xy=kxy, eps=eps, f=f, omega=w), w, t
    )
    x, y, vx, vy = state
    # (31)/(32) exactly as printed
    E = (w * w * (x * x + y * y) + vx * vx + vy * vy) / 2
    H = x * vy - y * vx
    R = math.sqrt(E * E - w * w * H * H)
    a, b = math.sqrt(E + R) / w, math.sqrt(E - R) / w
    s2, c2 = (w * w * x * y + vx * vy) / R, (w * w * (x * x - y * y) + vx * vx - vy * vy) / (2 * R)
    assert s2 * s2 + c2 * c2 == pytest.approx(1.0, abs=1e-9)
    # H > 0: parametrization (30) with angle phi; H < 0: (41) with angle pi/2 - phi, which is
    # (30) with x and y exchanged, so k_xx and k_yy exchange their roles in (34)-(37).
    phi = 0.5 * math.atan2(s2, c2)
    if H < 0:
        phi, kxx_, kyy_, sgn = 0.5 * math.pi - phi, kyy, kxx, -1.0
    else:
        kxx_, kyy_, sgn = kxx, kyy, 1.0
    S2, C2 = math.sin(2 * phi), math.cos(2 * phi)
    r = eps * w / (2 * a * b)
    rel = 1e-6 * (1 + wn2)
    # (34) for (30), (42) for (41): the phase theta = omega t + theta0 from the coordinates of
    # the state along the major and minor axes (a cos theta, b sin theta).
    if H >= 0:
        major, minor = (math.cos(phi), math.sin(phi)), (-math.sin(phi), math.cos(phi))
    else:
        major, minor = (math.sin(phi), math.cos(phi)), (math.cos(phi), -math.sin(phi))
    along = (x * major[0] + y * major[1]) / a
    across = (x * minor[0] + y * minor[1]) / b
    theta0 = math.atan2(across, along) - w * t
    cp, sp = math.cos(phi), math.sin(phi)
    if H >= 0:  # (34)
        lhs = [
            -w * w * a * cp - eps * w * b * sp + kxx * a * cp + kxy * a * sp,
            w * w * b * sp - eps * w * a * cp - kxx * b * sp + kxy * b * cp,
            -w * w * a * sp + eps * w * b * cp + kyy * a * sp + kxy * a * cp,
            -w * w * b * cp - eps * w * a * sp + kyy * b * cp - kxy * b * sp,
        ]
    else:  # (42)
        lhs = [
            -w * w * a * sp + eps * w * b * cp + kxx * a * sp + kxy * a * cp,
            -w * w * b * cp - eps * w * a * sp + kxx * b * cp - kxy * b * sp,
            -w * w * a * cp - eps * w * b * sp + kyy * a * cp + kxy * a * sp,
            w * w * b * sp - eps * w * a * cp - kyy * b * sp + kxy * b * cp,
        ]
    rhs = [-f * math.sin(theta0), f * math.cos(theta0)] * 2
    assert lhs == pytest.approx(rhs, abs=1e-6 * f)
    # (36)
    assert kxx_ == pytest.approx(
        kxy + w * w + r * (a * a + b * b - (a * a - b * b) * (C2 + S2)), abs=rel
    )
    assert kyy_ == pytest.approx(
        kxy + w * w - r * (a * a + b * b + (a * a - b * b) * (C2 - S2)), abs=rel
    )
    # (37): quadratic in k_xy/m
    q37 = (
        (a * a + b * b + (a * a - b * b) * S2) * kxy**2
        + (a * b - (a**4 + b**4) / (2 * a * b)) * eps * w * math.sin(4 * phi) * kxy
        + eps**2
        * w**2
        / (16 * a * a * b * b)
        * (
            2 * (a * a + b * b) ** 3
            + 8 * a * a * b * b * (a * a + b * b)
            - 2 * (a * a - b * b) ** 2 * (a * a + b * b) * math.cos(4 * phi)
            - (a * a - b * b) * (3 * (a * a + b * b) ** 2 + 4 * a * a * b * b) * S2
            + (a * a - b * b) ** 3 * math.sin(6 * phi)
        )
        - f * f
    )
    assert q37 == pytest.approx(0.0, abs=1e-6 * f * f)
    # (39)/(43): h and k_xy/m; (40): the quadratic in omega_n^2 - omega^2
    assert h == pytest.approx(sgn * r * (a * a + b * b - (a * a - b * b) * S2), abs=rel)
    assert kxy == pytest.approx(wn2 - w * w + r * (a * a - b * b) * C2, abs=rel)
    u = wn2 - w * w
    q40 = (
        (a * a + b * b + (a * a - b * b) * S2) * u * u
        + (a**4 - b**4) * eps * w * C2 / (a * b) * u
        + (a * a + b * b) ** 2
        * eps**2
        * w**2
        * (a * a + b * b - (a * a - b * b) * S2)
        / (4 * a * a * b * b)
        - f * f
    )
    assert q40 == pytest.approx(0.0, abs=1e-6 * f * f)


@settings(max_examples=100, deadline=None, derandomize=True)
@given(
    a=st.floats(0.01, 10.0),
    ratio=st.floats(0.0, 1.0),
    phi=st.floats(-1.5, 1.5),
    theta=st.floats(-10.0, 10.0),
    omega=st.floats(0.1, 100.0),
    mirrored=st.booleans(),
)
def test_ellipse_from_state_inverts_parametrizations_30_and_41(
    *, a, ratio, phi, theta, omega, mirrored
):
    b = a * ratio
    c, s = math.cos(theta), math.sin(theta)
    if not mirrored:  # (30)
        x = a * c * math.cos(phi) - b * s * math.sin(phi)
        y = a * c * math.sin(phi) + b * s * math.cos(phi)
        vx = omega * (-a * s * math.cos(phi) - b * c * math.sin(phi))
        vy = omega * (-a * s * math.sin(phi) + b * c * math.cos(phi))
        major = phi
    else:  # (41) with angle psi = phi: major axis at pi/2 - phi
        x = a * c * math.sin(phi) + b * s * math.cos(phi)
        y = a * c * math.cos(phi) - b * s * math.sin(phi)
        vx = omega * (-a * s * math.sin(phi) + b * c * math.cos(phi))
        vy = omega * (-a * s * math.cos(phi) - b * c * math.sin(phi))
        major = 0.5 * math.pi - phi
    ell = ident.ellipse_from_state(x=x, y=y, vx=vx, vy=vy, omega=omega)
    assert ell.a == pytest.approx(a, rel=1e-9)
    assert ell.b == pytest.approx(b, rel=1e-7, abs=1e-9 * a)
    assert ell.momentum == pytest.approx(
        (-1 if mirrored else 1) * omega * a * b, abs=1e-9 * omega * a * a
    )
    if ratio < 0.999:  # the axis of a circle is undefined
        d = (ell.phi - major) % math.pi
        assert min(d, math.pi - d) < 1e-6 / (1 - ratio)
    assert -0.5 * math.pi < ell.phi <= 0.5 * math.pi


def test_candidates_no_real_root_is_a_result():
    ell = ident.ellipse_from_state(
        x=0.2, y=0.1, vx=0.0, vy=0.3, omega=3.0
    )  # a real ellipse, inconsistent with a tiny drive: C of (40) dominates
    cs = ident.candidates(a=ell.a, b=ell.b, phi=ell.phi, omega=3.0, eps=2.0, f=1e-3)
    assert cs.status == "no_real_root"
    assert cs.triples == ()
    assert cs.discriminant < 0
    assert "no real root" in cs.message
    res = ident.common_triple([cs, cs])
    assert res.status == "no_real_root" and res.solution is None


def test_h_zero_is_not_identifiable_from_the_1_1_drive():
    # K (1, 1) = (k_xx + k_xy, k_xy + k_yy) is parallel to (1, 1) iff h = 0: the motion is a line.
    params = ResonatorParams.identification(h=0.0, omega_n_sq=10.45, k_xy=0.5, eps=EPS)
    omega = 3.0
    run = ident.simulate_forced(params, drive=Drive.identification(omega=omega, f=F), periods=30)
    cs = ident.candidates_from_state(state=run.state[-1], omega=omega, eps=EPS, f=F)
    assert cs.status == "degenerate" and cs.triples == ()
    t, s = run.last_periods(5)
    r = ident.demodulate(t=t, x=s[:, 0], y=s[:, 1], omega=omega)
    ls = ident.identify_least_squares([r], f=F, eps=EPS)
    assert ls.status in {"underdetermined", "ill_conditioned"}


def test_candidates_degenerate_line():
    cs = ident.candidates(a=0.3, b=0.0, phi=0.7, omega=3.0, eps=2.0, f=1.0)
    assert cs.status == "degenerate" and cs.triples == ()


def test_candidates_preferred_family_needs_momentum():
    base = dict(a=0.3, b=0.1, phi=0.7, omega=3.0, eps=2.0, f=1.0)
    assert ident.candidates(**base).preferred_family == 0
    assert ident.candidates(**base, momentum=-0.09).preferred_family == -1
    assert ident.candidates(**base, momentum=0.09).preferred_family == 1


def test_single_test_cannot_select():
    cs = ident.candidates_from_state(state=paper_state(0.5, 3.0), omega=3.0, eps=EPS, f=F)
    res = ident.common_triple([cs])
    assert res.status == "single_test" and res.solution is None and not res.ok


def test_equal_frequencies_are_ambiguous():
    cs = ident.candidates_from_state(state=paper_state(0.5, 3.0), omega=3.0, eps=EPS, f=F)
    res = ident.common_triple([cs, cs])
    assert res.status == "ambiguous"


def test_noisy_measurements_give_no_common_triple_at_tight_tolerance():
    rng = np.random.default_rng(7)
    states = [paper_state(0.5, w) * (1 + 1e-3 * rng.standard_normal(4)) for w in (3.0, 4.0)]
    res = ident.identify_paper(omegas=[3.0, 4.0], states=states, eps=EPS, f=F, tol=1e-6)
    assert res.status == "no_common_triple"
    assert res.solution is not None  # the best match, for inspection
    assert res.mismatch > 1e-6
    loose = ident.identify_paper(omegas=[3.0, 4.0], states=states, eps=EPS, f=F, tol=0.05)
    assert loose.status == "ok"
    assert loose.solution is not None
    # 1e-3 noise moves each value by up to 0.03 (eight seeds measured): all three within 0.06
    assert loose.solution.omega_n_sq == pytest.approx(10.45, abs=0.06)
    assert loose.solution.h == pytest.approx(0.5, abs=0.06)
    assert loose.solution.k_xy == pytest.approx(0.5, abs=0.06)


def test_averaging_noisy_ellipses_recovers_the_suspension():
    # The paper's remark: with unbiased noise, use mean a, b, phi. Noise 1e-3 of the amplitude
    # on every sample of the last 10 periods (640 samples per test).
    rng = np.random.default_rng(11)
    params = ResonatorParams.identification(h=0.5, omega_n_sq=10.45, k_xy=0.5, eps=EPS)
    single, many, responses = [], [], []
    for omega in (3.0, 4.0):
        run = ident.simulate_forced(
            params, drive=Drive.identification(omega=omega, f=F), periods=PERIODS
        )
        t, s = run.last_periods(10)
        scale = np.max(np.abs(s), axis=0)
        noisy = s + 1e-3 * scale * rng.standard_normal(s.shape)
        single.append(noisy[-1])
        many.append(noisy)
        responses.append(ident.demodulate(t=t, x=noisy[:, 0], y=noisy[:, 1], omega=omega))
    truth = (10.95, 9.95, 0.5)
    one = ident.identify_paper(omegas=[3.0, 4.0], states=single, eps=EPS, f=F, tol=0.1)
    avg = ident.identify_paper(omegas=[3.0, 4.0], states=many, eps=EPS, f=F, tol=0.1)
    assert avg.status == "ok", avg.message
    assert avg.solution is not None and one.solution is not None
    err_avg = max(
        abs(g - e)
        for g, e in zip(
            (avg.solution.k_xx, avg.solution.k_yy, avg.solution.k_xy), truth, strict=True
        )
    )
    err_one = max(
        abs(g - e)
        for g, e in zip(
            (one.solution.k_xx, one.solution.k_yy, one.solution.k_xy), truth, strict=True
        )
    )
    assert err_avg < 1e-3  # seen 8e-5
    assert err_one > 10 * err_avg  # seen 6e-2
    ls = ident.identify_least_squares(responses, f=F, eps=EPS)
    assert (ls.k_xx, ls.k_yy, ls.k_xy) == pytest.approx(truth, abs=1e-3)  # seen 1.5e-4
    assert ls.relative_residual > 1e-6  # noise shows in the residual


def test_argument_validation_names_the_field():
    with pytest.raises(ValueError, match=r"^omega"):
        ident.ellipse_from_state(x=1, y=0, vx=0, vy=1, omega=0.0)
    with pytest.raises(ValueError, match=r"^vx"):
        ident.ellipse_from_state(x=1, y=0, vx=math.nan, vy=1, omega=1.0)
    with pytest.raises(ValueError, match=r"^eps"):
        ident.candidates(a=0.3, b=0.1, phi=0.0, omega=3.0, eps=-1.0, f=1.0)
    with pytest.raises(ValueError, match=r"^f"):
        ident.candidates(a=0.3, b=0.1, phi=0.0, omega=3.0, eps=1.0, f=math.inf)
    with pytest.raises(ValueError, match=r"^tol"):
        ident.common_triple([], tol=0.0)
    with pytest.raises(ValueError, match=r"^tests"):
        ident.common_triple([])
    with pytest.raises(ValueError, match=r"^states"):
        ident.identify_paper(omegas=[3.0, 4.0], states=np.zeros((1, 4)), eps=2.0, f=1.0)
    with pytest.raises(ValueError, match=r"^states"):
        ident.identify_paper(omegas=[3.0], states=[np.zeros((2, 3))], eps=2.0, f=1.0)
    with pytest.raises(ValueError, match=r"^states"):
        ident.mean_ellipse(states=np.zeros((0, 4)), omega=1.0)
    with pytest.raises(ValueError, match=r"^b"):
        ident.Ellipse(a=1.0, b=-0.1, phi=0.0, energy=1.0, momentum=0.0)
    with pytest.raises(ValueError, match=r"^family"):
        ident.Triple(h=0.0, omega_n_sq=1.0, k_xy=0.0, family=2)


@settings(
    max_examples=100,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.filter_too_much],
)
@given(
    h=st.floats(-2.0, 2.0),
    wn2=st.floats(4.0, 25.0),
    kxy=st.floats(-2.0, 2.0),
    eps=st.floats(0.5, 3.0),
    f=st.floats(0.5, 2.0),
    omega1=st.floats(1.5, 5.0),
    ratio=st.floats(1.2, 1.8),
)
def test_random_suspensions_recovered(*, h, wn2, kxy, eps, f, omega1, ratio):
    if abs(h) < 0.2:
        return  # h = 0 makes the (1, 1) drive a line (see test_h_zero_is_not_identifiable)
    params = ResonatorParams.identification(h=h, omega_n_sq=wn2, k_xy=kxy, eps=eps)
    omegas = [omega1, omega1 * ratio]
    states, responses = [], []
    for w in omegas:
        # free motion decays as e^{-eps t / 2}: settle to e^{-36}
        periods = math.ceil(72.0 / eps * w / (2 * math.pi))
        spp = max(8, ident.min_samples_per_period(params, omega=w))
        run = ident.simulate_forced(
            params,
            drive=Drive.identification(omega=w, f=f),
            periods=periods,
            samples_per_period=spp,
        )
        states.append(run.state[-1])
        t, s = run.last_periods(2)
        responses.append(ident.demodulate(t=t, x=s[:, 0], y=s[:, 1], omega=w))
    res = ident.identify_paper(omegas=omegas, states=states, eps=eps, f=f)
    assert res.status == "ok", res.message
    sol = res.solution
    assert sol is not None
    assert (sol.k_xx, sol.k_yy, sol.k_xy) == pytest.approx((wn2 + h, wn2 - h, kxy), abs=1e-6)
    assert all(t.preferred_family == sol.family for t in res.tests)
    assert all(t.preferred_family == (1 if h > 0 else -1) for t in res.tests)  # sign H = sign h
    ls = ident.identify_least_squares(responses, f=f, eps=eps)
    assert ls.status == "ok"
    assert (ls.k_xx, ls.k_yy, ls.k_xy) == pytest.approx((wn2 + h, wn2 - h, kxy), abs=1e-6)
    lsd = ident.identify_least_squares(responses, f=f, estimate_damping=True)
    assert lsd.status == "ok"
    assert (lsd.k_xx, lsd.k_yy, lsd.k_xy) == pytest.approx((wn2 + h, wn2 - h, kxy), abs=1e-6)
    assert (lsd.c_xx, lsd.c_yy, lsd.c_xy) == pytest.approx((eps, eps, 0.0), abs=1e-6)


def test_real_device_scale_needs_no_rescaling():
    # The paper advises dimensionless time for omega_n ~ 10 kHz; in floating point the
    # formulas are scale-free, so the identification keeps its digits at that scale.
    wn2 = (2 * math.pi * 1e4) ** 2
    h, kxy, eps = 2e-3 * wn2, 1e-3 * wn2, math.sqrt(wn2) / 50
    params = ResonatorParams.identification(h=h, omega_n_sq=wn2, k_xy=kxy, eps=eps)
    omegas = [0.98 * math.sqrt(wn2), 1.03 * math.sqrt(wn2)]
    states, responses = [], []
    for w in omegas:
        run = ident.simulate_forced(
            params, drive=Drive.identification(omega=w, f=1.0), periods=2000, samples_per_period=16
        )
        states.append(run.state[-1])
        t, s = run.last_periods(5)
        responses.append(ident.demodulate(t=t, x=s[:, 0], y=s[:, 1], omega=w))
    res = ident.identify_paper(omegas=omegas, states=states, eps=eps, f=1.0)
    assert res.status == "ok" and res.solution is not None
    truth = (wn2 + h, wn2 - h, kxy)
    got = (res.solution.k_xx, res.solution.k_yy, res.solution.k_xy)
    assert got == pytest.approx(truth, abs=1e-10 * wn2)
    assert res.solution.h == pytest.approx(h, rel=1e-9)
    ls = ident.identify_least_squares(responses, f=1.0, eps=eps)
    assert (ls.k_xx, ls.k_yy, ls.k_xy) == pytest.approx(truth, abs=1e-10 * wn2)
