"""Tensor Chebyshev interpolation in two variables (a step's rate and slope)."""

from __future__ import annotations

import math

import numpy as np

from vibrogyro_ros.core.arrays import FloatArray


def chebyshev_nodes(degree: int, lo: float, hi: float) -> FloatArray:
    """``degree + 1`` Chebyshev points of the first kind on ``[lo, hi]`` (one: the middle)."""
    k = np.arange(degree + 1)
    x = np.cos(math.pi * (k + 0.5) / (degree + 1))
    out: FloatArray = 0.5 * (lo + hi) + 0.5 * (hi - lo) * x
    return out


def chebyshev_basis(x: FloatArray, degree: int, bounds: tuple[float, float]) -> FloatArray:
    """``T_0..T_degree`` at ``x`` mapped from ``bounds`` to [−1, 1], shape (len(x), degree + 1)."""
    lo, hi = bounds
    t = np.zeros_like(x) if hi <= lo else (2.0 * x - (lo + hi)) / (hi - lo)
    out = np.empty((x.shape[0], degree + 1))
    out[:, 0] = 1.0
    if degree >= 1:
        out[:, 1] = t
    for j in range(2, degree + 1):
        np.multiply(2.0 * t, out[:, j - 1], out=out[:, j])
        out[:, j] -= out[:, j - 2]
    return out


def chebyshev_eval(
    coef: FloatArray,
    degrees: tuple[int, int],
    ranges: tuple[tuple[float, float], tuple[float, float]],
    a: FloatArray,
    b: FloatArray,
) -> FloatArray:
    """The tensor Chebyshev interpolant ``coef`` (P, d, d) at the points ``(a, b)``."""
    n = a.shape[0]
    d = coef.shape[-1]
    basis_a = chebyshev_basis(a, degrees[0], ranges[0])
    basis_b = chebyshev_basis(b, degrees[1], ranges[1])
    basis = (basis_a[:, :, None] * basis_b[:, None, :]).reshape(n, -1)
    out: FloatArray = (basis @ coef.reshape(-1, d * d)).reshape(n, d, d)
    return out
