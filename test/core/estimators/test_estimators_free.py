"""Free-oscillation estimator: rate by eq. (22), angle by eq. (8), against independent references.

References: the exact undamped solution in the inertial frame (13), ζ = ζ0 cos ωn t + ζ̇0/ωn
sin ωn t, z = e^{−iφ} ζ with φ = ∫Ωz dt integrated analytically (independent of the code
under test), and scipy ``solve_ivp`` DOP853 (rtol 1e-12) on eq. (1)/(2) for damping,
anisotropy and forcing. The profile is a sine plus steps, each step a linear ramp over one
sample (the propagator's piecewise-linear convention).
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field, replace

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp

from vibrogyro_ros.core.estimators import (
    Estimates,
    Flag,
    FreeEstimatorConfig,
    FreeOscillationEstimator,
)
from vibrogyro_ros.core.params import ResonatorParams

WN = 2.0 * math.pi  # 1 Hz resonator: the estimators only see ωn·dt and Ωz/ωn
DT = 1.0 / 32.0  # 32 samples per period


@dataclass(frozen=True)
class Profile:
    """Ωz(t) = c + A sin(νt) + Σ ΔΩ_k ramp((t − t_k)/dt), with φ = ∫Ωz dt in closed form."""

    c: float
    amp: float
    nu: float
    steps: tuple[tuple[float, float], ...] = ()
    dt: float = DT
    kinks: list[float] = field(default_factory=list)

    def __post_init__(self) -> None:
        self.kinks.extend(sorted([s for s, _ in self.steps] + [s + self.dt for s, _ in self.steps]))

    def omega(self, t: np.ndarray | float) -> np.ndarray:
        w = self.c + self.amp * np.sin(self.nu * np.asarray(t))
        for ts, dw in self.steps:
            w = w + dw * np.clip((np.asarray(t) - ts) / self.dt, 0.0, 1.0)
        return np.asarray(w)

    def omega_dot(self, t: float) -> float:
        d = self.amp * self.nu * math.cos(self.nu * t)
        for ts, dw in self.steps:
            if ts <= t < ts + self.dt:
                d += dw / self.dt
        return d

    def phi(self, t: np.ndarray) -> np.ndarray:
        p = self.c * t + self.amp * (1.0 - np.cos(self.nu * t)) / self.nu
        for ts, dw in self.steps:
            u = t - ts
            p = p + dw * np.where(
                u <= 0.0, 0.0, np.where(u < self.dt, u * u / (2 * self.dt), u - self.dt / 2)
            )
        return np.asarray(p)

    @property
    def peak(self) -> float:
        return abs(self.c) + abs(self.amp) + sum(abs(dw) for _, dw in self.steps)


def exact_undamped(t: np.ndarray, state0: tuple[float, ...], prof: Profile) -> np.ndarray:
    """Case-frame state of eq. (9) from the inertial solution (13) (isotropic, ε = 0)."""
    x0, y0, vx0, vy0 = state0
    z0 = complex(x0, y0)
    zeta_dot0 = complex(vx0, vy0) + 1j * float(prof.omega(0.0)) * z0
    c, s = np.cos(WN * t), np.sin(WN * t)
    zeta = z0 * c + zeta_dot0 / WN * s
    zeta_dot = -z0 * WN * s + zeta_dot0 * c
    rot = np.exp(-1j * prof.phi(t))
    z = rot * zeta
    zd = rot * zeta_dot - 1j * prof.omega(t) * z
    return np.stack([z.real, z.imag, zd.real, zd.imag], axis=1)


def dop853(
    t: np.ndarray,
    state0: tuple[float, ...],
    prof: Profile,
    *,
    params: ResonatorParams,
    force: object = None,
) -> np.ndarray:
    """Eq. (1) (Ωx = Ωy = W = 0) by DOP853, restarted at the kinks of the profile."""
    p = params

    def rhs(tt: float, s: np.ndarray) -> list[float]:
        x, y, vx, vy = s
        w = float(prof.omega(tt))
        wd = prof.omega_dot(tt)
        fx, fy = (0.0, 0.0) if force is None else force(tt)  # type: ignore[operator]
        ax = -p.c_xx * vx - p.c_xy * vy - (p.k_xx - w * w) * x - p.k_xy * y + wd * y + 2 * w * vy
        ay = -p.c_xy * vx - p.c_yy * vy - (p.k_yy - w * w) * y - p.k_xy * x - wd * x - 2 * w * vx
        return [vx, vy, ax + fx, ay + fy]

    edges = [t[0], *[k for k in prof.kinks if t[0] < k < t[-1]], t[-1]]
    out = np.empty((t.size, 4))
    s = np.array(state0, dtype=float)
    for a, b in itertools.pairwise(edges):
        mask = (t >= a) & (t <= b)
        te = np.unique(np.concatenate([t[mask], [b]]))
        sol = solve_ivp(rhs, (a, b), s, method="DOP853", rtol=1e-12, atol=1e-14, t_eval=te)
        keep = np.isin(te, t[mask])
        out[mask] = sol.y.T[keep]
        s = sol.y[:, -1]
    return out


def grid(duration: float) -> np.ndarray:
    return np.arange(round(duration / DT) + 1) * DT


def run(cfg: FreeEstimatorConfig, t: np.ndarray, s: np.ndarray, **kw: object) -> Estimates:
    return FreeOscillationEstimator(cfg).update(t, s, **kw)  # type: ignore[arg-type]


def near_kinks(e: Estimates, prof: Profile, m: int) -> np.ndarray:
    """Mark outputs whose interval (plus the 4-sample quadrature stencil) touches a step."""
    near = np.zeros(len(e), dtype=bool)
    for k in prof.kinks:
        near |= np.abs(e.t - k) <= (m / 2 + 5) * DT
    return near


SINE_STEPS = Profile(
    c=0.005 * WN, amp=0.03 * WN, nu=WN / 150, steps=((20.0, 0.015 * WN), (45.0, -0.035 * WN))
)
INITIAL = {
    "line": (1.0, 0.0, 0.0, 0.0),
    "ellipse": (1.0, 0.2, 0.3, -0.5),
    "h0": (0.3, -0.8, 2.0, 1.5),  # h0 = x0ẏ0 − y0ẋ0 + Ωz(0) r0² ≠ 0
}


# --- rate, eq. (22) ---------------------------------------------------------------------------


@pytest.mark.parametrize("average", [False, True])
@pytest.mark.parametrize("ic", sorted(INITIAL))
def test_rate_exact_undamped_sine_steps(ic: str, average: bool) -> None:
    prof, t = SINE_STEPS, grid(80.0)
    s = exact_undamped(t, INITIAL[ic], prof)
    m = 16
    cfg = FreeEstimatorConfig(
        params=ResonatorParams.isotropic(omega_n=WN),
        dt=DT,
        decimation=m,
        omega_z0=float(prof.omega(0.0)),
        angle_average=average,
        rate_fusion=average,
    )
    e = run(cfg, t, s)
    assert len(e) == (t.size - 4) // m
    near = near_kinks(e, prof, m)
    err = np.abs(e.rate - prof.omega(e.t)) / prof.peak
    assert err[~near].max() <= 1e-6
    assert prof.peak >= 0.049 * WN
    # A step inside an interval breaks the polynomial model: the residual variance shows it.
    assert np.all(e.rate_var[near & (err > 1e-3)] > 1e3 * np.median(e.rate_var[~near]))
    # The angle is read from the pattern, not integrated: a step disturbs (through the
    # inertial-velocity correction) only the interval that contains it, and says so.
    aerr = np.abs(e.angle - prof.phi(e.t))
    assert aerr[~near].max() <= 1e-6
    hit = near & (aerr > 1e-6)
    if ic == "line" and not average:
        # a line read sample by sample has no inertial velocity to correct: not disturbed
        assert aerr.max() < 1e-14
    else:
        assert hit.any()
    assert np.all(e.angle_var[hit] > 1e3 * np.median(e.angle_var[~near]))


def test_misprinted_identity_would_fail() -> None:
    """With h0 ≠ 0 the simplified (misprinted) identity after (23) gives a wrong h0."""
    prof, t = SINE_STEPS, grid(10.0)
    x0, y0, vx0, vy0 = INITIAL["h0"]
    s = exact_undamped(t, INITIAL["h0"], prof)
    w0 = float(prof.omega(0.0))
    cfg = FreeEstimatorConfig(
        params=ResonatorParams.isotropic(omega_n=WN), dt=DT, decimation=16, omega_z0=w0
    )
    good = run(cfg, t, s)
    assert np.abs(good.rate - prof.omega(good.t)).max() <= 1e-6 * prof.peak
    h_printed = vy0 * x0 + w0 * x0 * x0  # −ωn(A²+B²−D²−E²) as printed
    h_true = x0 * vy0 - y0 * vx0 + w0 * (x0 * x0 + y0 * y0)
    assert abs(h_printed - h_true) > 0.1
    # The estimator given the printed h0 (through the Ωz(0) that makes its h0 equal to it):
    # every rate is off by δh0/r² (measured 5.2 rad/s, the rates' range being 0.53), against
    # the 1e-6 of the right one.
    r0 = x0 * x0 + y0 * y0
    w_printed = (h_printed - (x0 * vy0 - y0 * vx0)) / r0
    bad = run(replace(cfg, omega_z0=w_printed), t, s)
    assert np.abs(bad.rate - prof.omega(bad.t)).min() > 0.1 * prof.peak


@pytest.mark.parametrize("ic", sorted(INITIAL))
@pytest.mark.parametrize(
    ("q", "prof", "kink"),
    [
        (100.0, Profile(c=0.005 * WN, amp=0.045 * WN, nu=WN / 150), False),
        (1e4, SINE_STEPS, True),
    ],
    ids=["Q100-smooth-sine", "Q1e4-sine-steps"],
)
def test_rate_damped_dop853(ic: str, q: float, prof: Profile, kink: bool) -> None:
    """Track h through the damping torque −εH by quadrature (no Ωz needed).

    DOP853 integrates the *smooth* sine, for which the kink correction (built for an Ωz
    linear between samples) is switched off at heavy damping, as documented.
    """
    eps = WN / q
    params = ResonatorParams.isotropic(omega_n=WN, eps=eps)
    t = grid(60.0)
    s = dop853(t, INITIAL[ic], prof, params=params)
    m = 16
    cfg = FreeEstimatorConfig(
        params=params, dt=DT, decimation=m, omega_z0=float(prof.omega(0.0)), kink_correction=kink
    )
    e = run(cfg, t, s)
    near = near_kinks(e, prof, m)
    err = np.abs(e.rate - prof.omega(e.t)) / prof.peak
    assert err[~near].max() <= 1e-6
    assert np.abs(e.angle - prof.phi(e.t))[~near].max() <= 1e-6
    # Holding h constant instead (ignoring the damping torque) is far off: the test can fail.
    cfg0 = FreeEstimatorConfig(
        params=ResonatorParams.isotropic(omega_n=WN),
        dt=DT,
        decimation=m,
        omega_z0=float(prof.omega(0.0)),
    )
    e0 = run(cfg0, t, s)
    assert np.nanmax(np.abs(e0.rate - prof.omega(e0.t))[~near]) / prof.peak > 1e-4


@pytest.mark.parametrize("ic", sorted(INITIAL))
@pytest.mark.parametrize(("q", "bound"), [(100.0, 2e-6), (300.0, 1e-7)])
def test_kink_correction_at_rate_steps(ic: str, q: float, bound: float) -> None:
    """With damping, rate steps kink −εH; the exact piecewise-linear step removes the offset.

    Data from the propagator, whose Ωz is exactly linear between samples.
    """
    import vibrogyro_ros.core.propagator as prop_mod

    params = ResonatorParams.isotropic(omega_n=WN, eps=WN / q)
    prof, t = SINE_STEPS, grid(60.0)
    w = prof.omega(t)
    blk = prop_mod.simulate(params, t=t, omega_z=w, state0=INITIAL[ic])
    errs = []
    for kink in (True, False):
        cfg = FreeEstimatorConfig(
            params=params, dt=DT, decimation=16, omega_z0=float(w[0]), kink_correction=kink
        )
        e = run(cfg, t, blk.state)
        idx = np.rint(e.t / DT).astype(int)
        near = near_kinks(e, prof, 16)
        errs.append(np.abs(e.rate - blk.omega_z[idx])[~near].max() / prof.peak)
    assert errs[0] <= bound
    assert errs[1] > 5 * errs[0]


def test_rate_anisotropic_and_forced_dop853() -> None:
    """Elastic torque of an anisotropic suspension and a known drive torque enter dh/dt."""
    params = ResonatorParams(
        k_xx=WN**2 * 1.01,
        k_yy=WN**2 * 0.99,
        k_xy=0.005 * WN**2,
        c_xx=0.004,
        c_yy=0.002,
        c_xy=0.0005,
    )
    prof = Profile(c=0.01 * WN, amp=0.03 * WN, nu=WN / 120)

    def force(tt: float) -> tuple[float, float]:
        return 0.3 * math.sin(1.1 * WN * tt), 0.2 * math.cos(0.7 * WN * tt + 0.4)

    t = grid(40.0)
    s = dop853(t, INITIAL["ellipse"], prof, params=params, force=force)
    f = np.array([force(tt) for tt in t])
    m = 32
    cfg = FreeEstimatorConfig(params=params, dt=DT, decimation=m, omega_z0=float(prof.omega(0.0)))
    e = run(cfg, t, s, force=f)
    err = np.abs(e.rate - prof.omega(e.t)) / prof.peak
    assert err.max() <= 1e-6
    assert np.all(e.flags & Flag.IMPERFECT)
    assert cfg.lock_in_rate > 0.0 and cfg.drift_rate_bound > 0.0
    # Without the force the momentum bookkeeping is wrong and so is the rate.
    e_nf = run(cfg, t, s)
    assert np.abs(e_nf.rate - prof.omega(e_nf.t)).max() / prof.peak > 1e-3


# --- angle, eq. (8) ---------------------------------------------------------------------------


@pytest.mark.parametrize("average", [False, True])
@pytest.mark.parametrize("ic", sorted(INITIAL))
def test_angle_ten_turns_undamped(ic: str, average: bool) -> None:
    prof = Profile(c=0.045 * WN, amp=0.005 * WN, nu=WN / 100)
    t = grid(230.0)
    assert prof.phi(t[-1]) > 10 * 2 * math.pi + 0.1
    s = exact_undamped(t, INITIAL[ic], prof)
    cfg = FreeEstimatorConfig(
        params=ResonatorParams.isotropic(omega_n=WN),
        dt=DT,
        decimation=16,
        omega_z0=float(prof.omega(0.0)),
        phi0=0.0,
        angle_average=average,
    )
    e = run(cfg, t, s)
    assert np.abs(e.angle - prof.phi(e.t)).max() <= 1e-6
    assert np.all(e.angle_var < 1e-14)


def test_case_frame_velocities_would_fail() -> None:
    """Eq. (8) with case-frame velocities errs by O(Ωz/ωn) (digest §3)."""
    prof = Profile(c=0.04 * WN, amp=0.0, nu=1.0)
    t = grid(20.0)
    s = exact_undamped(t, INITIAL["ellipse"], prof)
    x, y, vx, vy = s.T
    th = 0.5 * np.unwrap(
        np.arctan2(2 * (WN**2 * x * y + vx * vy), WN**2 * (x * x - y * y) + vx**2 - vy**2)
    )
    naive = -(th - th[0])
    assert np.abs(naive - prof.phi(t)).max() > 1e-3
    cfg = FreeEstimatorConfig(
        params=ResonatorParams.isotropic(omega_n=WN),
        dt=DT,
        decimation=16,
        omega_z0=float(prof.omega(0.0)),
    )
    e = run(cfg, t, s)
    assert np.abs(e.angle - prof.phi(e.t)).max() <= 1e-9


def test_near_circular_is_flagged() -> None:
    prof = Profile(c=0.02 * WN, amp=0.01 * WN, nu=WN / 50)
    t = grid(10.0)
    s = exact_undamped(t, (1.0, 0.0, 0.0, WN - 0.02 * WN), prof)  # inertial circle
    cfg = FreeEstimatorConfig(
        params=ResonatorParams.isotropic(omega_n=WN),
        dt=DT,
        decimation=16,
        omega_z0=float(prof.omega(0.0)),
    )
    e = run(cfg, t, s)
    assert np.all(e.flags & Flag.NEAR_CIRCULAR)
    # The rate is unaffected by the pattern shape.
    assert np.abs(e.rate - prof.omega(e.t)).max() <= 1e-6 * prof.peak
    e2 = run(cfg, t, exact_undamped(t, INITIAL["line"], prof))
    assert not np.any(e2.flags & Flag.NEAR_CIRCULAR)


def test_lock_in_flag() -> None:
    params = ResonatorParams(k_xx=WN**2 * 1.02, k_yy=WN**2)
    cfg = FreeEstimatorConfig(params=params, dt=DT, decimation=16)
    assert cfg.lock_in_rate == pytest.approx(0.5 * WN * (math.sqrt(1.02) - 1.0))
    t = grid(5.0)
    s = dop853(t, INITIAL["line"], Profile(c=0.0, amp=0.0, nu=1.0), params=params)
    e = run(cfg, t, s)
    assert np.all(e.flags & Flag.LOCK_IN) and np.all(e.flags & Flag.IMPERFECT)


def test_lock_in_flag_is_clear_above_the_lock_in_rate() -> None:
    # The same 2 % split, Ωz = 3 Δω/2 sin(2πt/20) over two of its periods: the flag marks
    # the outputs whose |rate| is below Δω/2 and no others (15 of the 79 outputs), while
    # IMPERFECT stays on all. The rate output follows Ωz to 2e-6 rad/s (5e-5 of Δω/2) here,
    # so the flag agrees with the true |Ωz| too outside a ±20 % margin around the threshold.
    params = ResonatorParams(k_xx=WN**2 * 1.02, k_yy=WN**2)
    cfg = FreeEstimatorConfig(params=params, dt=DT, decimation=16)
    lock = cfg.lock_in_rate
    prof = Profile(c=0.0, amp=3.0 * lock, nu=WN / 20.0)
    t = grid(40.0)
    e = run(cfg, t, dop853(t, INITIAL["line"], prof, params=params))
    flagged = (e.flags & Flag.LOCK_IN) != 0
    below = np.abs(e.rate) < lock
    assert 5 <= int(np.sum(below)) <= len(e) - 40
    assert np.array_equal(flagged, below)
    true = np.abs(prof.omega(e.t))
    assert np.all(flagged[true < 0.8 * lock]) and not np.any(flagged[true > 1.2 * lock])
    assert np.all(e.flags & Flag.IMPERFECT)


def test_mass_at_rest_is_ill_conditioned() -> None:
    t = grid(3.0)
    cfg = FreeEstimatorConfig(params=ResonatorParams.isotropic(omega_n=WN), dt=DT, decimation=16)
    e = run(cfg, t, np.zeros((t.size, 4)))
    assert len(e) > 0
    assert np.all(np.isnan(e.rate)) and np.all(e.flags & Flag.ILL_CONDITIONED)


# --- the propagator as data source ----------------------------------------------------------


def test_propagator_stream() -> None:
    import vibrogyro_ros.core.propagator as prop_mod

    params = ResonatorParams.isotropic(omega_n=WN, eps=WN / 1000)
    prof = SINE_STEPS
    t = grid(60.0)
    w = prof.omega(t)
    prop = prop_mod.Propagator(params, dt=DT, state0=INITIAL["h0"], omega_z0=float(w[0]))
    m = 16
    est = FreeOscillationEstimator(
        FreeEstimatorConfig(params=params, dt=DT, decimation=m, omega_z0=float(w[0]))
    )
    first = est.update(t[:1], np.array([INITIAL["h0"]]), np.zeros((1, 2)))
    parts, w_true, phi_true = [first], [w[:1]], [np.zeros(1)]
    for lo in range(1, t.size, 397):
        blk = prop.step(w[lo : lo + 397])
        parts.append(est.update(blk.t, blk.state, blk.force))
        w_true.append(blk.omega_z)
        phi_true.append(blk.phi)
    e = Estimates.concat(parts)
    # Truth for propagator data: its piecewise-linear Ωz and the φ it integrated.
    idx = np.rint(e.t / DT).astype(int)
    w_s, phi_s = np.concatenate(w_true)[idx], np.concatenate(phi_true)[idx]
    near = near_kinks(e, prof, m)
    ref = dop853(t, INITIAL["h0"], prof, params=params)
    e_ref = run(est.config, t, ref)
    np.testing.assert_allclose(e.rate, e_ref.rate, rtol=0, atol=1e-7 * prof.peak)
    err = np.abs(e.rate - w_s) / prof.peak
    assert err[~near].max() <= 1e-6
    # Angle: exact until the first step. With damping a sudden step ΔΩ moves the pattern
    # itself (non-adiabatic change of σ² = ωd² − iεΩz): by up to ~ εΔΩ/ωn² (physics, the
    # DOP853 data show the same), so the bound after the steps is that.
    aerr = np.abs(e.angle - phi_s)
    assert aerr[e.t < 19.5].max() <= 1e-6
    jump = params.c_xx * sum(abs(dw) for _, dw in prof.steps) / WN**2
    assert 1e-6 < aerr[~near].max() <= jump
    # Same physics in the DOP853 run (whose truth is the smooth sine, not its interpolant).
    np.testing.assert_allclose(e.angle - phi_s, e_ref.angle - prof.phi(e.t), rtol=0, atol=1e-7)


# --- properties -------------------------------------------------------------------------------


def _stream(
    cfg: FreeEstimatorConfig, t: np.ndarray, s: np.ndarray, f: np.ndarray, cuts: list[int]
) -> Estimates:
    est = FreeOscillationEstimator(cfg)
    edges = [0, *sorted(set(cuts)), t.size]
    return Estimates.concat(
        [est.update(t[a:b], s[a:b], f[a:b]) for a, b in itertools.pairwise(edges)]
    )


_T_PROP = grid(12.0)
_PROF_PROP = Profile(c=0.01 * WN, amp=0.03 * WN, nu=WN / 40, steps=((6.0, 0.01 * WN),))


@settings(max_examples=50, deadline=None, derandomize=True)
@given(
    cuts=st.lists(st.integers(min_value=1, max_value=_T_PROP.size - 1), max_size=8),
    m=st.integers(min_value=16, max_value=64),
    deg=st.integers(min_value=0, max_value=3),
    eps=st.sampled_from([0.0, 0.05]),
    start=st.sampled_from([1, 7, 100]),
    options=st.sampled_from(["paper", "angle_average", "rate_fusion"]),
)
def test_block_split_invariance(
    cuts: list[int], m: int, deg: int, eps: float, start: int, options: str
) -> None:
    params = ResonatorParams.isotropic(omega_n=WN, eps=eps)
    s = exact_undamped(_T_PROP, INITIAL["h0"], _PROF_PROP)  # any data will do here
    f = 0.1 * np.stack([np.sin(_T_PROP), np.cos(2 * _T_PROP)], axis=1)
    cfg = FreeEstimatorConfig(
        params=params,
        dt=DT,
        decimation=m,
        poly_degree=deg,
        start_window=start,
        angle_average=options != "paper",
        rate_fusion=options == "rate_fusion",
    )
    whole = _stream(cfg, _T_PROP, s, f, [])
    split = _stream(cfg, _T_PROP, s, f, cuts)
    for name in ("t", "rate", "angle", "rate_var", "angle_var", "flags"):
        np.testing.assert_array_equal(getattr(split, name), getattr(whole, name), err_msg=name)
    # reset() starts over and reproduces the stream.
    est = FreeOscillationEstimator(cfg)
    est.update(_T_PROP[:50], s[:50], f[:50])
    est.reset()
    again = est.update(_T_PROP, s, f)
    np.testing.assert_array_equal(again.rate, whole.rate)


@settings(max_examples=20, deadline=None, derandomize=True)
@given(
    state0=st.tuples(st.floats(-1, 1), st.floats(-1, 1), st.floats(-6, 6), st.floats(-6, 6)),
    rate=st.tuples(st.floats(-0.04 * WN, 0.04 * WN), st.floats(0, 0.01 * WN)),
)
def test_mirror_symmetry(
    state0: tuple[float, float, float, float], rate: tuple[float, float]
) -> None:
    """Ωz → −Ωz with y → −y: the estimates change sign; and they are accurate."""
    x0, y0, vx0, vy0 = state0
    c, amp = rate
    assume(x0 * x0 + y0 * y0 + (vx0 * vx0 + vy0 * vy0) / WN**2 > 0.05)
    prof = Profile(c=c, amp=amp, nu=WN / 60)
    t = grid(8.0)
    s = exact_undamped(t, (x0, y0, vx0, vy0), prof)
    mirror = s * np.array([1.0, -1.0, 1.0, -1.0])
    w0 = float(prof.omega(0.0))
    params = ResonatorParams.isotropic(omega_n=WN)
    e = run(FreeEstimatorConfig(params=params, dt=DT, decimation=16, omega_z0=w0), t, s)
    em = run(FreeEstimatorConfig(params=params, dt=DT, decimation=16, omega_z0=-w0), t, mirror)
    np.testing.assert_allclose(em.rate, -e.rate, rtol=0, atol=1e-12)
    np.testing.assert_allclose(em.angle, -e.angle, rtol=0, atol=1e-12)
    ok = (e.flags & Flag.NEAR_CIRCULAR) == 0
    assert np.abs(e.rate - prof.omega(e.t)).max() <= 1e-6 * 0.05 * WN
    assert np.abs(e.angle - prof.phi(e.t))[ok].max(initial=0.0) <= 1e-6


# --- bad input and configuration --------------------------------------------------------------


def _cfg() -> FreeEstimatorConfig:
    return FreeEstimatorConfig(params=ResonatorParams.isotropic(omega_n=WN), dt=DT, decimation=16)


def test_bad_samples() -> None:
    t = grid(2.0)
    s = exact_undamped(t, INITIAL["line"], SINE_STEPS)
    est = FreeOscillationEstimator(_cfg())
    bad = s.copy()
    bad[7, 2] = np.nan
    with pytest.raises(ValueError, match=r"^state"):
        est.update(t, bad)
    with pytest.raises(ValueError, match=r"^state"):
        est.update(t, s[:, :3])
    with pytest.raises(ValueError, match=r"^force"):
        est.update(t, s, np.full((t.size, 2), np.inf))
    # finite but absurd: eq. (22)'s r⁴ weights overflowed into NaN rates at 1e80
    absurd = r"^state: \|values\| must be <= 1e\+30, got 6\.28\d*e\+80"
    with pytest.raises(ValueError, match=absurd):
        est.update(t, s * 1e80)
    with pytest.raises(ValueError, match=r"^force: \|values\| must be <= 1e\+30"):
        est.update(t, s, np.full((t.size, 2), 1e31))
    with pytest.raises(ValueError, match=r"^t"):
        est.update(t * 1.01, s)
    with pytest.raises(ValueError, match=r"^t"):
        est.update(np.where(np.arange(t.size) == 3, np.nan, t), s)
    # times so large that float64 cannot resolve dt there: frozen or reversed stamps would
    # pass the grid's ulp-scaled tolerance
    with pytest.raises(ValueError, match=r"^t: times of .* cannot resolve"):
        FreeOscillationEstimator(_cfg()).update(np.full(t.size, 1e14), s)
    est.update(t[:10], s[:10])
    with pytest.raises(ValueError, match=r"^t"):  # a gap in the stream
        est.update(t[11:], s[11:])


@pytest.mark.parametrize(
    ("kw", "field_name"),
    [
        ({"dt": 0.2}, "dt"),
        ({"dt": float("nan")}, "dt"),
        ({"decimation": 8}, "decimation"),
        ({"decimation": 16.0}, "decimation"),
        ({"decimation": 10**12}, "decimation"),  # (a MemoryError once the estimator was built)
        ({"poly_degree": 5}, "poly_degree"),
        ({"poly_degree": -1}, "poly_degree"),
        ({"omega_z0": WN}, "omega_z0"),
        ({"omega_z0": float("inf")}, "omega_z0"),
        ({"phi0": float("nan")}, "phi0"),
        ({"min_ellipticity": 1.0}, "min_ellipticity"),
        ({"start_window": 0}, "start_window"),
        ({"angle_average": 1}, "angle_average"),
        ({"rate_fusion": True}, "rate_fusion"),  # without angle_average
        ({"rate_fusion": 1, "angle_average": True}, "rate_fusion"),
        (
            {
                "rate_fusion": True,
                "angle_average": True,
                "params": ResonatorParams(k_xx=WN**2 * 1.01, k_yy=WN**2),
            },
            "rate_fusion",
        ),
        ({"params": "not params"}, "params"),
        ({"params": ResonatorParams(k_xx=WN**2, k_yy=WN**2, accel_x=1.0)}, "params"),
    ],
)
def test_bad_config(kw: dict[str, object], field_name: str) -> None:
    base: dict[str, object] = {
        "params": ResonatorParams.isotropic(omega_n=WN),
        "dt": DT,
        "decimation": 16,
    }
    base.update(kw)
    with pytest.raises(ValueError, match=rf"^{field_name}"):
        FreeEstimatorConfig(**base)  # type: ignore[arg-type]


# --- measurement noise: calibrated variances, start window ------------------------------------


@pytest.mark.parametrize("ic", ["line", "ellipse"])
def test_noise_variances_and_start_window(ic: str) -> None:
    """Variances match the actual scatter; averaging h0, θ0 removes the start bias.

    Ten seeds. With the start averaged over 320 samples, the reported rate variance matches
    the scatter (measured 0.88-1.11 per seed, mean 1.00), and so does the angle variance
    (0.88-1.09). From a single start sample, h0's error biases every later rate
    by δh0/r² (and the angle likewise): a bias the reported variances do not hold, measured
    18-19× the averaged start's (√320 ≈ 18).
    """
    prof = Profile(c=0.01 * WN, amp=0.0, nu=1.0)  # base turning steadily from the start
    t = grid(200.0)
    sigma = 1e-4
    params = ResonatorParams.isotropic(omega_n=WN)
    w0 = float(prof.omega(0.0))
    rate_ratio, angle_ratio, bias = [], [], []
    for seed in range(10):
        rng = np.random.default_rng(seed)
        s = exact_undamped(t, INITIAL[ic], prof)
        s = s + sigma * rng.standard_normal(s.shape) * np.array([1.0, 1.0, WN, WN])
        cfg = FreeEstimatorConfig(params=params, dt=DT, decimation=16, omega_z0=w0)
        row = []
        for e in (run(cfg, t, s), run(replace(cfg, start_window=320), t, s)):
            er, ea = e.rate - prof.omega(e.t), e.angle - prof.phi(e.t)
            row += [float(np.mean(er)), float(np.mean(ea))]
        rate_ratio.append(float(np.var(er) / np.mean(e.rate_var)))
        angle_ratio.append(float(np.var(ea) / np.mean(e.angle_var)))
        bias.append(row)
    assert all(0.75 < r < 1.3 for r in rate_ratio), rate_ratio
    assert abs(float(np.mean(rate_ratio)) - 1.0) < 0.07, rate_ratio
    # (the angle's noise read about the integral's polynomial, averaged over the intervals)
    assert all(0.75 < r < 1.3 for r in angle_ratio), angle_ratio
    assert abs(float(np.mean(angle_ratio)) - 1.0) < 0.1, angle_ratio
    rms = np.sqrt(np.mean(np.square(bias), axis=0))  # rate one, angle one, rate avg, angle avg
    assert rms[2] < rms[0] / 5.0 and rms[3] < rms[1] / 5.0, rms
