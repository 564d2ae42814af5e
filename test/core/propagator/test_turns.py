"""Small turns and carriers against direct sin/cos."""

from __future__ import annotations

import math

import numpy as np
import pytest


@pytest.mark.parametrize("scale", [1e-6, 1e-3, 0.3, 0.99, 3.0])
def test_unit_turn_matches_the_exponential(scale):
    from vibrogyro_ros.core.propagator import unit_turn

    x = scale * np.random.default_rng(1).uniform(-1, 1, 1000)
    assert np.max(np.abs(unit_turn(x) - np.exp(-1j * x))) < 4e-16
    assert unit_turn(np.empty(0)).shape == (0,)


@pytest.mark.parametrize("n", [1, 2, 7, 100, 100_003])
def test_carrier_by_chunk_turns_matches_direct_sin_cos(n):
    # e^{iω(t0 + k dt)} from one exact value per chunk and the in-chunk turns: within a few
    # rounding units of the angle of the direct evaluation.
    from vibrogyro_ros.core.propagator.turns import unit_carrier

    omega, t0, dt, k0 = 2 * math.pi * 1e4, 12.5, 3.125e-6, 4001
    got = unit_carrier(omega, t0=t0, dt=dt, k0=k0, n=n)
    theta = omega * (t0 + np.arange(k0, k0 + n) * dt)
    tol = 8 * np.spacing(float(np.max(theta))) + 1e-15
    assert got.shape == (n, 2) and got.flags.c_contiguous
    assert np.max(np.abs(got[:, 0] - np.cos(theta))) < tol
    assert np.max(np.abs(got[:, 1] - np.sin(theta))) < tol
