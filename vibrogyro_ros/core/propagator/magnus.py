"""Fourth-order Magnus steps: Gauss nodes, the scaled Taylor exponential, closed-form series.

:func:`expm_batched` exponentiates a stack of small Magnus exponents; :func:`magnus_series`
holds the Taylor coefficients with which the ``complex`` path writes each 2×2 exponential
in closed form (evaluated by :func:`horner`, truncated by :func:`series_terms`).
"""

from __future__ import annotations

import math
from functools import lru_cache
from typing import Any

import numpy as np
from numpy.typing import NDArray

from vibrogyro_ros.core.arrays import ComplexArray

SQRT3 = math.sqrt(3.0)
#: Gauss–Legendre nodes on [0, 1] for the fourth-order Magnus exponent.
GL1 = 0.5 - SQRT3 / 6.0
GL2 = 0.5 + SQRT3 / 6.0


def expm_batched(x: NDArray[Any], *, scale: NDArray[Any] | None = None) -> NDArray[Any]:
    """Matrix exponential of a stack ``(..., d, d)`` of small matrices (Taylor, scaled).

    The Magnus exponents here have spectral radii of order ωn·h ≈ 0.2, where a scaled
    Taylor series of degree 12 is accurate to rounding and far cheaper than a batched Padé
    solve. Positions and velocities differ in units by ωn, which inflates the matrix norm
    (and so the squarings) without changing the spectrum: ``scale`` (a vector ``D``)
    balances the matrix first, ``e^X = D⁻¹ e^{D X D⁻¹} D``.
    """
    if scale is not None:
        x = x * (scale[:, None] / scale[None, :])
    norm = float(np.max(np.abs(x).sum(axis=-1))) if x.size else 0.0
    squarings = max(0, math.ceil(math.log2(norm / 0.25))) if norm > 0.25 else 0
    y = x / (2.0**squarings) if squarings else x
    d = x.shape[-1]
    eye = np.eye(d)
    result = eye + y / 12.0
    for k in range(11, 0, -1):
        result = eye + np.matmul(y, result) / k
    for _ in range(squarings):
        result = np.matmul(result, result)
    if scale is not None:
        result = result * (scale[None, :] / scale[:, None])
    return result


#: Terms kept of the Taylor series of :func:`magnus_series` (they are trimmed per block).
_SERIES_TERMS = 40
#: Beyond this |u0| (heavy damping, h·ε ≳ 4) the series are slow; the entries are computed
#: directly from complex sqrt, cosh and sinh instead.
SERIES_MAX_U0 = 4.0


@lru_cache(maxsize=32)
def magnus_series(u0: complex, e: float) -> tuple[ComplexArray, ComplexArray, ComplexArray]:
    """Taylor coefficients about ``u0`` of ``sh = e S(u)``, ``T = C(u)/S(u)``, ``R = 1/sh``.

    ``C(u) = cosh √u = Σ u^k/(2k)!`` and ``S(u) = sinh √u / √u = Σ u^k/(2k+1)!`` are entire;
    their j-th coefficients about ``u0`` are ``Σ_k binom(k, j) u0^(k−j) / (2k)!`` (resp.
    ``(2k+1)!``). ``T`` and ``R`` follow by power-series division; their nearest
    singularity is the first zero of ``S``, at ``u = −π²``, far from ``u0 ≈ −(ωn h)²``.
    Cached: ``u0`` is fixed by ``(ωn, ε, h)``, not by the rate.
    """
    c = np.zeros(_SERIES_TERMS, dtype=np.complex128)
    s = np.zeros(_SERIES_TERMS, dtype=np.complex128)
    for j in range(_SERIES_TERMS):
        cj = sj = 0j
        power = 1.0 + 0j  # u0^(k−j)
        for k in range(j, j + 80):
            term = math.comb(k, j) * power
            dc = term / math.factorial(2 * k)
            cj += dc
            sj += term / math.factorial(2 * k + 1)
            # |u0| <= 4 and (2k)! grows fast: the terms fall monotonically after k = j + 1.
            if k > j + 1 and abs(dc) <= 1e-20 * max(abs(cj), 1e-300):
                break
            power *= u0
        c[j], s[j] = cj, sj
    t = np.zeros_like(c)
    r = np.zeros_like(c)
    for j in range(_SERIES_TERMS):
        t[j] = (c[j] - np.dot(s[1 : j + 1], t[j - 1 :: -1][:j])) / s[0] if j else c[0] / s[0]
        r[j] = -np.dot(s[1 : j + 1], r[j - 1 :: -1][:j]) / s[0] if j else 1.0 / s[0]
    sh, rr = e * s, r / e
    for arr in (sh, t, rr):
        arr.setflags(write=False)
    return sh, t, rr


def series_terms(
    series: tuple[ComplexArray, ComplexArray, ComplexArray], radius: float
) -> int | None:
    """Terms of :func:`magnus_series` for a truncation error below 1e-18 within ``radius``."""
    scale = [1.0 / max(abs(complex(c[0])), 1e-300) for c in series]
    power = 1.0
    for j in range(1, _SERIES_TERMS):
        power *= radius
        if power * max(abs(complex(c[j])) * k for c, k in zip(series, scale, strict=True)) < 1e-18:
            return j
    return None


def horner(coef: ComplexArray, x: ComplexArray) -> ComplexArray:
    """``Σ coef[j] x^j`` evaluated in place (Horner)."""
    if coef.shape[0] == 1:
        return np.full(x.shape[0], coef[0], dtype=np.complex128)
    out: ComplexArray = x * coef[-1]
    out += coef[-2]
    for cj in coef[-3::-1]:
        out *= x
        out += cj
    return out
