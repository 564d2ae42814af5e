"""Force-to-rebalance: scale factor, bandwidth, linear range and the bias of k_xy.

The propagation is checked against the DOP853 re-integration of the same closed loop; the
rate targets compare the loop's rate with the true Ωz, and the open-loop figures beside
them come from the open-loop forced mode (the project's forced estimator on an
open-loop simulation) or from the closed form (4).
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from _closed_loop_reference import reference_closed_loop
from _devices import AMPLITUDE, DT, OMEGA_N, PERIOD, config, isotropic

from vibrogyro_ros.core.control import run_closed_loop

Q = 1e3
EPS = OMEGA_N / Q
#: An anisotropic suspension: 0.1 % stiffness split (h) and k_xy = 1e-4 ωn².
ANISO = {"k_xx": OMEGA_N**2 * 1.001, "k_yy": OMEGA_N**2 * 0.999, "k_xy": 1e-4 * OMEGA_N**2}


def test_ftr_scale_factor_within_1e_5_and_the_propagation_matches_dop853() -> None:
    p = isotropic(Q, **ANISO)
    cfg = config("ftr", Q)
    wz = 10.0
    run = run_closed_loop(p, cfg, dt=DT, n_updates=600, omega_z=wz)
    ref, rows = reference_closed_loop(p, cfg, dt=DT, n_updates=120, omega_z=wz)
    n = ref.shape[0]
    assert np.max(np.abs(run.state[:n, :2] - ref[:, :2])) <= 1e-8 * AMPLITUDE
    assert np.max(np.abs(run.state[:n, 2:] - ref[:, 2:])) <= 1e-8 * AMPLITUDE * OMEGA_N
    assert np.max(np.abs(run.loop["rate"][:120] - rows[:, 10])) <= 1e-6 * wz
    sf = np.abs(run.loop["rate"][400:] / wz - 1.0)
    assert np.max(sf) <= 1e-5
    # the quadrature loop measured k_xy
    assert run.loop["k_xy"][-1] == pytest.approx(ANISO["k_xy"], rel=1e-6)
    # not a trivial pass: unsettled at the start
    assert np.max(np.abs(run.loop["rate"][:50] / wz - 1.0)) > 1e-2


def _gain_curve(rate_fn, phase_fn, t_update, est, t_from: float, f_of, amp: float):
    """|H| of the rate estimate against the true chirp, fitted over short windows."""
    sel = t_update > t_from
    tt, e = t_update[sel], est[sel]
    # the estimate of an interval is the force held over it: refers to its middle
    tm = tt - 0.5 * PERIOD
    edges = np.linspace(tt[0], tt[-1], 61)
    freqs, gains = [], []
    for a, b in itertools.pairwise(edges):
        m = (tt >= a) & (tt < b)
        ph = phase_fn(tm[m])
        basis = np.stack((np.sin(ph), np.cos(ph), np.ones_like(ph)), axis=1)
        c, *_ = np.linalg.lstsq(basis, e[m], rcond=None)
        freqs.append(f_of(0.5 * (a + b)))
        gains.append(math.hypot(c[0], c[1]) / amp)
    return np.asarray(freqs), np.asarray(gains)


def test_ftr_bandwidth_from_a_chirp_is_at_least_ten_times_the_open_loop_one() -> None:
    p = isotropic(Q)
    t_s, t_c, f0, f1, amp = 300 * PERIOD, 0.15, 20.0, 2500.0, 1.0
    k = math.log(f1 / f0) / t_c

    def phase(t):
        tt = np.clip(t - t_s, 0.0, None)
        return 2.0 * math.pi * f0 * (np.exp(k * tt) - 1.0) / k

    def rate(t):
        return np.where(t > t_s, amp * np.sin(phase(t)), 0.0)

    n_up = int(round((t_s + t_c) / PERIOD))
    run = run_closed_loop(p, config("ftr", Q), dt=DT, n_updates=n_up, omega_z=rate)
    freqs, gains = _gain_curve(
        rate, phase, run.t_update, run.loop["rate"], t_s + 0.005,
        lambda t: f0 * math.exp(k * (t - t_s)), amp,
    )  # fmt: skip
    # the low end passes the rate (the PI zero peaks the response by ~16 % near ω_L/4)
    assert abs(gains[0] - 1.0) < 0.05
    below = np.flatnonzero(gains < 1.0 / math.sqrt(2.0))
    assert below.size, "no -3 dB point below the chirp's top"
    bw_hz = freqs[below[0]]
    open_loop_hz = EPS / 2.0 / (2.0 * math.pi)
    assert bw_hz >= 10.0 * open_loop_hz
    assert freqs[-1] > bw_hz  # the chirp went beyond it


def test_ftr_stays_linear_to_ten_times_the_open_loop_range() -> None:
    """At Q = 1e5 the open-loop range √(εωn) is 199 rad/s; the loop holds 10× that.

    The rate is ramped in after lock (over 200 periods), as a device meets it. (At Q = 1e3,
    10 √(εωn) is 0.32 ωn, ΩzT = 2 rad: it needs two updates a period, test_linear_range.py.)
    """
    q = 1e5
    p = isotropic(q)
    top = 10.0 * math.sqrt(OMEGA_N / q * OMEGA_N)

    def rate(t):
        return top * np.clip((t - 300 * PERIOD) / (200 * PERIOD), 0.0, 1.0)

    run = run_closed_loop(p, config("ftr", q), dt=DT, n_updates=1100, omega_z=rate)
    assert run.loop["saturated"][300:].max() == 0.0
    assert np.max(np.abs(run.loop["rate"][-100:] / top - 1.0)) <= 1e-5


def _open_loop_bias(k_xy: float) -> float:
    """Rate read by the open-loop forced mode (5) from the quadrature of ``k_xy`` alone.

    Driven at ωn on the matched suspension, the coupling alone gives, by (4) with the
    force −k_xy y on x, ``X/Y = −k_xy/(iεω)``: ρ = k_xy/(εω), read by (5) as
    Ωz = ερ/2 = k_xy/(2ω). (The project's forced estimator, which picks its branch by the
    phase, reads a pure quadrature as a far larger rate.)
    """
    return abs(k_xy) / (2.0 * OMEGA_N)


def test_ftr_bias_of_k_xy_is_1000_times_below_the_open_loop_one() -> None:
    p = isotropic(Q, k_xy=1e-4 * OMEGA_N**2)
    run = run_closed_loop(p, config("ftr", Q), dt=DT, n_updates=500, omega_z=0.0)
    bias_closed = float(np.max(np.abs(run.loop["rate"][400:])))
    bias_open = _open_loop_bias(p.k_xy)
    assert bias_open > 1.0  # rad/s
    assert bias_closed * 1000.0 <= bias_open
