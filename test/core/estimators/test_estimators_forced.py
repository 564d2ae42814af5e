"""Forced-mode estimator, eqs. (3)–(5): demodulation and exact inversion of (4).

References: the exact steady state of eq. (2) for constant Ωz, obtained by solving the 2×2
complex phasor system directly (not through (4)); the digest's closed form at ω = ωn; and
DOP853 (rtol 1e-12) from a zero initial state for the settling behaviour.
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from _reference import dop853_reference
from hypothesis import example, given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp

from vibrogyro_ros.core.estimators import (
    NOT_PROVIDED,
    Estimates,
    Flag,
    ForcedEstimatorConfig,
    ForcedOscillationEstimator,
)
from vibrogyro_ros.core.params import Drive, ResonatorParams

WN = 2.0 * math.pi
DT = 1.0 / 32.0
EPS = WN / 25.0  # Q = 25: short settling keeps the DOP853 runs small


def config(**kw: object) -> ForcedEstimatorConfig:
    base: dict[str, object] = {
        "params": ResonatorParams.isotropic(omega_n=WN, eps=EPS),
        "dt": DT,
        "decimation": 64,
    }
    base.update(kw)
    return ForcedEstimatorConfig(**base)  # type: ignore[arg-type]


def phasors(*, rate: float, omega: float, eps: float, f: float, phase: float) -> np.ndarray:
    """X, Y of the steady state of eq. (2) with Fy/m = f sin(ωt + phase), by a 2×2 solve."""
    d = -(omega**2) + 1j * eps * omega + WN**2 - rate**2
    c = 2j * omega * rate
    a = np.array([[d, -c], [c, d]])
    rhs = np.array([0.0, -1j * f * np.exp(1j * phase)])
    return np.linalg.solve(a, rhs)


def steady_state(t: np.ndarray, big_x: complex, big_y: complex, omega: float) -> np.ndarray:
    e = np.exp(1j * omega * t)
    return np.stack(
        [
            (big_x * e).real,
            (big_y * e).real,
            (1j * omega * big_x * e).real,
            (1j * omega * big_y * e).real,
        ],
        axis=1,
    )


def grid(duration: float) -> np.ndarray:
    return np.arange(round(duration / DT) + 1) * DT


# --- inversion of (4) -------------------------------------------------------------------------


@settings(max_examples=60, deadline=None, derandomize=True)
@given(
    frac=st.floats(-0.98, 0.98),
    detune=st.floats(0.95, 1.05),
    phase=st.floats(-math.pi, math.pi),
)
def test_invert_matches_forward_model(frac: float, detune: float, phase: float) -> None:
    cfg = config(drive_omega=detune * WN)
    rate = frac * cfg.max_rate
    x, y = phasors(rate=rate, omega=cfg.omega, eps=EPS, f=1.0, phase=phase)
    # (4) as printed: amplitude ratio A/C (the sign lives in the phase).
    w = cfg.omega
    rho_4 = 2 * abs(rate) * w / math.sqrt((w**2 + rate**2 - WN**2) ** 2 + EPS**2 * w**2)
    assert abs(abs(x / y) - rho_4) <= 1e-12 * max(rho_4, 1e-300)
    est = ForcedOscillationEstimator(cfg)
    got, got_phase, out = est.invert(np.array([x / y]))
    assert got[0] == pytest.approx(rate, rel=1e-9, abs=1e-12 * WN)
    assert got_phase[0] == pytest.approx(rate, rel=1e-9, abs=1e-12 * WN)
    assert out[0] == 0.0


def test_digest_closed_form_at_resonance() -> None:
    cfg = config()
    est = ForcedOscillationEstimator(cfg)
    for rate in np.linspace(-0.95, 0.95, 20) * math.sqrt(EPS * WN):  # excludes 0 (ρ = 0)
        x, y = phasors(rate=rate, omega=WN, eps=EPS, f=0.7, phase=0.3)
        rho = abs(x / y)
        closed = (2 * WN**2 - WN * math.sqrt(4 * WN**2 - rho**4 * EPS**2)) / rho**2
        got = est.invert(np.array([x / y]))[0][0]
        assert got * got == pytest.approx(closed, rel=1e-9, abs=1e-15)
        assert math.copysign(1.0, got) == math.copysign(1.0, rate)
    assert cfg.max_rate == pytest.approx(math.sqrt(EPS * WN))


def test_upper_branch_reported() -> None:
    """Above (Δ² + ε²ω²)^¼ the amplitude is ambiguous: the phase picks the branch, flagged."""
    cfg = config()
    est = ForcedOscillationEstimator(cfg)
    for rate in (1.3 * cfg.max_rate, -2.0 * cfg.max_rate):
        x, y = phasors(rate=rate, omega=WN, eps=EPS, f=1.0, phase=0.0)
        got, _, out = est.invert(np.array([x / y]))
        assert got[0] == pytest.approx(rate, rel=1e-9)
        assert out[0] == 1.0


def test_small_rate_limit_is_eq5() -> None:
    """For Ωz² ≪ εωn the exact inversion reduces to (5), x/C ≈ 2Ωz/ε; beyond, (5) is off."""
    est = ForcedOscillationEstimator(config())
    small = 1e-4 * math.sqrt(EPS * WN)
    x, y = phasors(rate=small, omega=WN, eps=EPS, f=1.0, phase=0.0)
    assert abs(x / y) * EPS / 2 == pytest.approx(small, rel=1e-6)
    # ... and the estimator's exact inversion gives the same there
    assert est.invert(np.array([x / y]))[0][0] == pytest.approx(abs(x / y) * EPS / 2, rel=1e-6)
    big = 0.8 * math.sqrt(EPS * WN)
    x, y = phasors(rate=big, omega=WN, eps=EPS, f=1.0, phase=0.0)
    assert abs(abs(x / y) * EPS / 2 - big) / big > 0.1
    assert est.invert(np.array([x / y]))[0][0] == pytest.approx(big, rel=1e-10)


# --- a resonator that is not isotropic -------------------------------------------------------


def general_phasors(p: ResonatorParams, *, rate: float, omega: float, f: float) -> np.ndarray:
    """X, Y of the steady state of the full eq. (1), y driven by f sin ωt: both rows solved.

    Written from the case-frame equations as in ``_reference.case_frame_rhs`` (not from
    the estimator's sense-row model): the drive's back-reaction through the y row is kept.
    """
    cross = p.k_xy + p.omega_x * p.omega_y
    kx = p.k_xx - p.omega_y**2 - rate**2 - omega**2
    ky = p.k_yy - p.omega_x**2 - rate**2 - omega**2
    a = np.array(
        [
            [kx + 1j * omega * p.c_xx, cross + 1j * omega * p.c_xy - 2j * omega * rate],
            [cross + 1j * omega * p.c_xy + 2j * omega * rate, ky + 1j * omega * p.c_yy],
        ]
    )
    return np.linalg.solve(a, np.array([0.0, -1j * f]))


@settings(max_examples=80, deadline=None, derandomize=True)
@given(
    frac=st.floats(-0.9, 0.9),
    split=st.floats(-0.5, 0.5),
    k_xy=st.floats(-0.3, 0.3),
    c_ratio=st.floats(0.6, 1.4),
    c_xy=st.floats(-0.2, 0.2),
    detune=st.floats(0.98, 1.02),
)
# at Ωz = 0 a coupling makes an upper-branch rate fit the same ratio: the lower one is kept
@example(frac=0.0, split=0.0, k_xy=0.21875, c_ratio=1.0, c_xy=0.0, detune=1.0)
@example(frac=0.0, split=0.0, k_xy=0.0, c_ratio=0.75, c_xy=0.125, detune=1.0)
def test_anisotropic_resonator_is_inverted_exactly(
    frac: float,
    split: float,
    k_xy: float,
    c_ratio: float,
    c_xy: float,
    detune: float,
) -> None:
    # Frequency split, stiffness coupling, unequal and cross damping: the
    # mean-ωn, mean-ε inversion of (4) read a split of ε/4 as a 3 % rate error, c_xx = 1.1 ε
    # as 9 %, without a flag. The sense row inverts them exactly.
    c_xx, c_yy = EPS * c_ratio, EPS * (2.0 - c_ratio)
    p = ResonatorParams(
        k_xx=WN**2 + split * EPS * WN,
        k_yy=WN**2 - split * EPS * WN,
        k_xy=k_xy * EPS * WN,
        c_xx=c_xx,
        c_yy=c_yy,
        c_xy=c_xy * math.sqrt(c_xx * c_yy),
    )
    cfg = config(params=p, drive_omega=detune * WN)
    rate = frac * cfg.max_rate
    x, y = general_phasors(p, rate=rate, omega=cfg.omega, f=1.0)
    got, got_phase, out = ForcedOscillationEstimator(cfg).invert(np.array([x / y]))
    assert got[0] == pytest.approx(rate, rel=1e-9, abs=1e-12 * WN)
    if abs(frac) > 1e-6:  # (at Ωz = 0 the phase ε/(2 Re(1/R')) is 0/0: rounding decides)
        assert got_phase[0] == pytest.approx(rate, rel=1e-9)
    assert out[0] == 0.0


@pytest.mark.parametrize(
    "aniso",
    [
        {"k_xx": WN**2 + 0.25 * EPS * WN, "k_yy": WN**2 - 0.25 * EPS * WN},
        {"k_xx": WN**2, "k_yy": WN**2, "c_xx": 1.1 * EPS, "c_yy": 0.9 * EPS},
        {"k_xx": WN**2, "k_yy": WN**2, "k_xy": 1e-4 * WN**2, "c_xy": 0.1 * EPS},
    ],
)
def test_anisotropic_resonator_from_rest_dop853(aniso: dict[str, float]) -> None:
    # The helper's reproduction of the defect, on DOP853 data from rest: the settled
    # outputs (as flagged by the estimator itself) are the true rate to 1e-5.
    p = ResonatorParams(**{"c_xx": EPS, "c_yy": EPS, **aniso})
    cfg = config(params=p)
    rate = 0.03 * WN
    t = grid(cfg.settling_time + 12.0)
    s = dop853_reference(
        p,
        drive=Drive(omega=WN, amp_y=1.0),
        state0=(0.0, 0.0, 0.0, 0.0),
        knots_t=np.array([t[0] - DT, t[-1]]),
        knots_w=np.array([rate, rate]),
        t_out=t,
    )
    e = ForcedOscillationEstimator(cfg).update(t, s)
    settled = (e.flags & Flag.UNSETTLED) == 0
    assert settled.sum() >= 5
    assert np.abs(e.rate[settled] / rate - 1.0).max() <= 1e-5


@pytest.mark.parametrize(
    "params",
    [
        ResonatorParams.isotropic(omega_n=WN, eps=EPS),
        ResonatorParams(
            k_xx=WN**2 + 0.2 * EPS * WN,
            k_yy=WN**2 - 0.2 * EPS * WN,
            k_xy=0.1 * EPS * WN,
            c_xx=1.1 * EPS,
            c_yy=0.9 * EPS,
            c_xy=0.05 * EPS,
        ),
    ],
)
def test_rate_variance_matches_the_scatter_under_pickoff_noise(params: ResonatorParams) -> None:
    # rate_var (the fit residuals propagated through the inversion) against the scatter of
    # 1000 outputs of white pick-off noise, fixed seed: the scatter's own 99 % band is
    # ±2.58·sqrt(2/1000) ≈ ±12 %.
    cfg = config(params=params, settle_time=0.0)
    t = grid(2000.0)
    rate = 0.02 * WN
    x, y = general_phasors(params, rate=rate, omega=WN, f=1.0)
    s = steady_state(t, x, y, WN)
    s[:, :2] += 1e-3 * abs(y) * np.random.default_rng(3).standard_normal((t.size, 2))
    e = ForcedOscillationEstimator(cfg).update(t, s)
    assert e.rate.size == 1000
    assert abs(np.mean(e.rate) / rate - 1.0) < 1e-3  # unbiased at this noise
    # (the stream's first output is not provided: no earlier one bounds its lag)
    assert e.rate_var[0] == NOT_PROVIDED
    assert 0.85 < np.mean(e.rate_var[1:]) / np.var(e.rate[1:]) < 1.15


@pytest.mark.parametrize(
    "params",
    [
        ResonatorParams.isotropic(omega_n=WN, eps=EPS),
        ResonatorParams(k_xx=WN**2, k_yy=WN**2, k_xy=0.1 * EPS * WN, c_xx=EPS, c_yy=EPS),
    ],
)
def test_at_rest_under_noise_the_lower_branch_is_kept(params: ResonatorParams) -> None:
    # At Ωz = 0 the ratio is noise with a random phase: a branch chosen by the misfit alone
    # sent 30 % of the outputs to the upper root (10^8 rad/s in the pipeline).
    cfg = config(params=params, settle_time=0.0)
    t = grid(400.0)
    x, y = general_phasors(params, rate=0.0, omega=WN, f=1.0)
    s = steady_state(t, x, y, WN)
    s[:, :2] += 1e-4 * abs(y) * np.random.default_rng(5).standard_normal((t.size, 2))
    e = ForcedOscillationEstimator(cfg).update(t, s)
    assert not np.any(e.flags & Flag.OUT_OF_RANGE)
    # the scatter the residuals predict, not a jump: |rate| within 5 of its own sigma
    assert np.max(np.abs(e.rate[1:]) / np.sqrt(e.rate_var[1:])) < 5.0


def test_just_below_the_lowest_natural_frequency_the_upper_root_is_still_taken() -> None:
    # forced.yaml's resonator (ωn = 2π·100, ε = 20): a true rate just below ω_min is on the
    # upper branch; 1 % ratio noise pushes its root over ω_min, and a strict reach limit
    # then returned the lower root (about max_rate, 5× off) without a flag.
    wn = 2.0 * math.pi * 100.0
    p = ResonatorParams.isotropic(omega_n=wn, eps=20.0)
    cfg = ForcedEstimatorConfig(params=p, dt=2.0 * math.pi / (wn * 32), decimation=32)
    est = ForcedOscillationEstimator(cfg)
    rng = np.random.default_rng(8)
    for rate in (0.99 * wn, 0.995 * wn, 0.999 * wn):
        x, y = general_phasors(p, rate=rate, omega=wn, f=1.0)
        noise = 1e-2 * (rng.standard_normal(2000) + 1j * rng.standard_normal(2000))
        got, _, out = est.invert((x / y) * (1.0 + noise))
        assert np.all(np.abs(np.abs(got) / rate - 1.0) < 0.1), rate
        assert np.all(out == 1.0)  # beyond max_rate: flagged
        # the sign sits in Re(R)/|R| ≈ εω/Ωz² ≈ 0.03 here, 3 σ of this noise: rarely lost
        assert np.mean(got > 0.0) > 0.99


def test_settling_time_follows_the_smaller_damping_eigenvalue() -> None:
    # the slowest free transient decays as e^{-ε_min t/2}
    p = ResonatorParams(k_xx=WN**2, k_yy=WN**2, c_xx=1.2 * EPS, c_yy=0.8 * EPS, c_xy=0.1 * EPS)
    cfg = config(params=p)
    eps_min = float(np.linalg.eigvalsh([[p.c_xx, p.c_xy], [p.c_xy, p.c_yy]])[0])
    assert cfg.eps_min == pytest.approx(eps_min, rel=1e-12)
    assert cfg.settling_time == pytest.approx(28.47 / eps_min, rel=1e-3)
    singular = ResonatorParams(k_xx=WN**2, k_yy=WN**2, c_xx=1.0, c_yy=1.0, c_xy=1.0)
    with pytest.raises(ValueError, match="params: .*positive definite damping"):
        config(params=singular)


# --- streaming on signals ---------------------------------------------------------------------


@pytest.mark.parametrize("detune", [1.0, 0.98])
@pytest.mark.parametrize("decimation", [64, 77])  # whole periods, and not
@pytest.mark.parametrize("phase", [0.0, 2.1])
def test_exact_steady_state(detune: float, decimation: int, phase: float) -> None:
    cfg = config(drive_omega=detune * WN, decimation=decimation, settle_time=0.0)
    t = grid(40.0)
    for rate in (0.004 * WN, -0.03 * WN, 0.05 * WN):
        x, y = phasors(rate=rate, omega=cfg.omega, eps=EPS, f=1.0, phase=phase)
        e = ForcedOscillationEstimator(cfg).update(t, steady_state(t, x, y, cfg.omega))
        assert len(e) == t.size // decimation
        assert np.abs(e.rate / rate - 1.0).max() <= 1e-9
        assert not np.any(e.flags)
        assert np.all(e.rate_var <= (1e-7 * rate) ** 2)  # rounding floor of Σv² − cᵀGc
        # Angle: integral of the rate from the first sample.
        assert e.angle[-1] == pytest.approx(rate * (e.t[-1] - t[0]), rel=1e-9)


def dop853_forced(t: np.ndarray, rate: float, omega: float, phase: float) -> np.ndarray:
    def rhs(tt: float, s: np.ndarray) -> list[float]:
        x, y, vx, vy = s
        fy = math.sin(omega * tt + phase)
        ax = -EPS * vx - (WN**2 - rate**2) * x + 2 * rate * vy
        ay = -EPS * vy - (WN**2 - rate**2) * y - 2 * rate * vx + fy
        return [vx, vy, ax, ay]

    sol = solve_ivp(
        rhs, (t[0], t[-1]), [0.0] * 4, method="DOP853", rtol=1e-12, atol=1e-14, t_eval=t
    )
    return np.asarray(sol.y.T)


@pytest.mark.parametrize(
    ("detune", "rate"), [(1.0, 0.02 * WN), (1.0, -0.05 * WN), (0.98, 0.01 * WN)]
)
def test_settling_from_rest_dop853(detune: float, rate: float) -> None:
    cfg = config(drive_omega=detune * WN)
    assert cfg.settling_time == pytest.approx(28.47 / EPS, rel=1e-3)  # (1 + u) e^-u = 1e-5
    t = grid(cfg.settling_time + 15.0)
    s = dop853_forced(t, rate, cfg.omega, phase=0.9)
    e = ForcedOscillationEstimator(cfg).update(t, s)
    settled = (e.flags & Flag.UNSETTLED) == 0
    assert settled.sum() >= 5 and (~settled).sum() > 0
    # The settling time is defined for 1e-5 (measured ≤ 1.9e-6 on DOP853 data).
    assert np.abs(e.rate[settled] / rate - 1.0).max() <= 1e-5
    # Early on the transient is large, and the estimator says so: no rate or angle provided
    # (REP 145's −1) until it has settled; from then on the variance covers the error.
    assert abs(e.rate[0] / rate - 1.0) > 0.1
    assert np.all(e.rate_var[~settled] == NOT_PROVIDED)
    assert np.all(e.angle_var[~settled] == NOT_PROVIDED)
    err = e.rate[settled] - rate
    assert np.all(err * err <= 25.0 * e.rate_var[settled])


def test_propagator_drive() -> None:
    import vibrogyro_ros.core.propagator as prop_mod

    cfg = config()
    rate = 0.03 * WN
    t = grid(cfg.settling_time + 10.0)
    blk = prop_mod.simulate(
        cfg.params,
        t=t,
        omega_z=np.full(t.size, rate),
        state0=(0.0, 0.0, 0.0, 0.0),
        drive=Drive.forced_y(omega=WN, f=1.0, phase=-0.4),
    )
    est = ForcedOscillationEstimator(cfg)
    parts = [est.update(blk.t[a : a + 500], blk.state[a : a + 500]) for a in range(0, t.size, 500)]
    e = Estimates.concat(parts)
    settled = (e.flags & Flag.UNSETTLED) == 0
    assert np.abs(e.rate[settled] / rate - 1.0).max() <= 1e-5  # measured 4.6e-7


# --- properties -------------------------------------------------------------------------------

_T = grid(30.0)
_X, _Y = phasors(rate=0.02 * WN, omega=WN, eps=EPS, f=1.0, phase=0.5)
# A steady state plus a decaying free transient: data that changes from interval to interval.
_S = steady_state(_T, _X, _Y, WN) + 0.3 * np.exp(-EPS * _T / 2)[:, None] * np.stack(
    [np.cos(WN * _T), np.sin(1.01 * WN * _T), -WN * np.sin(WN * _T), WN * np.cos(WN * _T)],
    axis=1,
)


@settings(max_examples=40, deadline=None, derandomize=True)
@given(
    cuts=st.lists(st.integers(min_value=1, max_value=_T.size - 1), max_size=8),
    decimation=st.integers(min_value=32, max_value=100),
)
def test_block_split_invariance(cuts: list[int], decimation: int) -> None:
    cfg = config(decimation=decimation)
    whole = ForcedOscillationEstimator(cfg).update(_T, _S)
    est = ForcedOscillationEstimator(cfg)
    edges = [0, *sorted(set(cuts)), _T.size]
    split = Estimates.concat([est.update(_T[a:b], _S[a:b]) for a, b in itertools.pairwise(edges)])
    for name in ("t", "rate", "angle", "rate_var", "angle_var", "flags"):
        np.testing.assert_array_equal(getattr(split, name), getattr(whole, name), err_msg=name)
    est.reset()
    np.testing.assert_array_equal(est.update(_T, _S).rate, whole.rate)


@settings(max_examples=30, deadline=None, derandomize=True)
@given(rate=st.floats(-0.9, 0.9), phase=st.floats(-math.pi, math.pi))
def test_mirror_symmetry(rate: float, phase: float) -> None:
    """Ωz → −Ωz with y → −y (drive flipped too): the rate changes sign exactly."""
    cfg = config(settle_time=0.0)
    w = rate * cfg.max_rate
    x, y = phasors(rate=w, omega=WN, eps=EPS, f=1.0, phase=phase)
    t = grid(10.0)
    s = steady_state(t, x, y, WN)
    e = ForcedOscillationEstimator(cfg).update(t, s)
    em = ForcedOscillationEstimator(cfg).update(t, s * np.array([1.0, -1.0, 1.0, -1.0]))
    np.testing.assert_array_equal(em.rate, -e.rate)
    assert np.abs(e.rate - w).max() <= 1e-9 * WN


# --- bad input --------------------------------------------------------------------------------


def test_dead_drive_is_ill_conditioned() -> None:
    t = grid(5.0)
    e = ForcedOscillationEstimator(config()).update(t, np.zeros((t.size, 4)))
    assert np.all(np.isnan(e.rate)) and np.all(e.flags & Flag.ILL_CONDITIONED)


def test_bad_samples() -> None:
    t = grid(3.0)
    s = steady_state(t, _X, _Y, WN)
    est = ForcedOscillationEstimator(config())
    bad = s.copy()
    bad[5, 1] = np.nan
    with pytest.raises(ValueError, match=r"^state"):
        est.update(t, bad)
    with pytest.raises(ValueError, match=r"^state: \|values\| must be <= 1e\+30"):
        est.update(t, s * 1e80)
    with pytest.raises(ValueError, match=r"^t"):
        est.update(t[::-1], s)
    est.update(t[:40], s[:40])
    with pytest.raises(ValueError, match=r"^t"):
        est.update(t[41:], s[41:])


@pytest.mark.parametrize(
    ("kw", "field_name"),
    [
        ({"params": ResonatorParams.isotropic(omega_n=WN)}, "params"),
        ({"decimation": 20}, "decimation"),
        ({"decimation": 3.5}, "decimation"),
        ({"decimation": 10**12}, "decimation"),
        ({"drive_omega": -1.0}, "drive_omega"),
        ({"drive_omega": float("nan")}, "drive_omega"),
        ({"drive_omega": 40 * WN}, "drive_omega"),
        ({"settle_time": -1.0}, "settle_time"),
        ({"phi0": float("inf")}, "phi0"),
        ({"dt": 0.5}, "dt"),
    ],
)
def test_bad_config(kw: dict[str, object], field_name: str) -> None:
    with pytest.raises(ValueError, match=rf"^{field_name}"):
        config(**kw)


def test_bandwidth_and_settling_documented() -> None:
    cfg = config()
    assert cfg.bandwidth_hz == pytest.approx(EPS / (4 * math.pi))
    # ... and the lag behind it: a rate step from the exact steady state decays in the
    # estimate as e^{−(t − t_s)/T} with T = 2/ε (measured: within 6e-4 of it at each output)
    import vibrogyro_ros.core.propagator as prop_mod

    cfg = config(decimation=32)
    r1, r2, t_step = 0.01 * EPS, 0.02 * EPS, 10.0
    t = grid(t_step + 40.0)
    big_x, big_y = phasors(rate=r1, omega=WN, eps=EPS, f=1.0, phase=0.0)
    blk = prop_mod.simulate(
        cfg.params,
        t=t,
        omega_z=np.where(t < t_step - 1e-9, r1, r2),
        state0=tuple(steady_state(np.zeros(1), big_x, big_y, WN)[0]),
        drive=Drive.forced_y(omega=WN, f=1.0, phase=0.0),
    )
    e = ForcedOscillationEstimator(cfg).update(blk.t, blk.state)
    after = (e.t > t_step) & (e.t < t_step + 30.0)
    left = (e.rate[after] - r2) / (r1 - r2)
    slope = np.polyfit(e.t[after] - t_step, np.log(left), 1)[0]
    assert -1.0 / slope == pytest.approx(2.0 / EPS, rel=0.02)
    assert np.abs(left - np.exp(-(e.t[after] - t_step) * EPS / 2)).max() < 0.01
    assert np.all(np.abs(e.rate[e.t < t_step - 1.0] / r1 - 1.0) < 1e-9)
    u = EPS * cfg.settling_time / 2
    assert (1 + u) * math.exp(-u) == pytest.approx(1e-5, rel=1e-9)
