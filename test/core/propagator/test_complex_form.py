"""The complex path against DOP853 and closed forms of the damped isotropic motion."""

from __future__ import annotations

import math

import numpy as np
import pytest
from _dop853_compare import SLOW_PROPERTY, SPP, compare, state_st
from hypothesis import given
from hypothesis import strategies as st

from vibrogyro_ros.core.params import ResonatorParams
from vibrogyro_ros.core.propagator import Propagator, simulate


@SLOW_PROPERTY
@given(
    state0=state_st,
    amp=st.floats(0.0, 0.05),
    log_q=st.floats(0.5, 4.0),
    seed=st.integers(0, 2**16),
)
def test_damped_isotropic_matches_dop853(state0, amp, log_q, seed):
    wn = 2 * math.pi
    p = ResonatorParams.isotropic(omega_n=wn, eps=wn / 10**log_q)
    assert Propagator(p, dt=1 / SPP).path == "complex"
    s0 = (state0[0], state0[1], state0[2] * wn, state0[3] * wn)
    assert compare(p, drive=None, state0=s0, periods=1000, amp=amp, seed=seed) < 1e-9


@pytest.mark.parametrize("q", [0.02, 0.5, 1.0])
def test_heavily_damped_isotropic_matches_dop853(q):
    # Q = 0.02 puts the Magnus exponent far from the series' expansion point (direct
    # cosh/sinh); Q = 0.5 is critical damping, where the two modes merge.
    wn = 2 * math.pi
    p = ResonatorParams.isotropic(omega_n=wn, eps=wn / q)
    s0 = (0.7, -0.2, 0.3 * wn, 0.5 * wn)
    assert compare(p, drive=None, state0=s0, periods=20, amp=0.05, seed=3) < 1e-9


def test_damped_momentum_obeys_dh_dt_equals_minus_eps_H():
    # Digest §7: h = H + Ωz r² obeys dh/dt = −ε H for isotropic damping.
    wn, eps = 2 * math.pi, 0.05
    p = ResonatorParams.isotropic(omega_n=wn, eps=eps)
    dt = 1 / 256
    t = np.arange(0, 20 * 256 + 1) * dt
    w = 0.2 * np.sin(0.7 * t)
    blk = simulate(p, t=t, omega_z=w, state0=(1.0, 0.0, 0.0, 1.0))
    x, y, vx, vy = blk.state.T
    big_h = x * vy - y * vx
    h = big_h + w * (x * x + y * y)
    from scipy.integrate import cumulative_simpson

    predicted = h[0] - eps * cumulative_simpson(big_h, x=t, initial=0.0)
    assert np.max(np.abs(h - predicted)) < 1e-8 * np.max(np.abs(h))


def test_free_decay_follows_exp_minus_eps_t_over_2():
    wn, eps = 2 * math.pi, 0.1
    p = ResonatorParams.isotropic(omega_n=wn, eps=eps)
    t = np.arange(0, 50 * 64 + 1) / 64
    blk = simulate(p, t=t, omega_z=np.zeros_like(t), state0=(1.0, 0.0, -eps / 2, 0.0))
    # Exact solution of ẍ + εẋ + ωn² x = 0 with x(0)=1, ẋ(0)=−ε/2.
    wd = math.sqrt(wn * wn - eps * eps / 4)
    expected = np.exp(-eps * t / 2) * np.cos(wd * t)
    assert np.max(np.abs(blk.state[:, 0] - expected)) < 1e-12
