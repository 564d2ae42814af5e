"""Linear recurrences solved without a per-sample Python loop.

``q[k+1] = m[k] q[k] (+ add[k])`` by a two-level chunked scan (L ≈ √N batched products
inside chunks, then the chunk starts chained), the constant-matrix case by doubling matrix
powers and one GEMM, and the three-term recurrence of the ``complex`` path as one LAPACK
banded solve (``ztbtrs``).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from vibrogyro_ros.core.arrays import ComplexArray


def _chunk_len(n: int) -> int:
    return max(8, int(math.ceil(math.sqrt(n))))


def scan_linear(m: NDArray[np.generic], q0: NDArray[np.generic]) -> NDArray[np.generic]:
    """Solve ``q[k+1] = m[k] @ q[k]`` for ``k = 0..N-1``; return ``q[1..N]``, shape (N, d).

    Two-level chunked scan: products inside chunks of length L ≈ √N are formed with L
    batched matrix products over all chunks at once, then the chunk starts are chained.
    """
    return _chunked_scan(m, None, q0)


def _chunked_scan(
    m: NDArray[np.generic], add: NDArray[np.generic] | None, q0: NDArray[np.generic]
) -> NDArray[np.generic]:
    """:func:`scan_linear`, or with ``add`` :func:`scan_affine`: one chunked scan for both.

    With an input, each chunk's particular solution from a zero start rides as an extra
    column of its products: the step ``[P | r] ← m [P | r] + [0 | add]`` is one batched
    ``d × (d + 1)`` product, the same number of matrix products as without an input
    (these small products cost their call, not their flops), and no matrix is lifted to
    ``d + 1`` rows.
    """
    n, d, _ = m.shape
    dtype = np.result_type(m, q0) if add is None else np.result_type(m, add, q0)
    if n == 0:
        return np.empty((0, d), dtype=dtype)
    length = _chunk_len(n)
    chunks = -(-n // length)
    pad = chunks * length - n
    f = None if add is None else np.asarray(add, dtype=dtype)
    if pad:
        eye = np.broadcast_to(np.eye(d, dtype=dtype), (pad, d, d))
        m = np.concatenate([m, eye], axis=0)
        if f is not None:
            f = np.concatenate([f, np.zeros((pad, d), dtype=dtype)])
    mr = m.reshape(chunks, length, d, d)
    cols = d if f is None else d + 1
    # prod[c, j] = m[c, j] ⋯ m[c, 0] (and, in column d, the chunk's response to its inputs).
    prod = np.empty((chunks, length, d, cols), dtype=dtype)
    prod[:, 0, :, :d] = mr[:, 0]
    fr = None if f is None else f.reshape(chunks, length, d)
    if fr is not None:
        prod[:, 0, :, d] = fr[:, 0]
    for j in range(1, length):
        np.matmul(mr[:, j], prod[:, j - 1], out=prod[:, j])
        if fr is not None:
            prod[:, j, :, d] += fr[:, j]
    # Chunk starts in the same homogeneous form: (state, 1) against [P | r].
    starts = np.ones((chunks, cols), dtype=dtype)
    s = np.ones(cols, dtype=dtype)
    s[:d] = np.asarray(q0, dtype=dtype)
    last = prod[:, -1]
    for c in range(chunks):
        starts[c] = s
        s[:d] = last[c] @ s
    out: NDArray[np.generic] = np.einsum("cjab,cb->cja", prod, starts)
    return out.reshape(chunks * length, d)[:n]


def _powers_and_starts(
    m: NDArray[Any], q0: NDArray[Any], *, length: int, chunks: int, tails: NDArray[Any] | None
) -> tuple[NDArray[Any], NDArray[Any]]:
    """``m^1..m^L`` and the chunk starts ``s_c = m^L s_{c-1} (+ tails[c-1])``, ``s_0 = q0``."""
    d = m.shape[0]
    dtype = np.result_type(m, q0) if tails is None else np.result_type(m, q0, tails)
    # Doubling: m^(j+1+w) = m^w · m^(j+1) for a whole window at a time, log2(L) products.
    powers = np.empty((length, d, d), dtype=dtype)
    powers[0] = m
    have = 1
    while have < length:
        take = min(have, length - have)
        np.matmul(powers[have - 1], powers[:take], out=powers[have : have + take])
        have += take
    starts = np.empty((chunks, d), dtype=dtype)
    starts[0] = q0
    if tails is None:
        # s_c = (m^L)^c q0, also by doubling over the chunks.
        jump = powers[-1]
        have = 1
        while have < chunks:
            take = min(have, chunks - have)
            starts[have : have + take] = starts[:take] @ jump.T
            have += take
            jump = jump @ jump
        return powers, starts
    s = np.asarray(q0, dtype=dtype)
    for c in range(chunks):
        starts[c] = s
        s = powers[-1] @ s + tails[c]
    return powers, starts


def _apply_powers(powers: NDArray[Any], starts: NDArray[Any]) -> NDArray[Any]:
    """``out[c, j] = powers[j] @ starts[c]``, shape (C, L, d), as one BLAS product.

    ``einsum`` does this contraction element by element (about 60 ns a sample for d = 6);
    as ``(L·d, d) @ (d, C)`` it is one GEMM plus a transposing copy.
    """
    length, d, _ = powers.shape
    prod = powers.reshape(length * d, d) @ starts.T  # (L·d, C)
    return np.ascontiguousarray(prod.reshape(length, d, -1).transpose(2, 0, 1))


def scan_constant(m: NDArray[np.generic], q0: NDArray[np.generic], n: int) -> NDArray[np.generic]:
    """Solve ``q[k+1] = m @ q[k]`` with one constant matrix; return ``q[1..n]``, (n, d)."""
    d = m.shape[0]
    if n == 0:
        return np.empty((0, d), dtype=np.result_type(m, q0))
    length = min(n, _chunk_len(n))
    chunks = -(-n // length)
    powers, starts = _powers_and_starts(m, q0, length=length, chunks=chunks, tails=None)
    out: NDArray[np.generic] = _apply_powers(powers, starts)
    return out.reshape(chunks * length, d)[:n]


def solve_banded_three_term(
    band: ComplexArray,
    *,
    z0: complex,
    z1: complex,
    beta0: complex,
    rhs: ComplexArray | None,
) -> ComplexArray:
    """Solve the unit lower banded system of :func:`solve_three_term` (``band[1:]`` filled).

    ``band`` is LAPACK's lower band storage (3, N), Fortran order: ``band[1, j] = −alpha[j]``,
    ``band[2, j] = beta[j + 1]``; the unused tails are zeroed here, and row 0 (the unit
    diagonal) is never read.
    """
    from scipy.linalg.lapack import ztbtrs

    n = int(band.shape[1])
    # Row 0 (the diagonal) is never read with diag='U'.
    band[1, -1] = 0.0
    band[2, -2:] = 0.0
    b = np.zeros((n, 1), dtype=np.complex128, order="F")
    if rhs is not None:
        b[1:, 0] = rhs
    b[0, 0] = z1
    if n > 1:
        b[1, 0] -= beta0 * z0
    z, info = ztbtrs(band, b, uplo="L", diag="U", overwrite_b=1)
    if info != 0:  # pragma: no cover - a unit triangular system is never singular
        raise RuntimeError(f"ztbtrs failed (info={info})")
    out: ComplexArray = z[:, 0]
    return out


def solve_three_term(
    alpha: ComplexArray,
    beta: ComplexArray,
    *,
    z0: complex,
    z1: complex,
    rhs: ComplexArray | None = None,
) -> ComplexArray:
    """Solve ``z[k+2] = alpha[k] z[k+1] − beta[k] z[k] (+ rhs[k])``; return ``z[1..N]``.

    ``alpha``, ``beta`` (and ``rhs``) have ``N − 1`` entries. The recurrence is a unit lower
    triangular banded system (bandwidth 2) in the unknowns ``z[1..N]``, solved by LAPACK
    ``ztbtrs`` in one compiled forward substitution: no Python loop, no per-sample numpy
    call, and a 2×2 propagator per sample reduced to two numbers.
    """
    n = int(alpha.shape[0]) + 1
    band = np.empty((3, n), dtype=np.complex128, order="F")
    np.negative(alpha, out=band[1, :-1])
    band[2, :-2] = beta[1:]
    beta0 = complex(beta[0]) if n > 1 else 0j
    return solve_banded_three_term(band, z0=z0, z1=z1, beta0=beta0, rhs=rhs)


def scan_affine(
    m: NDArray[np.generic], add: NDArray[np.generic], q0: NDArray[np.generic]
) -> NDArray[np.generic]:
    """Solve ``q[k+1] = m[k] @ q[k] + add[k]``; return ``q[1..N]`` (:func:`_chunked_scan`)."""
    return _chunked_scan(m, add, q0)


def scan_affine_constant(m: NDArray[Any], add: NDArray[Any], q0: NDArray[Any]) -> NDArray[Any]:
    """Solve ``q[k+1] = m @ q[k] + add[k]`` with one constant ``m``; return ``q[1..N]``.

    Chunks of length L ≈ √N: each chunk's particular solution from a zero start is built
    by L products of the (C, d) chunk states with ``mᵀ``; chunk starts are chained with
    ``m^L``; then ``q[c, j] = m^{j+1} s_c + r[c, j]``.
    """
    n, d = add.shape
    dtype = np.result_type(m, add, q0)
    if n == 0:
        return np.empty((0, d), dtype=dtype)
    length = min(n, _chunk_len(n))
    chunks = -(-n // length)
    pad = chunks * length - n
    if pad:
        add = np.concatenate([add, np.zeros((pad, d), dtype=add.dtype)])
    w = add.reshape(chunks, length, d)
    r = np.empty((chunks, length, d), dtype=dtype)
    r[:, 0] = w[:, 0]
    mt = m.T
    for j in range(1, length):
        r[:, j] = r[:, j - 1] @ mt + w[:, j]
    powers, starts = _powers_and_starts(m, q0, length=length, chunks=chunks, tails=r[:, -1])
    out: NDArray[Any] = _apply_powers(powers, starts) + r
    return out.reshape(chunks * length, d)[:n]
