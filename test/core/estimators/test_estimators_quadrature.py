"""Tests of the 8-point step rules, :mod:`...estimators.quadrature`.

Expected values: the exact integrals of monomials, ``∫_a^{a+1} s^p ds`` and its rising and
falling parts, written in closed form here.
"""

from __future__ import annotations

import numpy as np
import pytest

from vibrogyro_ros.core.estimators import quadrature as q


@pytest.mark.parametrize("p", range(8))
def test_centred_rules_are_exact_to_degree_7(p: int) -> None:
    nodes = np.arange(-3, 5, dtype=np.float64)  # samples i-3 .. i+4 of the step i -> i+1
    powers = nodes**p
    tol = 1e-14 * float(np.abs(q.CENTRED) @ np.abs(powers))  # rounding of the weighted sum
    assert float(q.CENTRED @ powers) == pytest.approx(1.0 / (p + 1), abs=tol)
    assert float(q.CENTRED_RISING @ powers) == pytest.approx(1.0 / (p + 2), abs=tol)
    falling = 1.0 / (p + 1) - 1.0 / (p + 2)
    assert float(q.CENTRED_FALLING @ powers) == pytest.approx(falling, abs=tol)


@pytest.mark.parametrize("p", range(8))
@pytest.mark.parametrize("a", range(3))
def test_start_rules_are_exact_to_degree_7(a: int, p: int) -> None:
    powers = np.arange(8, dtype=np.float64) ** p  # samples 0 .. 7
    whole = ((a + 1) ** (p + 1) - a ** (p + 1)) / (p + 1)
    # ∫_a^{a+1} (s − a) s^p ds
    rising = ((a + 1) ** (p + 2) - a ** (p + 2)) / (p + 2) - a * whole
    tol = 1e-14 * float(np.abs(q.START[a]) @ powers)  # rounding of the weighted sum
    assert float(q.START[a] @ powers) == pytest.approx(whole, abs=tol)
    assert float(q.START_RISING[a] @ powers) == pytest.approx(rising, abs=tol)
    assert float(q.START_FALLING[a] @ powers) == pytest.approx(whole - rising, abs=tol)


def test_stencil_integrates_a_polynomial_step_by_step() -> None:
    def f(s: np.ndarray) -> np.ndarray:
        return 0.3 - 1.2 * s + 0.05 * s**3 - 1e-4 * s**7

    def integral(s: np.ndarray) -> np.ndarray:
        return 0.3 * s - 0.6 * s**2 + 0.0125 * s**4 - 1.25e-5 * s**8

    v = f(np.arange(40, dtype=np.float64))
    steps = np.arange(30, dtype=np.float64)
    exact = integral(steps + 1.0) - integral(steps)
    got = q.stencil(v, 0, 0, 30, q.CENTRED, q.START)
    np.testing.assert_allclose(got, exact, rtol=1e-11, atol=1e-9)
    # a window that starts later (look-back of 3 samples before step 10)
    later = q.stencil(v[7:], 7, 10, 20, q.CENTRED, q.START)
    np.testing.assert_allclose(later, exact[10:30], rtol=1e-11, atol=1e-9)
