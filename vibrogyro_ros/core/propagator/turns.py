"""Rotations at many samples without a per-sample sin/cos pair.

numpy's float64 sin/cos have no SIMD kernel here (≈ 15 ns each): small turns come from
their Taylor series (:func:`unit_turn`), a carrier ``e^{iωt}`` from one exact value per
chunk times the in-chunk turns (:func:`unit_carrier`), and the free oscillator's harmonics
from a table cached per block length (:func:`harmonic_table`).
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np

from vibrogyro_ros.core.arrays import ComplexArray, FloatArray


def unit_turn(dphi: FloatArray) -> ComplexArray:
    """``e^{−iΔφ}`` for small angles (per-step turns of the case, drive phase errors).

    From the Taylor series, with the degree chosen for a truncation error below 1e-17,
    which for |Δφ| ~ 1e-3 is 6: cheaper than numpy's float64 sin/cos pair (no SIMD
    kernel). Angles beyond 1 rad take ``cos``/``sin`` directly.
    """
    n = dphi.shape[0]
    out = np.empty(n, dtype=np.complex128)
    if n == 0:
        return out
    peak = float(np.max(np.abs(dphi)))
    if not peak <= 1.0:
        out.real = np.cos(dphi)
        out.imag = -np.sin(dphi)
        return out
    degree = 1
    term = peak
    while term > 1e-17:
        degree += 1
        term *= peak / degree
    x2 = dphi * dphi
    # cos = Σ (−x²)^j/(2j)!,  −sin = −x Σ (−x²)^j/(2j+1)!  (Horner in x²).
    half = degree // 2
    cos_c = [(-1.0) ** j / math.factorial(2 * j) for j in range(half + 1)]
    sin_c = [(-1.0) ** j / math.factorial(2 * j + 1) for j in range((degree - 1) // 2 + 1)]
    c = np.full(n, cos_c[-1])
    for cj in cos_c[-2::-1]:
        c *= x2
        c += cj
    sn = np.full(n, sin_c[-1])
    for sj in sin_c[-2::-1]:
        sn *= x2
        sn += sj
    out.real = c
    np.multiply(sn, dphi, out=out.imag)
    np.negative(out.imag, out=out.imag)
    return out


def unit_carrier(omega: float, *, t0: float, dt: float, k0: int, n: int) -> FloatArray:
    """``e^{iω(t0 + k dt)}``, k = k0..k0+n−1, as the rows (cos, sin) of a C-contiguous (N, 2).

    Two levels, with no per-sample sin/cos (numpy's float64 sin/cos have no SIMD kernel
    here and cost ≈ 15 ns each): one exact value per chunk of L ≈ √N samples, at the same
    time ``t0 + k dt`` a direct evaluation would use, times the in-chunk turns
    ``e^{iω dt j}``. Each entry is one complex product of two correctly rounded ones.
    """
    out = np.empty((n, 2))
    if n == 0:
        return out
    length = max(1, math.isqrt(n - 1) + 1)
    chunks = -(-n // length)
    j = np.arange(length, dtype=np.float64) * (omega * dt)
    fine = np.empty(length, dtype=np.complex128)
    np.cos(j, out=fine.real)
    np.sin(j, out=fine.imag)
    theta = omega * (t0 + (k0 + length * np.arange(chunks, dtype=np.float64)) * dt)
    coarse = np.empty(chunks, dtype=np.complex128)
    np.cos(theta, out=coarse.real)
    np.sin(theta, out=coarse.imag)
    flat = out.view(np.complex128)[:, 0]
    whole = n // length
    np.multiply(
        coarse[:whole, None], fine[None, :], out=flat[: whole * length].reshape(whole, length)
    )
    if whole < chunks:
        np.multiply(coarse[whole], fine[: n - whole * length], out=flat[whole * length :])
    return out


@lru_cache(maxsize=16)
def harmonic_table(omega_n: float, dt: float, n: int) -> FloatArray:
    """``[cos ωn k dt; sin ωn k dt]`` for k = 1..n, shape (2, n); cached per block length."""
    k = np.arange(1, n + 1, dtype=np.float64)
    arg = omega_n * dt * k
    table = np.stack([np.cos(arg), np.sin(arg)])
    table.setflags(write=False)
    return table
