"""The FTR rate's thermal noise through the rebalance loop: its variance per update.

The thermal force's in-phase part is white: alone it would make the rate a white noise of
two-sided density ``N²`` (rad²/s, ``N`` the thermal ARW), i.e. ``N²/T`` per interval. The
rebalance loop filters it. On the averaged x plant ``Ẋ = −(ε/2) X + u + Ωz A + d`` (``u`` the
rebalance force over ``2ω``, :mod:`~vibrogyro_ros.core.control.rebalance`) with the force
held over each interval, the interval's mean ``X̄_k`` measured at its end and the PI of
:func:`~vibrogyro_ros.core.control.gains.amplitude_gains` (``u_{k+1} = kp' e_k + I_k``,
``I_k = I_{k−1} + ki' T e_k``, ``e = −X̄``, ``kp' = 2ω_L − ε/2``, ``ki' = ω_L²``), one
interval is exactly

    X_k = a X_{k−1} + β u_k + w_k,   X̄_k = γ X_{k−1} + δ u_k + w̄_k

(``a = e^{−εT/2}``, ``β = ∫₀ᵀ e^{−ετ/2} dτ``, γ and δ their means over the interval) with
``(w_k, w̄_k)`` the noise's exact response over the interval. The rate estimate is
``−u_k/A``; its stationary variance is that of the discrete closed loop (a discrete
Lyapunov equation), ``g N²/T`` with :func:`ftr_rate_noise_gain` ``g``. The loop's DC gain is
1, so the long-run variance, what the angle walks at, stays ``N²``.

The pick-offs add their demodulated error ``m_k`` to the measured ``X̄_k`` (white from
interval to interval, variance ``σ_d²/T`` per quadrature, ``σ_d² = (n_x² + n_v²/ω²)/2`` of
the position and velocity densities): the loop holds the *measured* X at zero, so the force
that holds the true X at ``−m`` reads as rate, ``r s²/T²`` per update
(:func:`ftr_pickoff_gains`, ``s² = σ_d²/(T A²)``; the same Lyapunov equation, ``m`` entering
as ``w̄`` does, in the error only). Summed, the identity above gives the angle's error as
``X_k/A − (ε/2)(kp/ki)(X̄_k + m_k)/A`` at the update (the integrator holds the measured
``∫X̄``: the lag given back is the measured one) less half the last interval's rate error, a
stationary part ``a s²``, plus the walk ``(ε/2) T Σ m/A``: an ARW ``N_po = (ε/2) σ_d/A``.

Checked against the closed loop's own Monte Carlo (``vibrogyro bench consistency``): g =
0.198 (consumer_mems, ω_L T = 0.126) and 0.233 (paper_model, ω_L T = 0.58) against 0.197
and 0.225 measured from the rate's scatter (test/core/test_consistency.py).
"""

from __future__ import annotations

import functools
import math

import numpy as np
from scipy.linalg import solve_discrete_lyapunov

#: Gauss–Legendre nodes for the interval's noise integrals (smooth integrands: exact to
#: rounding for any ε T met in practice).
_NODES = 24


@functools.lru_cache(maxsize=64)
def ftr_rate_noise_gain(*, eps: float, bandwidth: float, interval: float) -> float:
    """``g``: the FTR rate's variance per update is ``g N²/T`` (see the module).

    ``eps`` the damping (1/s), ``bandwidth`` the loops' ω_L (rad/s), ``interval`` T (s).
    ValueError when the discrete loop is not stable (no stationary variance).
    """
    return _loop(eps, bandwidth, interval)[0]


@functools.lru_cache(maxsize=64)
def ftr_pickoff_gains(*, eps: float, bandwidth: float, interval: float) -> tuple[float, float]:
    """``(r, a)``: the FTR rate's and angle's variance from the pick-off noise (the module).

    With ``s² = σ_d²/(T A²)`` the variance of an interval's demodulated in-phase error over
    the amplitude, the rate has ``r s²/T²`` and the angle, besides its walk, ``a s²``.
    ValueError as :func:`ftr_rate_noise_gain`.
    """
    _, r, a = _loop(eps, bandwidth, interval)
    return r, a


def _loop(eps: float, bandwidth: float, interval: float) -> tuple[float, float, float]:
    """The thermal rate gain g, the pick-off rate and angle gains r, a (see the module)."""
    c = 0.5 * eps
    T = interval
    x, wq = np.polynomial.legendre.leggauss(_NODES)
    tau = 0.5 * T * (x + 1.0)
    wq = 0.5 * T * wq
    decay = np.exp(-c * tau)
    # (1 − e^{−cτ})/c, τ at c = 0
    phi = -np.expm1(-c * tau) / c if c > 0.0 else tau
    a = math.exp(-c * T)
    beta = -math.expm1(-c * T) / c if c > 0.0 else T
    gamma = float(wq @ decay) / T
    delta = float(wq @ phi) / T
    # (w, w̄) for a white force of unit two-sided density: w = ∫ e^{−c(T−s)} d(s) ds,
    # w̄ = (1/T) ∫ (1 − e^{−c(T−s)})/c d(s) ds
    q = np.array(
        [
            [float(wq @ (decay * decay)), float(wq @ (decay * phi)) / T],
            [float(wq @ (decay * phi)) / T, float(wq @ (phi * phi)) / T**2],
        ]
    )
    kp = 2.0 * bandwidth - c
    ki = bandwidth * bandwidth
    # state after update k: (X_k, u_{k+1}, I_k)
    xbar = np.array([gamma, delta, 0.0])
    f = np.zeros((3, 3))
    g = np.zeros((3, 2))
    f[0] = [a, beta, 0.0]
    g[0] = [1.0, 0.0]
    f[2] = np.array([0.0, 0.0, 1.0]) - ki * T * xbar
    g[2] = [0.0, -ki * T]
    f[1] = -kp * xbar + f[2]
    g[1] = [0.0, -kp] + g[2]
    if not np.max(np.abs(np.linalg.eigvals(f))) < 1.0:
        raise ValueError(
            f"bandwidth: the discrete rebalance loop is unstable at ω_L T = {bandwidth * T:.3g}"
        )
    p = solve_discrete_lyapunov(f, g @ q @ g.T)
    # the pick-off error m_k (unit variance) enters as w̄_k does, in e = −(X̄ + m) only
    gm = g[:, 1:2]
    pm = solve_discrete_lyapunov(f, gm @ gm.T)
    # the angle's part that does not walk, from the state before the update and m_k:
    # X_k − c1 (X̄_k + m_k) − (X_k − X_{k−1})/2 − (ε T/4) X̄_k, c1 = (ε/2) kp/ki
    c1 = c * kp / ki
    k2 = c1 + 0.5 * c * T
    h = np.array([0.5 * a + 0.5 - k2 * gamma, 0.5 * beta - k2 * delta, 0.0])
    angle = float(h @ pm @ h) + c1 * c1
    # (the noise's density is A² N²: the rate −u/A has N² times this per unit)
    return float(p[1, 1]) * T, float(pm[1, 1]) * T * T, angle
