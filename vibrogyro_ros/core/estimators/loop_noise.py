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

#: Doublings of the Lyapunov series before the loop counts as unstable (F^(2^k) → 0 for
#: any spectral radius below 1 - 1e-16).
_DOUBLINGS = 64

# Every number here is computed in plain float arithmetic, in a fixed order: a replay must
# give the recorded covariances bit for bit on any machine, and LAPACK/BLAS results depend
# on the OpenBLAS kernel the environment selects.
Matrix = list[list[float]]


def _phi(n: int, u: float) -> float:
    """``φ_n(u) = Σ_k (−u)^k/(k+n)!``: φ_1 = (1 − e^{−u})/u, φ_n = (1/(n−1)! − φ_{n−1})/u."""
    if abs(u) < 0.5:
        term, total = 1.0 / math.factorial(n), 0.0
        for k in range(28):  # 0.5^28/28! is far below rounding
            total += term
            term *= -u / (k + n + 1)
        return total
    value = math.exp(-u)
    for m in range(1, n + 1):
        value = (1.0 / math.factorial(m - 1) - value) / u
    return value


def _mul(a: Matrix, b: Matrix) -> Matrix:
    return [[sum(a[i][k] * b[k][j] for k in range(len(b))) for j in range(len(b[0]))]
            for i in range(len(a))]  # fmt: skip


def _t(a: Matrix) -> Matrix:
    return [list(row) for row in zip(*a, strict=True)]


def _lyapunov(f: Matrix, q: Matrix) -> Matrix | None:
    """``P = F P Fᵀ + Q`` by Smith's doubling; None when F is not stable."""
    p, fk = [row[:] for row in q], [row[:] for row in f]
    for _ in range(_DOUBLINGS):
        step = _mul(_mul(fk, p), _t(fk))
        p = [[p[i][j] + step[i][j] for j in range(len(p))] for i in range(len(p))]
        fk = _mul(fk, fk)
        if max(abs(v) for row in fk for v in row) < 1e-300:
            return p
    return None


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
    u = c * T
    a = math.exp(-u)
    beta = T * _phi(1, u)  # ∫₀ᵀ e^{−cτ} dτ
    gamma = _phi(1, u)  # its mean over the interval, and X̄'s weight on X_{k−1}
    delta = T * _phi(2, u)  # (1/T) ∫₀ᵀ (1 − e^{−cτ})/c dτ
    # (w, w̄) for a white force of unit two-sided density: w = ∫ e^{−c(T−s)} d(s) ds,
    # w̄ = (1/T) ∫ (1 − e^{−c(T−s)})/c d(s) ds; their covariance, in closed form
    q01 = T * (2.0 * _phi(2, 2.0 * u) - _phi(2, u))
    q = [[T * _phi(1, 2.0 * u), q01], [q01, 2.0 * T * (2.0 * _phi(3, 2.0 * u) - _phi(3, u))]]
    kp = 2.0 * bandwidth - c
    ki = bandwidth * bandwidth
    # state after update k: (X_k, u_{k+1}, I_k)
    xbar = [gamma, delta, 0.0]
    f2 = [-ki * T * xbar[0], -ki * T * xbar[1], 1.0]
    f = [[a, beta, 0.0], [-kp * xbar[j] + f2[j] for j in range(3)], f2]
    g = [[1.0, 0.0], [0.0, -kp - ki * T], [0.0, -ki * T]]
    p = _lyapunov(f, _mul(_mul(g, q), _t(g)))
    # the pick-off error m_k (unit variance) enters as w̄_k does, in e = −(X̄ + m) only
    gm = [[row[1]] for row in g]
    pm = _lyapunov(f, _mul(gm, _t(gm)))
    if p is None or pm is None:
        raise ValueError(
            f"bandwidth: the discrete rebalance loop is unstable at ω_L T = {bandwidth * T:.3g}"
        )
    # the angle's part that does not walk, from the state before the update and m_k:
    # X_k − c1 (X̄_k + m_k) − (X_k − X_{k−1})/2 − (ε T/4) X̄_k, c1 = (ε/2) kp/ki
    c1 = c * kp / ki
    k2 = c1 + 0.5 * c * T
    h = [[0.5 * a + 0.5 - k2 * gamma, 0.5 * beta - k2 * delta, 0.0]]
    angle = _mul(_mul(h, pm), _t(h))[0][0] + c1 * c1
    # (the noise's density is A² N²: the rate −u/A has N² times this per unit)
    return p[1][1] * T, pm[1][1] * T * T, angle
