"""Tests of the batched SPD solve, :mod:`...estimators.linalg`.

Expected values: numpy's general solver on the same systems, and each system solved alone.
"""

from __future__ import annotations

import numpy as np

from vibrogyro_ros.core.estimators.linalg import solve_spd


def _spd_batch(rng: np.random.Generator, k: int, n: int) -> np.ndarray:
    m = rng.standard_normal((k, n, n))
    return np.einsum("kij,klj->kil", m, m) + n * np.eye(n)


def test_matches_a_general_solver() -> None:
    rng = np.random.default_rng(3)
    for n in range(1, 6):
        a = _spd_batch(rng, 17, n)
        b = rng.standard_normal((17, n, 2))
        np.testing.assert_allclose(solve_spd(a, b), np.linalg.solve(a, b), rtol=1e-10, atol=1e-12)


def test_each_system_is_independent_of_the_batch() -> None:
    rng = np.random.default_rng(4)
    a = _spd_batch(rng, 9, 3)
    b = rng.standard_normal((9, 3, 2))
    whole = solve_spd(a, b)
    for k in range(9):
        np.testing.assert_array_equal(solve_spd(a[k : k + 1], b[k : k + 1])[0], whole[k])
