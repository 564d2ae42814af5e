"""Standard normal draws for the noise sources, by the Box–Muller transform.

numpy's ziggurat (``Generator.standard_normal``) costs about 18 ns per draw on the machines
this project is benchmarked on, while its uniforms cost 3–4 ns and its float32 ``log``,
``sqrt``, ``sin`` and ``cos`` are SIMD kernels of under 1 ns. Box–Muller from two uniforms,

    r = √(−2 ln(1 − u1)),   (z1, z2) = (r cos 2πu2, r sin 2πu2),

gives two independent N(0, 1) draws for about 13 ns, less than the ziggurat's one; the
simulator with every noise source on draws eight per sample. ``1 − u1`` lies in (0, 1], so
``r`` is finite, and with 53-bit uniforms the largest draw is √(2·53 ln 2) ≈ 8.6σ
(the tail beyond has probability 1e-17). Everything after the uniforms runs in float32
(SIMD kernels of about 0.4 ns an element): ``1 − u1`` is formed exactly in float64 and
rounded to float32, whose exponent range keeps even 2^-53 at full relative precision, so
the tail is intact; the 6e-8 relative rounding of ``r`` and of the angle perturbs each draw
by that fraction of itself, far below any statistic a run can resolve. The draws are a
deterministic function of ``rng``'s stream.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]

_TWO_PI = 2.0 * math.pi
#: Uniforms per Box–Muller pass (even): 512 kB of float64, resident in L2.
_PIECE = 1 << 16


def standard_normal(
    rng: np.random.Generator,
    shape: int | tuple[int, ...],
    *,
    out: FloatArray | None = None,
) -> FloatArray:
    """Independent N(0, 1) draws of the given shape (float64), consuming ``rng``'s uniforms.

    Draw ``2j`` and ``2j + 1`` of the flat output are the cosine and sine branches of the
    pair made from uniforms ``2j`` and ``2j + 1``, so a stream split into blocks of even
    size gives the same draws as one block (odd sizes use and drop one extra uniform).
    ``out`` (C-contiguous float64 of that shape) is filled instead of a new array.
    """
    dims = (shape,) if isinstance(shape, int) else tuple(shape)
    if any(d < 0 for d in dims):
        raise ValueError(f"shape: dimensions must be >= 0, got {shape!r}")
    size = math.prod(dims)
    half = (size + 1) // 2
    if out is not None and (out.shape != dims or not out.flags.c_contiguous or size % 2):
        raise ValueError("out: must be C-contiguous float64 of the requested (even) size")
    buf = np.empty(2 * half) if out is None else out.reshape(-1)
    # In pieces that stay in cache (pairs are adjacent, so the piece size changes nothing).
    for lo in range(0, 2 * half, _PIECE):
        _box_muller(rng, buf[lo : lo + _PIECE])
    return buf[:size].reshape(dims)


def _box_muller(rng: np.random.Generator, buf: FloatArray) -> None:
    """Fill ``buf`` (even length) with Box–Muller pairs from as many uniforms."""
    rng.random(out=buf)
    half = buf.shape[0] // 2
    # 1 − u in float64 (exact), then float32: its 8-bit exponent keeps the smallest
    # values (2^-53) at full relative precision, so the tail is not cut short.
    radius = np.empty(half, dtype=np.float32)
    np.subtract(1.0, buf[0::2], out=radius)
    np.log(radius, out=radius)
    radius *= np.float32(-2.0)
    np.sqrt(radius, out=radius)
    theta = np.multiply(buf[1::2], _TWO_PI, dtype=np.float32)
    trig = np.sin(theta)
    np.multiply(radius, trig, out=buf[1::2])
    np.cos(theta, out=trig)
    np.multiply(radius, trig, out=buf[0::2])
