"""Linear recurrences against plain loops."""

from __future__ import annotations

import numpy as np
import pytest

from vibrogyro_ros.core.propagator import (
    scan_affine,
    scan_affine_constant,
    scan_constant,
    scan_linear,
    solve_three_term,
)


def test_scans_agree_with_a_plain_loop():
    rng = np.random.default_rng(5)
    n = 1000
    m = rng.normal(size=(n, 2, 2)) * 0.3 + np.eye(2) + 1j * rng.normal(size=(n, 2, 2)) * 0.1
    q0 = np.array([1.0 + 0.5j, -0.3j])
    expected = np.empty((n, 2), dtype=complex)
    q = q0
    for k in range(n):
        q = m[k] @ q
        expected[k] = q

    def rel(a):
        return float(np.max(np.abs(a - expected) / np.abs(expected).max(axis=1)[:, None]))

    assert rel(scan_linear(m, q0)) < 1e-12
    q = q0
    for k in range(n):
        q = m[0] @ q
        expected[k] = q
    assert rel(scan_constant(m[0], q0, n)) < 1e-10


def test_affine_scans_agree_with_a_plain_loop():
    rng = np.random.default_rng(8)
    n, d = 777, 3
    m = rng.normal(size=(n, d, d)) * 0.2 + np.eye(d)
    add = rng.normal(size=(n, d))
    q0 = rng.normal(size=d)
    for mats in (m, np.broadcast_to(m[0], m.shape)):
        expected = np.empty((n, d))
        q = q0
        for k in range(n):
            q = mats[k] @ q + add[k]
            expected[k] = q
        scale = np.abs(expected).max()
        assert np.max(np.abs(scan_affine(mats, add, q0) - expected)) < 1e-11 * scale
    assert np.max(np.abs(scan_affine_constant(m[0], add, q0) - expected)) < 1e-11 * scale


@pytest.mark.parametrize("with_rhs", [False, True])
def test_three_term_recurrence_matches_a_plain_loop(with_rhs):
    rng = np.random.default_rng(9)
    n = 5000
    # An oscillator-like recurrence (roots near the unit circle), as the propagator uses.
    theta = 0.2 + 0.01 * rng.normal(size=n - 1)
    alpha = 2 * np.cos(theta) * (1 + 1e-3j * rng.normal(size=n - 1))
    beta = np.exp(-1e-3 + 1e-4j * rng.normal(size=n - 1))
    rhs = (rng.normal(size=n - 1) + 1j * rng.normal(size=n - 1)) if with_rhs else None
    z0, z1 = 1.0 + 0.5j, -0.3j
    expected = [z1]
    prev, cur = z0, z1
    for k in range(n - 1):
        nxt = alpha[k] * cur - beta[k] * prev + (rhs[k] if rhs is not None else 0.0)
        expected.append(nxt)
        prev, cur = cur, nxt
    got = solve_three_term(alpha, beta, z0=z0, z1=z1, rhs=rhs)
    exp = np.array(expected)
    assert got.shape == (n,)
    assert np.max(np.abs(got - exp)) < 1e-11 * np.max(np.abs(exp))
    single = solve_three_term(alpha[:0], beta[:0], z0=z0, z1=z1)
    assert single.tolist() == [z1]
