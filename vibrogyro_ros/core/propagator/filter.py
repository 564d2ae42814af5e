"""The blocked filter: the response of a constant real matrix to per-sample inputs.

Rows of ``_FILTER_ROW`` (8) samples: a row's response to its own inputs is one GEMM with the
row's transfer operator (the mixings folded in), the rows chained by the same filter one
level down (or, for a few rows, by one cached chaining operator), then each row's free
response to its entry state added by one more GEMM.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from functools import lru_cache
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.linalg.blas import dgemm as _dgemm

from vibrogyro_ros.core.arrays import FloatArray

#: Samples per row of the blocked filter: one row's response to its own inputs is one
#: (c·L)×(d·L) product, 8 keeps it 32×32 for the four noise draws.
_FILTER_ROW = 8
#: Rows per BLAS call: 256 × 32 × 32 stays under OpenBLAS's threading threshold
#: (M·N·K ≤ 2^18), whose thread hand-off costs more than these products on a busy
#: 2-core machine, and 2048 samples of inputs and outputs stay in L1/L2.
_FILTER_PIECE_ROWS = 256


def _transfer_rows(w: FloatArray, powers: FloatArray) -> FloatArray:
    """``(c·L, d·L)`` operator of one row: block ``(j, i) = w @ powers[i − j]`` for ``i ≥ j``.

    An input ``u`` (c,) entering at step ``j`` of a row, mixed into the state by ``w``
    (c, d) (row-vector convention: ``e = u @ w``), is ``u @ w @ (mᵀ)^{i−j}`` at step ``i``.
    """
    c, d = w.shape
    length = powers.shape[0] - 1
    op = np.zeros((length, c, length, d))
    wp = np.swapaxes(w @ powers[:length], 0, 1)  # (c, L, d): w @ (mᵀ)^l
    for j in range(length):
        op[j, :, j:, :] = wp[:, : length - j]
    return op.reshape(c * length, d * length)


def _accumulate(out_rows: FloatArray, x_rows: FloatArray, op: FloatArray) -> None:
    """``out_rows += x_rows @ op`` in place (BLAS ``beta = 1`` on the Fortran-order views)."""
    _dgemm(1.0, op.T, x_rows.T, beta=1.0, c=out_rows.T, overwrite_c=1)


@dataclass(frozen=True)
class _FilterPlan:
    """What :func:`filter_constant` needs of ``m`` and the mixings, reused across blocks."""

    #: ``(mᵀ)^0 .. (mᵀ)^L``, shape (L + 1, d, d).
    powers: FloatArray
    #: One row's transfer operator per input (:func:`_transfer_rows`).
    ops: tuple[FloatArray, ...]
    #: ``(d, d·L)``: block ``i`` is ``(mᵀ)^i``, a row's free response to its entry.
    free: FloatArray


def _key(w: FloatArray) -> tuple[tuple[int, ...], bytes]:
    return w.shape, np.ascontiguousarray(w).tobytes()


@lru_cache(maxsize=32)
def _filter_plan(
    m_bytes: bytes, mix_keys: tuple[tuple[tuple[int, ...], bytes], ...], d: int
) -> _FilterPlan:
    """Powers and row operators of ``m`` (its bytes) for the mixings (shape, bytes).

    Cached: consecutive blocks at one constant rate, and each level of the row chaining,
    share their matrices, and building the operators costs more than a short block.
    """
    mt = np.frombuffer(m_bytes).reshape(d, d).T.copy()
    length = _FILTER_ROW
    powers = np.empty((length + 1, d, d))
    powers[0] = np.eye(d)
    for i in range(1, length + 1):
        np.matmul(powers[i - 1], mt, out=powers[i])
    ops = []
    for shape, raw in mix_keys:
        w = np.frombuffer(raw).reshape(shape).T.copy()
        ops.append(_transfer_rows(w, powers))
    free = np.ascontiguousarray(np.swapaxes(powers[:length], 0, 1).reshape(d, d * length))
    for a in (powers, free, *ops):
        a.setflags(write=False)
    return _FilterPlan(powers=powers, ops=tuple(ops), free=free)


#: Up to this many rows, the rows' entries come from one product with a cached chaining
#: operator instead of a recursive filter level (whose fixed cost, ≈ 50 µs, is more than a
#: short block's samples cost).
_CHAIN_DIRECT_ROWS = 64


@lru_cache(maxsize=32)
def _chain_operators(m_bytes: bytes, d: int, rows: int) -> tuple[FloatArray, FloatArray]:
    """``(F, E)`` with ``g = first @ F + ends.ravel() @ E`` the entries of ``rows`` rows.

    Row-vector form of ``g[0] = first``, ``g[r] = m^L g[r−1] + m b[r]`` (``b`` the row ends
    without their entries, ``b[0] = 0``): ``g[r] = first (Mᵀ)^r + Σ_{1≤j≤r} b[j] mᵀ (Mᵀ)^{r−j}``
    with ``M = m^L``. ``F`` is (d, rows·d), ``E`` (rows·d, rows·d), block upper-triangular.
    """
    mt = np.frombuffer(m_bytes).reshape(d, d).T.copy()
    big = np.linalg.matrix_power(mt, _FILTER_ROW)
    q = np.empty((rows, d, d))
    q[0] = np.eye(d)
    for i in range(1, rows):
        np.matmul(q[i - 1], big, out=q[i])
    first = np.ascontiguousarray(np.swapaxes(q, 0, 1).reshape(d, rows * d))
    mq = mt @ q  # (rows, d, d): mᵀ (Mᵀ)^p
    ends = np.zeros((rows, d, rows, d))
    for j in range(1, rows):
        ends[j, :, j:, :] = np.swapaxes(mq[: rows - j], 0, 1)
    ends_op = ends.reshape(rows * d, rows * d)
    first.setflags(write=False)
    ends_op.setflags(write=False)
    return first, ends_op


def filter_constant(
    m: NDArray[Any],
    add: NDArray[Any],
    *,
    mix: NDArray[Any] | None = None,
    more: Sequence[tuple[NDArray[Any], NDArray[Any]]] = (),
    first: NDArray[Any] | None = None,
    every: NDArray[Any] | None = None,
) -> FloatArray:
    """Response ``y[k] = m @ y[k-1] + e[k]`` (``y[-1] = 0``) of a constant real ``m``.

    ``e = add`` or, with ``mix``, ``e = add @ mix.T`` (white draws mixed by a covariance
    root: the mixing is folded into the operator instead of applied per sample), plus
    ``a @ b.T`` for each ``(a, b)`` in ``more`` (further inputs, no stacking copy), plus
    the vector ``first`` at step 0 only (``m y0`` for an initial state ``y0``) and the
    vector ``every`` at every step (a constant force). All inputs are real.

    Blocked in rows of ``L`` samples: a row's response to its own inputs is one product
    with the row's lower block-Toeplitz transfer operator (mixing folded in), a BLAS GEMM
    over many rows at once; the rows are then chained by the same filter one level down,
    on the row ends with ``m^L`` (so ``log_L N`` levels), and each row gets its entry
    state's free response (one more GEMM). Exact algebra (no eigenvectors, so a defective
    ``m`` is no special case); rounding grows with the ``L`` terms of a row's sums only.
    """
    d = int(m.shape[0])
    n = int(add.shape[0])
    m64 = np.ascontiguousarray(m, dtype=np.float64)
    mixes = [np.eye(d) if mix is None else np.asarray(mix, dtype=np.float64)]
    mixes += [np.asarray(b, dtype=np.float64) for _, b in more]
    m_bytes = m64.tobytes()
    plan = _filter_plan(m_bytes, tuple(_key(w) for w in mixes), d)
    powers, ops, free = plan.powers, plan.ops, plan.free
    length = _FILTER_ROW
    sources = [np.ascontiguousarray(add, dtype=np.float64)]
    sources += [np.ascontiguousarray(a, dtype=np.float64) for a, _ in more]
    out = np.empty((n, d))
    full, tail = divmod(n, length)
    n_rows = full + (1 if tail else 0)
    # ends[r + 1] = end of row r without its entry (ends[0] = 0); one spare row.
    ends = np.zeros((n_rows + 1, d))
    rows_out = out[: full * length].reshape(full, d * length)
    rows_in = [x[: full * length].reshape(full, x.shape[1] * length) for x in sources]
    for lo in range(0, full, _FILTER_PIECE_ROWS):
        hi = min(lo + _FILTER_PIECE_ROWS, full)
        np.matmul(rows_in[0][lo:hi], ops[0], out=rows_out[lo:hi])
        for x_rows, op in zip(rows_in[1:], ops[1:], strict=True):
            _accumulate(rows_out[lo:hi], x_rows[lo:hi], op)
        # Row ends (the next level's inputs) while the piece is in cache.
        ends[lo + 1 : hi + 1] = rows_out[lo:hi, -d:]
    tail_out = out[full * length :].reshape(1, d * tail)
    if tail:
        tail_out[:] = 0.0
        for x, op in zip(sources, ops, strict=True):
            c = x.shape[1]
            tail_out += x[full * length :].reshape(1, c * tail) @ op[: c * tail, : d * tail]
    if every is not None:
        # A constant input's response within a row: Σ_{l ≤ i} every (mᵀ)^l at step i.
        step_sums = np.cumsum(powers[:length], axis=0)
        bias = (np.asarray(every, dtype=np.float64) @ step_sums).reshape(-1)
        rows_out += bias
        tail_out += bias[: d * tail]
        ends[1 : full + 1] += bias[-d:]
    # Entry of row r as an input at its step 0: g[0] = first, g[r+1] = m (end of row r),
    # i.e. g[r+1] = m^L g[r] + m b[r] with b[r] the row's end without its entry: the same
    # filter on the row ends, one level down.
    entry = np.zeros((n_rows, d))
    if first is not None:
        entry[0] = first
    if 1 < n_rows <= _CHAIN_DIRECT_ROWS:
        first_op, ends_op = _chain_operators(m_bytes, d, n_rows)
        flat = ends[:n_rows].reshape(1, -1) @ ends_op
        if first is not None:
            flat += np.asarray(first, dtype=np.float64).reshape(1, d) @ first_op
        entry = flat.reshape(n_rows, d)
    elif n_rows > 1:
        entry = filter_constant(powers[length].T, ends[:n_rows], mix=m64, first=entry[0])
    for lo in range(0, full, _FILTER_PIECE_ROWS):
        hi = min(lo + _FILTER_PIECE_ROWS, full)
        _accumulate(rows_out[lo:hi], entry[lo:hi], free)
    if tail:
        tail_out += entry[-1] @ free[:, : d * tail]
    return out
