"""The inertial path against DOP853 and the invariants of the undamped motion."""

from __future__ import annotations

import math

import numpy as np
from _dop853_compare import SLOW_PROPERTY, SPP, compare, state_st
from hypothesis import given
from hypothesis import strategies as st

from vibrogyro_ros.core.params import ResonatorParams
from vibrogyro_ros.core.propagator import Propagator


@SLOW_PROPERTY
@given(state0=state_st, amp=st.floats(0.0, 0.05), seed=st.integers(0, 2**16))
def test_undamped_isotropic_matches_dop853_over_1000_periods(state0, amp, seed):
    p = ResonatorParams.isotropic(omega_n=2 * math.pi)
    assert Propagator(p, dt=1 / SPP).path == "inertial"
    # Velocities are scaled by ωn so that position and velocity errors weigh alike.
    s0 = (state0[0], state0[1], state0[2] * 2 * math.pi, state0[3] * 2 * math.pi)
    assert compare(p, drive=None, state0=s0, periods=1000, amp=amp, seed=seed) < 1e-9


def _inertial_invariants(blk):
    x, y, vx, vy = blk.state.T
    w = blk.omega_z
    # Inertial velocity components (digest §3) give the inertial energy and momentum.
    ix, iy = vx - w * y, vy + w * x
    return ix, iy, x, y


def test_undamped_energy_and_momentum_conserved_over_1e5_periods():
    wn = 2 * math.pi * 10.0
    p = ResonatorParams.isotropic(omega_n=wn)
    dt = 2 * math.pi / wn / SPP
    prop = Propagator(p, dt=dt, state0=(1.0, 0.3, 0.2 * wn, -0.4 * wn))
    n_blocks, block = 100, 1000 * SPP
    e0 = h0 = None
    worst_e = worst_h = 0.0
    for _ in range(n_blocks):
        t = prop.t + dt * np.arange(1, block + 1)
        w = 0.05 * wn * np.sin(2 * math.pi * 0.37 * t) + 0.01 * wn * np.sign(np.sin(t))
        blk = prop.step(w)
        ix, iy, x, y = _inertial_invariants(blk)
        energy = 0.5 * (ix**2 + iy**2 + wn**2 * (x**2 + y**2))
        h = x * iy - y * ix
        if e0 is None:
            e0, h0 = energy[0], h[0]
        worst_e = max(worst_e, float(np.max(np.abs(energy / e0 - 1))))
        worst_h = max(worst_h, float(np.max(np.abs(h / h0 - 1))))
    assert prop.n_samples == n_blocks * block  # 10^5 periods
    assert worst_e < 1e-10
    assert worst_h < 1e-10
