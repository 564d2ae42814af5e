"""The structural error sources: whole-angle imperfections (digest §7), against closed forms.

Through the general path and the free estimator, against the averaged whole-angle equations
integrated by scipy and the exact eigenfrequencies of the rotating anisotropic oscillator for
the lock-in.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from vibrogyro_ros.core.estimators import FreeEstimatorConfig, FreeOscillationEstimator
from vibrogyro_ros.core.params import ResonatorParams
from vibrogyro_ros.core.propagator import Propagator

WN = 2.0 * math.pi


def _pattern_run(
    p: ResonatorParams, *, theta0: float, rate: float, periods: int, still: int = 4
) -> tuple[np.ndarray, np.ndarray]:
    """Free line oscillation at θ0 through the general path and the free estimator."""
    spp = 32
    dt = 2.0 * math.pi / p.omega_max / spp
    s0 = (math.cos(theta0), math.sin(theta0), 0.0, 0.0)
    w = np.full(periods * spp, rate)
    w[: still * spp] = 0.0
    prop = Propagator(p, dt=dt, state0=s0, omega_z0=0.0)
    assert prop.path == "general"
    # Still, the one ramp sample, then constant Ωz: the exact constant-matrix steps.
    cut = still * spp
    blks = [prop.step(w[:cut]), prop.step(w[cut : cut + 1]), prop.step(w[cut + 1 :])]
    t = np.concatenate([[0.0]] + [b.t for b in blks])
    st = np.vstack([np.asarray(s0)[None, :]] + [b.state for b in blks])
    cfg = FreeEstimatorConfig(params=p, dt=dt, decimation=spp, poly_degree=2)
    est = FreeOscillationEstimator(cfg).update(t, st)
    # The estimator's angle is φ0 − (θ − θ0): the pattern angle in the case frame is θ0 − φ̂.
    return est.t, theta0 - est.angle


@pytest.mark.parametrize(("c_xy", "rate"), [(0.0, 0.0), (0.004, 0.0), (0.0, 0.003), (0.004, 0.003)])
def test_damping_anisotropy_drift(c_xy: float, rate: float) -> None:
    # θ̇ = −Ωz + ¼ (ε_x − ε_y) sin 2(θ − θ_τ), principal damping difference and axis of
    # the damping matrix; at Ωz = 0 the closed form tan θ = tan θ0 e^{(ε_x − ε_y) t / 2}.
    p = ResonatorParams(k_xx=WN * WN, k_yy=WN * WN, c_xx=0.015, c_yy=0.005, c_xy=c_xy)
    d_eps = math.hypot(p.c_xx - p.c_yy, 2.0 * p.c_xy)
    theta_tau = 0.5 * math.atan2(2.0 * p.c_xy, p.c_xx - p.c_yy)
    t, theta = _pattern_run(p, theta0=math.pi / 8, rate=rate, periods=600)

    def rhs(tt: float, th: np.ndarray) -> list[float]:
        w = rate if tt >= 4.0 else 0.0
        return [-w + 0.25 * d_eps * math.sin(2.0 * (th[0] - theta_tau))]

    sol = solve_ivp(rhs, (0.0, float(t[-1])), [math.pi / 8], t_eval=t, rtol=1e-11, atol=1e-12,
                    max_step=0.25)  # fmt: skip
    assert abs(float(sol.y[0][-1]) - math.pi / 8) > 0.9  # the drift is large
    assert np.max(np.abs(theta - sol.y[0])) < 1e-3
    if c_xy == 0.0 and rate == 0.0:
        closed = np.arctan(math.tan(math.pi / 8) * np.exp(0.5 * d_eps * t))
        assert np.max(np.abs(theta - closed)) < 1e-5


def _precession(p: ResonatorParams, rate: float) -> float:
    """Exact mean pattern rate (λ₂ − λ₁)/2 from the eigenfrequencies of the rotating system.

    det[(k_xx − Ω² − λ²)(k_yy − Ω² − λ²) − 4Ω²λ²] = 0, a quadratic in λ².
    """
    b = p.k_xx + p.k_yy + 2.0 * rate * rate
    c = (p.k_xx - rate * rate) * (p.k_yy - rate * rate)
    disc = math.sqrt(b * b - 4.0 * c)
    return 0.5 * (math.sqrt(0.5 * (b + disc)) - math.sqrt(0.5 * (b - disc)))


@pytest.mark.parametrize("frac", [0.25, 0.5, 0.75])
def test_frequency_split_locks_the_pattern_below_half_the_split(frac: float) -> None:
    # A line started on a stiffness axis, |Ωz| < Δω/2: the pattern stays within ±π/4 of the
    # axis while the base turns through many radians (the angle output does not follow).
    p = ResonatorParams(k_xx=WN * WN + 0.1, k_yy=WN * WN - 0.1)
    half_split = 0.5 * (p.omega_max - p.omega_min)
    rate = frac * half_split
    t, theta = _pattern_run(p, theta0=0.0, rate=rate, periods=3000)
    assert rate * float(t[-1]) > 5.0
    assert float(np.max(np.abs(theta))) < math.pi / 4


@pytest.mark.parametrize("frac", [1.5, 6.0, 25.0])
def test_frequency_split_precession_rate_above_lock_in(frac: float) -> None:
    # Above Δω/2 the pattern turns at −sqrt(Ωz² + (Δω/2)²) on average (exactly (λ₂ − λ₁)/2),
    # i.e. faster than −Ωz by ≈ Δω²/(8 Ωz) far above the lock-in.
    p = ResonatorParams(k_xx=WN * WN + 0.1, k_yy=WN * WN - 0.1)
    half_split = 0.5 * (p.omega_max - p.omega_min)
    rate = frac * half_split
    t, theta = _pattern_run(p, theta0=0.0, rate=rate, periods=3000)
    s = _precession(p, rate)
    # Mean rate over whole cycles of the non-uniform precession (period π/s of θ).
    sel = t > 8.0
    tt, th = t[sel], theta[sel]
    cycles = math.floor((tt[-1] - tt[0]) * s / math.pi)
    k_end = int(np.searchsorted(tt, tt[0] + cycles * math.pi / s))
    mean_rate = (th[k_end] - th[0]) / (tt[k_end] - tt[0])
    assert mean_rate == pytest.approx(-s, rel=1e-4)  # measured 2e-6 to 3.5e-5
    # The split's own effect, the excess over −Ωz (8e-4 of it at 25× the lock-in rate):
    # simulated to 0.3 % (measured 0.9997, 0.9994, 0.9975).
    assert (-mean_rate - rate) / (s - rate) == pytest.approx(1.0, abs=0.01)
    # (the reference against the closed forms, sqrt(Ωz² + (Δω/2)²) and Δω²/(8Ωz))
    assert s == pytest.approx(math.hypot(rate, half_split), rel=1e-3)
    if frac >= 6.0:
        err = s - rate
        assert err == pytest.approx((2 * half_split) ** 2 / (8 * rate), rel=0.05)
