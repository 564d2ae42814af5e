"""Block-wise propagation of the proof-mass state under a sampled rate profile Ωz(t).

A stepper in the manner of scipy's ``OdeSolver``: the :class:`Propagator` holds an explicit
time, state and rate; :meth:`Propagator.step` advances it over a block of N samples, given
Ωz at the block's sample times (linear interpolation between consecutive samples, so Ω̇z is
piecewise constant and defined), and returns every sample as a :class:`Block`.

The model is eq. (1) of Bugrov (2005) with the digest's fix (``k_xy/m``). Three exact or
high-order paths are chosen automatically:

``inertial``
    Isotropic stiffness, no damping, no drive, Ωx = Ωy = W = 0. In the inertial frame of
    (10) the motion is the free oscillator (13) whatever Ωz(t) is, so the solution
    (13)/(25) is *exact*: ζ(t) = ζ0 cos ωn τ + ζ̇0/ωn sin ωn τ, z = e^{-iφ} ζ, with
    φ = ∫Ωz dt integrated exactly for the piecewise-linear profile.
``complex``
    Isotropic stiffness and damping, no drive or base extras. The complex inertial form
    (digest §7) ζ̈ + ε ζ̇ + (ωn² − iεΩz) ζ = 0 carries the rotation only in the small term
    iεΩz ζ; each step is the exponential of a fourth-order Magnus exponent (exact when
    Ωz is constant over the step), computed in closed form for the 2×2 system and
    reduced to a three-term recurrence for the case-frame ``x + iy`` (one LAPACK banded
    solve per block; the case's rotation enters as per-step turns, no sin/cos of φ).
``general``
    Everything else (anisotropic suspension, cross-damping, drive, Ωx, Ωy, W) in the case
    frame, on the state augmented with the drive oscillator (cos ωt, sin ωt) and a constant
    (for W), so the system is homogeneous and linear. Blocks with constant Ωz use the
    exact matrix exponential of the constant system; blocks with varying Ωz use
    fourth-order Magnus steps, sub-stepped to keep the a-priori local error below
    ``rtol``, their exponentials interpolated over the block's rates and slopes.

The per-step propagators are computed vectorized and the linear recurrences are solved in
compiled code or by chunked scans (O(√N) or O(log N) numpy calls): the complex path's
three-term recurrence by ``ztbtrs``, constant-matrix blocks by doubling matrix powers and one
GEMM, noise and drive-error responses of constant-rate blocks by a blocked filter (GEMMs
with a row's transfer operator, rows chained recursively), varying-rate general blocks by a
two-level chunked scan. Nothing loops per sample in Python.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import lru_cache
from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.linalg.blas import dgemm as _dgemm

from vibrogyro_ros.core.gaussian import NormalSource, check_source, draw_normal
from vibrogyro_ros.core.params import (
    Drive,
    ResonatorParams,
    ThermalNoise,
    check_int,
    check_state,
    check_time_grid,
    rotated_drive_state,
)

Path = Literal["inertial", "complex", "general"]

FloatArray = NDArray[np.float64]
ComplexArray = NDArray[np.complex128]

_SQRT3 = math.sqrt(3.0)
#: Gauss–Legendre nodes on [0, 1] for the fourth-order Magnus exponent.
_GL1 = 0.5 - _SQRT3 / 6.0
_GL2 = 0.5 + _SQRT3 / 6.0


#: Below this many steps a block's propagators are computed directly (the interpolant's
#: node exponentials and its checks would cost more).
_INTERP_MIN_STEPS = 256
#: Degrees (rate, slope) of the interpolants tried, cheapest first.
_INTERP_DEGREES = ((4, 2), (8, 4))
#: Steps of a block, spread over it, where an interpolant is checked against exact ones.
_INTERP_CHECKS = 17


def _chebyshev_nodes(degree: int, lo: float, hi: float) -> FloatArray:
    """``degree + 1`` Chebyshev points of the first kind on ``[lo, hi]`` (one: the middle)."""
    k = np.arange(degree + 1)
    x = np.cos(math.pi * (k + 0.5) / (degree + 1))
    out: FloatArray = 0.5 * (lo + hi) + 0.5 * (hi - lo) * x
    return out


def _chebyshev_basis(x: FloatArray, degree: int, bounds: tuple[float, float]) -> FloatArray:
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


def _chebyshev_eval(
    coef: FloatArray,
    degrees: tuple[int, int],
    ranges: tuple[tuple[float, float], tuple[float, float]],
    a: FloatArray,
    b: FloatArray,
) -> FloatArray:
    """The tensor Chebyshev interpolant ``coef`` (P, d, d) at the points ``(a, b)``."""
    n = a.shape[0]
    d = coef.shape[-1]
    basis_a = _chebyshev_basis(a, degrees[0], ranges[0])
    basis_b = _chebyshev_basis(b, degrees[1], ranges[1])
    basis = (basis_a[:, :, None] * basis_b[:, None, :]).reshape(n, -1)
    out: FloatArray = (basis @ coef.reshape(-1, d * d)).reshape(n, d, d)
    return out


def _unit_carrier(omega: float, *, t0: float, dt: float, k0: int, n: int) -> FloatArray:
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


@dataclass(frozen=True)
class Block:
    """Samples produced by one :meth:`Propagator.step` (or by :func:`simulate`).

    Attributes
    ----------
    t
        Sample times (s), shape ``(N,)``.
    state
        Case-frame state ``x, y, ẋ, ẏ`` per sample, shape ``(N, 4)``.
    omega_z
        True Ωz at the samples (rad/s), shape ``(N,)``.
    phi
        True case rotation angle φ = ∫Ωz dt (rad), shape ``(N,)``.
    force
        External (drive) force per unit mass at the samples, shape ``(N, 2)``.
    """

    t: FloatArray
    state: FloatArray
    omega_z: FloatArray
    phi: FloatArray
    force: FloatArray

    def __len__(self) -> int:
        return int(self.t.shape[0])


# --------------------------------------------------------------------------------------
# Linear recurrences
# --------------------------------------------------------------------------------------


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


def _solve_banded_three_term(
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
    return _solve_banded_three_term(band, z0=z0, z1=z1, beta0=beta0, rhs=rhs)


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


@lru_cache(maxsize=1)
def _gauss_legendre_16() -> tuple[FloatArray, FloatArray]:
    nodes, weights = np.polynomial.legendre.leggauss(16)
    nodes.setflags(write=False)
    weights.setflags(write=False)
    return nodes, weights


def noise_covariance(
    a: NDArray[Any],
    b: NDArray[Any],
    density: NDArray[Any],
    h: float,
    *,
    scale: NDArray[Any] | None = None,
) -> NDArray[Any]:
    """Exact covariance ``∫₀ʰ e^{Aτ} B S Bᴴ e^{Aᴴτ} dτ`` of white noise integrated over a step.

    This is the discrete-time noise of ``q̇ = A q + B w`` with ``E[w(t) w(s)ᴴ] = S δ(t−s)``:
    drawing it per step (rather than a white sample per step scaled by √dt) is what makes
    the simulated noise right for any step. The smooth integrand is integrated by 16-point
    Gauss–Legendre quadrature (``|A| h`` ≤ about 0.8 here, so the rule is exact to rounding).
    """
    nodes, weights = _gauss_legendre_16()
    tau = 0.5 * h * (nodes + 1.0)
    bsb = b @ density @ b.conj().T
    # All 16 exponentials at once (numpy only: tiny LAPACK calls are slow under a
    # multi-threaded BLAS on a busy machine).
    e = expm_batched(a[None, :, :] * tau[:, None, None], scale=scale)
    terms = np.matmul(np.matmul(e, bsb[None, :, :]), np.conj(np.swapaxes(e, 1, 2)))
    total: NDArray[Any] = np.tensordot(0.5 * h * weights, terms, axes=1)
    sym: NDArray[Any] = 0.5 * (total + total.conj().T)
    return sym


def _sqrt_psd(cov: NDArray[Any]) -> NDArray[Any]:
    """A factor ``L`` with ``L Lᴴ = cov`` for a positive semi-definite ``cov``.

    The Cholesky factor where ``cov`` is definite: a continuous function of ``cov``, so
    blocks whose covariances differ a little (a varying Ωz) mix the same draws almost
    alike. eigh's eigenvectors for the x and y axes' near-equal eigenvalues turned freely
    from one such block to the next. A singular ``cov`` (an undamped axis) takes eigh's.
    """
    try:
        chol: NDArray[Any] = np.linalg.cholesky(cov)
        return chol
    except np.linalg.LinAlgError:
        vals, vecs = np.linalg.eigh(cov)
        root: NDArray[Any] = vecs * np.sqrt(np.clip(vals, 0.0, None))[None, :]
        return root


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


# --------------------------------------------------------------------------------------
# The propagator
# --------------------------------------------------------------------------------------


@lru_cache(maxsize=16)
def _harmonic_table(omega_n: float, dt: float, n: int) -> FloatArray:
    """``[cos ωn k dt; sin ωn k dt]`` for k = 1..n, shape (2, n); cached per block length."""
    k = np.arange(1, n + 1, dtype=np.float64)
    arg = omega_n * dt * k
    table = np.stack([np.cos(arg), np.sin(arg)])
    table.setflags(write=False)
    return table


#: Terms kept of the Taylor series of :func:`_magnus_series` (they are trimmed per block).
_SERIES_TERMS = 40
#: Beyond this |u0| (heavy damping, h·ε ≳ 4) the series are slow; the entries are computed
#: directly from complex sqrt, cosh and sinh instead.
_SERIES_MAX_U0 = 4.0


@lru_cache(maxsize=32)
def _magnus_series(u0: complex, e: float) -> tuple[ComplexArray, ComplexArray, ComplexArray]:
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


def _series_terms(
    series: tuple[ComplexArray, ComplexArray, ComplexArray], radius: float
) -> int | None:
    """Terms of :func:`_magnus_series` for a truncation error below 1e-18 within ``radius``."""
    scale = [1.0 / max(abs(complex(c[0])), 1e-300) for c in series]
    power = 1.0
    for j in range(1, _SERIES_TERMS):
        power *= radius
        if power * max(abs(complex(c[j])) * k for c, k in zip(series, scale, strict=True)) < 1e-18:
            return j
    return None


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


def _horner(coef: ComplexArray, x: ComplexArray) -> ComplexArray:
    """``Σ coef[j] x^j`` evaluated in place (Horner)."""
    if coef.shape[0] == 1:
        return np.full(x.shape[0], coef[0], dtype=np.complex128)
    out: ComplexArray = x * coef[-1]
    out += coef[-2]
    for cj in coef[-3::-1]:
        out *= x
        out += cj
    return out


def _cumulative_angle(phi0: float, w: FloatArray, dt: float) -> FloatArray:
    """φ at the block's samples: exact integral of the piecewise-linear Ωz (trapezoid)."""
    return phi0 + np.cumsum(0.5 * dt * (w[:-1] + w[1:]))


class Propagator:
    """Stepper for eq. (1): explicit time, state and rate; :meth:`step` advances a block.

    Parameters
    ----------
    params
        Suspension, damping and base motion.
    dt
        Sample step (s); at least 8 samples per period of the fastest mode.
    state0
        Initial case-frame state ``(x, y, ẋ, ẏ)``.
    t0
        Initial time (s).
    omega_z0
        Ωz at ``t0`` (rad/s): the first sample of the piecewise-linear profile.
    phi0
        Case rotation angle at ``t0`` (rad).
    drive
        Sinusoidal external force per unit mass, or ``None``.
    thermal
        Thermomechanical force noise (fluctuation–dissipation), or ``None``. It needs
        damping (undamped resonators are noise-free) and an ``rng``.
    rng
        Source of the thermal draws: a Generator, or a
        :class:`~vibrogyro_ros.core.gaussian.NormalStream` (one stream shared by the
        propagators of a run); required with ``thermal`` (no hidden seeds).
    rtol
        Target local relative error of the Magnus steps (``complex``/``general`` paths
        with varying Ωz); the ``inertial`` path and constant-Ωz blocks are exact.
    """

    def __init__(
        self,
        params: ResonatorParams,
        *,
        dt: float,
        state0: ArrayLike = (0.0, 0.0, 0.0, 0.0),
        t0: float = 0.0,
        omega_z0: float = 0.0,
        phi0: float = 0.0,
        drive: Drive | None = None,
        thermal: ThermalNoise | None = None,
        rng: NormalSource | None = None,
        rtol: float = 1e-13,
    ) -> None:
        self.params = params
        self.dt = params.check_sample_step(dt)
        self.drive = None if drive is None or drive.is_zero else drive
        self.rtol = float(rtol)
        if not (self.rtol > 0.0 and math.isfinite(self.rtol)):
            raise ValueError(f"rtol: must be a positive finite number, got {rtol!r}")
        self.t0 = float(t0)
        if not math.isfinite(self.t0):
            raise ValueError(f"t0: must be finite, got {t0!r}")
        self.state = check_state(state0)
        self.omega_z = float(params.check_rate(omega_z0, name="omega_z0"))
        self.phi = float(phi0)
        if not math.isfinite(self.phi):
            raise ValueError(f"phi0: must be finite, got {phi0!r}")
        self.thermal = thermal
        if thermal is not None and rng is None:
            raise ValueError("rng: a numpy.random.Generator is required with thermal noise")
        self.rng = None if rng is None else check_source(rng)
        self.n_samples = 0
        self.path: Path = self._select_path()
        # Per-rate memo of a constant block's exponential and noise root (see _memo).
        self._held: dict[tuple[str, float, float], FloatArray] = {}

    # -- public API --------------------------------------------------------------------

    @property
    def t(self) -> float:
        """Current time (s): ``t0 + n·dt`` (no accumulated round-off)."""
        return self.t0 + self.n_samples * self.dt

    def step(
        self,
        omega_z: ArrayLike,
        *,
        drive_error: ArrayLike | None = None,
        drive_error_hold: int = 1,
        drive_error_offset: int = 0,
    ) -> Block:
        """Advance by ``len(omega_z)`` samples; ``omega_z[k]`` is Ωz at ``t + (k+1)·dt``.

        ``drive_error`` (complex, one per sample) perturbs the drive over the step into
        each sample: ``F/m = f (1 + α) sin(ω t + p + β)`` is ``Im[f (1 + g) e^{i(ωt + p)}]``
        with ``g = (1 + α) e^{iβ} − 1``, held over the step and integrated exactly. It enters
        the linear system as an input, like the thermal noise, so a per-sample drive noise
        costs two products per sample, not a new propagator per value. With
        ``drive_error_hold`` = h, ``drive_error`` holds one value per h samples (⌈N/h⌉
        values, the last one possibly over fewer), each held over its samples: the same as
        repeating each value h times, without the per-sample array. ``drive_error_offset``
        = o (0 ≤ o < h) says the first hold began o samples before this step, so its value
        covers only the first h − o samples (⌈(N + o)/h⌉ values): a caller stepping in
        blocks that do not start on a hold passes the held values all the same.
        """
        w_new = self.params.check_rate(np.asarray(omega_z, dtype=np.float64).reshape(-1))
        n = int(w_new.shape[0])
        hold = check_int("drive_error_hold", drive_error_hold, 1)
        offset = check_int("drive_error_offset", drive_error_offset, 0)
        if offset >= hold:
            raise ValueError(
                f"drive_error_offset: must be < drive_error_hold ({hold}), got {offset!r}"
            )
        gain = self._check_drive_error(drive_error, -(-(n + offset) // hold))
        k = np.arange(self.n_samples + 1, self.n_samples + n + 1, dtype=np.float64)
        t = self.t0 + k * self.dt
        w = np.concatenate(([self.omega_z], w_new))
        phi = _cumulative_angle(self.phi, w, self.dt)
        nominal = drive_state = None
        if self.drive is not None:
            # e^{iωt} at the samples as (N, 2) reals, then rotated by 1 + g: the force and
            # the propagation share it.
            nominal = _unit_carrier(
                self.drive.omega, t0=self.t0, dt=self.dt, k0=self.n_samples + 1, n=n
            )
            drive_state = (
                nominal
                if gain is None
                else rotated_drive_state(nominal, gain, hold=hold, offset=offset)
            )
        if n == 0:
            state = np.empty((0, 4))
        elif self.path == "inertial":
            state = self._step_inertial(w, phi)
        elif self.path == "complex":
            state = self._step_complex(w, phi)
        else:
            state = self._step_general(
                w, gain=gain, hold=hold, offset=offset, nominal=nominal, drive_state=drive_state
            )
        if self.drive is not None and drive_state is not None:
            force = self.drive.force_at_state(drive_state)
        else:
            force = np.zeros((n, 2))
        if n:
            self.state = state[-1].copy()
            self.omega_z = float(w_new[-1])
            self.phi = float(phi[-1])
            self.n_samples += n
        return Block(t=t, state=state, omega_z=w_new, phi=phi, force=force)

    def _check_drive_error(self, drive_error: ArrayLike | None, n: int) -> ComplexArray | None:
        if drive_error is None:
            return None
        g = np.asarray(drive_error, dtype=np.complex128).reshape(-1)
        if g.shape[0] != n:
            raise ValueError(f"drive_error: needs one value per hold ({n}), got {g.shape[0]}")
        if self.drive is None:
            raise ValueError("drive_error: the propagator has no drive to perturb")
        # One sum over the real view: NaN and inf propagate (and absurd 1e308s overflow).
        if not math.isfinite(float(np.sum(g.view(np.float64)))):
            raise ValueError("drive_error: values must be finite (NaN or inf found)")
        return g

    def _memo(self, key: tuple[str, float, float], make: Callable[[], FloatArray]) -> FloatArray:
        """``make()`` once per key (kind, rate, slope), then the held result.

        A run at one constant rate reuses its step exponential and noise root in every
        block instead of rebuilding them (~0.2 ms a block, more than a short block's
        samples cost). A few keys at most are held.
        """
        value = self._held.get(key)
        if value is None:
            if len(self._held) >= 8:
                self._held.clear()
            value = make()
            value.setflags(write=False)
            self._held[key] = value
        return value

    # -- path selection ----------------------------------------------------------------

    def _select_path(self) -> Path:
        p = self.params
        simple = p.is_isotropic_stiffness and p.is_isotropic_damping and not p.has_base_extras
        if simple and self.drive is None:
            return "inertial" if p.c_xx == 0.0 else "complex"
        return "general"

    # -- inertial path: exact (13)/(25) --------------------------------------------------

    def _inertial_start(self) -> tuple[complex, complex]:
        x, y, vx, vy = self.state
        z0 = complex(x, y)
        rot = complex(math.cos(self.phi), math.sin(self.phi))
        zeta0 = rot * z0
        zeta_dot0 = rot * (complex(vx, vy) + 1j * self.omega_z * z0)
        return zeta0, zeta_dot0

    @staticmethod
    def _to_case(
        zr: FloatArray,
        zi: FloatArray,
        vr: FloatArray,
        vi: FloatArray,
        w: FloatArray,
        phi: FloatArray,
    ) -> FloatArray:
        """Case-frame state from the inertial ζ = zr + i zi, ζ̇ = vr + i vi (real arithmetic).

        z = e^{-iφ} ζ and ż = e^{-iφ} ζ̇ − iΩz z, written out in reals straight into the
        output columns: complex temporaries cost more than the one sin/cos pair needed.
        """
        c = np.cos(phi)
        sn = np.sin(phi)
        # Columns stored contiguously (the (N, 4) result is a Fortran-ordered view):
        # strided column writes cost more than the arithmetic.
        out = np.empty((4, phi.shape[0]))
        x, y, vx, vy = out
        np.multiply(c, zr, out=x)
        x += sn * zi
        np.multiply(c, zi, out=y)
        y -= sn * zr
        np.multiply(c, vr, out=vx)
        vx += sn * vi
        vx += w * y
        np.multiply(c, vi, out=vy)
        vy -= sn * vr
        vy -= w * x
        state: FloatArray = out.T
        return state

    def _step_inertial(self, w: FloatArray, phi: FloatArray) -> FloatArray:
        wn = self.params.omega_n
        zeta0, zeta_dot0 = self._inertial_start()
        table = _harmonic_table(wn, self.dt, int(w.shape[0] - 1))
        # ζ = ζ0 cos ωnτ + ζ̇0/ωn sin ωnτ and its derivative, in reals: one (4×2)(2×N)
        # product instead of twelve element-wise passes.
        a, b = zeta_dot0 / wn, zeta0 * wn
        coef = np.array(
            [
                [zeta0.real, a.real],
                [zeta0.imag, a.imag],
                [zeta_dot0.real, -b.real],
                [zeta_dot0.imag, -b.imag],
            ]
        )
        zr, zi, vr, vi = coef @ table
        return self._to_case(zr, zi, vr, vi, w[1:], phi)

    # -- complex path: isotropic damping, Magnus-4 in the inertial frame ----------------

    def _complex_steps(self, w: FloatArray, sub: int) -> tuple[ComplexArray, ...]:
        """``(−sh, T − a, T + a, R, e^{−iΔφ})`` per step: each Magnus-4 propagator in 4 numbers.

        For ``A = [[0, 1], [−κ, −ε]]`` with ``κ = ωn² − iεΩz`` the exponent is
        ``Ω = (h/2)(A1 + A2) + (√3 h²/12)[A2, A1]`` (Gauss nodes 1, 2); with ``μ = tr Ω / 2
        = −hε/2``, ``a = Ω00 − μ`` and ``u = det(μI − Ω)`` its exponential is
        ``M = e^μ (C(u) I + S(u)(Ω − μI))``, ``C(u) = cosh √u``, ``S(u) = sinh √u / √u``.
        So ``M = sh [[T + a, h], [Ω10, T − a]]`` with ``sh = e^μ S``, ``T = C/S``, and
        ``det M = e^{−hε}``: the recurrence of :meth:`_step_complex` needs only ``sh``,
        ``T ∓ a`` and ``R = 1/sh``. In reals, with ``g`` the rate change over the step:
        ``a = hε/2 − i c g`` and ``u = h²ε²/4 − h²ωn² − c² g² + i h² ε Ω̄z`` (``c = √3 h²/12``).
        Ωz enters ``u`` only through small terms, so ``sh``, ``T``, ``R`` are Taylor series
        about the rate-free ``u0`` (cached), exact to rounding after a few terms.
        """
        wn2 = self.params.omega_n**2
        eps = self.params.c_xx
        h = self.dt / sub
        w0, w1 = w[:-1], w[1:]
        if sub > 1:
            frac = np.arange(sub, dtype=np.float64) / sub
            step = (w1 - w0)[:, None]
            w_lo = (w0[:, None] + step * frac[None, :]).reshape(-1)
            w_hi = (w0[:, None] + step * (frac + 1.0 / sub)[None, :]).reshape(-1)
            w0, w1 = w_lo, w_hi
        n = w0.shape[0]
        cc = _SQRT3 * h * h / 12.0
        cg = (cc * eps * (_GL2 - _GL1)) * (w1 - w0)
        du = np.empty(n, dtype=np.complex128)
        np.multiply(cg, cg, out=du.real)
        np.negative(du.real, out=du.real)
        np.add(w0, w1, out=du.imag)
        du.imag *= 0.5 * h * h * eps
        u0 = complex(0.25 * (h * eps) ** 2 - h * h * wn2, 0.0)
        e = math.exp(-0.5 * h * eps)
        half = 0.5 * h * eps
        radius = float(np.max(np.abs(du.real)) + np.max(np.abs(du.imag))) if n else 0.0
        series = _magnus_series(u0, e) if abs(u0) <= _SERIES_MAX_U0 else None
        terms = _series_terms(series, radius) if series is not None else None
        if series is not None and terms is not None:
            # −sh directly (negated coefficients): the recurrence needs −sh r.
            neg_sh = _horner(-series[0][:terms], du)
            tt = _horner(series[1][:terms], du)
            rr = _horner(series[2][:terms], du)
        else:
            # Heavy damping (|u0| > 4, far from u = 0): direct complex functions.
            root = np.sqrt(du + u0)
            safe = np.where(root == 0.0, 1.0, root)
            sh = np.asarray(e * np.where(root == 0.0, 1.0, np.sinh(root) / safe), np.complex128)
            tt = np.cosh(root) * e / sh
            rr = 1.0 / sh
            neg_sh = -sh
        t_minus = tt - half
        t_minus.imag += cg
        tt += half
        tt.imag -= cg
        # The case's turn over each step, h·(Ω0 + Ω1)/2, from the sum already in Im du.
        return neg_sh, t_minus, tt, rr, unit_turn(du.imag * (1.0 / (h * eps)))

    def _complex_noise(self, w: FloatArray, n: int) -> tuple[ComplexArray, ComplexArray] | None:
        """Per-sample thermal noise increments of ``(ζ, ζ̇)`` for this block, or ``None``.

        Isotropic white force noise is invariant under rotation, so in the inertial frame it
        is the same circular white noise; its covariance over a step uses the block's mean
        rate in ``A`` (the rate enters only through the small ``iεΩz`` term).
        """
        if self.thermal is None or self.rng is None or self.params.c_xx == 0.0:
            return None
        eps = self.params.c_xx
        kappa = self.params.omega_n**2 - 1j * eps * float(np.mean(w))
        a = np.array([[0.0, 1.0], [-kappa, -eps]], dtype=np.complex128)
        b = np.array([[0.0], [1.0]], dtype=np.complex128)
        # w = wx + i wy with independent axes: E[w w*] = 2 S, S the two-sided level.
        density = np.array([[2.0 * self.thermal.two_sided_density(eps)]], dtype=np.complex128)
        scale = np.array([self.params.omega_n, 1.0])
        root = _sqrt_psd(noise_covariance(a, b, density, self.dt, scale=scale))
        g = draw_normal(self.rng, (n, 4))
        u0 = (g[:, 0] + 1j * g[:, 1]) * math.sqrt(0.5)
        u1 = (g[:, 2] + 1j * g[:, 3]) * math.sqrt(0.5)
        return root[0, 0] * u0 + root[0, 1] * u1, root[1, 0] * u0 + root[1, 1] * u1

    def _step_complex(self, w: FloatArray, phi: FloatArray) -> FloatArray:
        """Magnus-4 steps as a three-term recurrence for the case-frame ``q = x + iy`` alone.

        In the inertial frame, with ``M_k = sh_k [[T_k + a_k, h], [·, T_k − a_k]]`` and
        ``det M_k = e^{−hε}``, eliminating ζ̇ gives ``ζ[k+2] = α_k ζ[k+1] − β_k ζ[k]`` with
        ``α_k = sh_{k+1}(T_{k+1} + a_{k+1} + T_k − a_k)`` and ``β_k = e^{−hε} sh_{k+1} R_k``.
        With ``q = e^{−iφ} ζ`` and ``r_k = e^{−iΔφ_k}`` (the case turn over step k) the same
        recurrence reads ``q[k+2] = α_k r_{k+1} q[k+1] − β_k r_{k+1} r_k q[k]``: the frame
        rotation costs two products per sample instead of a sin/cos pair of φ. It is solved in
        one compiled pass; then ``e^{−iφ} ζ̇[k+1] = ((T_k − a_k) q[k+1] − e^{−hε} R_k r_k q[k])/h``
        and the case velocity is that minus ``iΩz q``.
        Thermal increments are circular white noise, so their rotation into the case frame
        has the same law: they are drawn there directly and enter the right-hand side.
        """
        x0, y0, vx0, vy0 = self.state
        q0 = complex(x0, y0)
        big_v0 = complex(vx0, vy0) + 1j * self.omega_z * q0  # e^{−iφ} ζ̇ at the start
        n = int(w.shape[0] - 1)
        noise = self._complex_noise(w, n)
        if np.all(w == w[0]):
            sub = 1
        else:
            dwdt = float(np.max(np.abs(np.diff(w)))) / self.dt
            # Magnus-4 local error ~ h^5 |A|² ε |Ω̇z| / 720 (nested commutators of A with
            # its rate-dependent part), |A|² ~ ωn² + ε² in the balanced state.
            eps = self.params.c_xx
            sub = self._substeps(scale=(self.params.omega_n**2 + eps * eps) * eps * dwdt)
        neg_sh, t_minus, t_plus, rr, turn = self._complex_steps(w, sub)
        h = self.dt / sub
        decay = math.exp(-h * self.params.c_xx)
        f0: ComplexArray | None = None
        f1: ComplexArray | None = None
        if noise is not None:
            if sub == 1:
                f0, f1 = noise
            else:  # noise enters once per sample, at the last sub-step of each sample
                f0 = np.zeros(n * sub, dtype=np.complex128)
                f1 = np.zeros(n * sub, dtype=np.complex128)
                f0[sub - 1 :: sub], f1[sub - 1 :: sub] = noise
        m = neg_sh.shape[0]
        band = np.empty((3, m), dtype=np.complex128, order="F")
        # −sh_{k+1} r_{k+1}, shared by −α' and β'; −e^{−hε} R_k r_k, shared by β' and ζ̇.
        neg = neg_sh[1:] * turn[1:]
        r_turn = rr * turn
        r_turn *= -decay
        alpha = t_plus[1:] + t_minus[:-1]
        np.multiply(alpha, neg, out=band[1, :-1])
        np.multiply(r_turn[1:-1], neg[1:], out=band[2, :-2])
        beta0 = complex(r_turn[0]) * complex(neg[0]) if m > 1 else 0j
        q1 = complex(-turn[0] * neg_sh[0] * (t_plus[0] * q0 + h * big_v0))
        rhs = None
        if f0 is not None and f1 is not None:
            q1 += complex(f0[0])
            rhs = t_minus[:-1] * f0[:-1]
            rhs -= h * f1[:-1]
            rhs *= neg
            rhs += f0[1:]
        q = _solve_banded_three_term(band, z0=q0, z1=q1, beta0=beta0, rhs=rhs)
        last = slice(sub - 1, None, sub)
        qs = q[last]
        prev = q[sub - 2 :: sub] if sub > 1 else np.concatenate(([q0], q[:-1]))
        v = qs - f0[last] if f0 is not None else qs.copy()
        v *= t_minus[last]
        prev *= r_turn[last]  # prev is a fresh array or a view of q off the output samples
        v += prev
        v *= 1.0 / h
        if f1 is not None:
            v += f1[last]
        # Columns written contiguously (the (N, 4) result is a Fortran-ordered view, as on
        # the inertial path): strided column writes cost more than the arithmetic.
        out = np.empty((4, qs.shape[0]))
        out[0] = qs.real
        out[1] = qs.imag
        wz = w[1:]
        # Case velocity = e^{−iφ} ζ̇ − iΩz q.
        np.multiply(wz, out[1], out=out[2])
        out[2] += v.real
        np.multiply(wz, out[0], out=out[3])
        np.subtract(v.imag, out[3], out=out[3])
        state: FloatArray = out.T
        return state

    def _substeps(self, *, scale: float) -> int:
        """Sub-steps per sample so that ``h^5 · scale / 720 <= rtol`` (relative)."""
        if scale <= 0.0:
            return 1
        h = self.dt
        err = h**5 * scale / 720.0
        if err <= self.rtol:
            return 1
        return min(64, int(math.ceil((err / self.rtol) ** 0.25)))

    # -- general path: case frame, augmented, exact or Magnus-4 --------------------------

    def _general_layout(self) -> tuple[int, bool, bool]:
        p = self.params
        has_drive = self.drive is not None
        has_const = p.accel_x != 0.0 or p.accel_y != 0.0
        d = 4 + (2 if has_drive else 0) + (1 if has_const else 0)
        return d, has_drive, has_const

    def _general_matrix(self, wz: FloatArray, wz_dot: FloatArray) -> FloatArray:
        """System matrices ``A`` (shape ``(len(wz), d, d)``) at the given Ωz, Ω̇z."""
        p = self.params
        d, has_drive, has_const = self._general_layout()
        n = wz.shape[0]
        a = np.zeros((n, d, d))
        a[:, 0, 2] = 1.0
        a[:, 1, 3] = 1.0
        cross = p.k_xy + p.omega_x * p.omega_y
        wz2 = wz * wz
        a[:, 2, 0] = -(p.k_xx - p.omega_y**2) + wz2
        a[:, 2, 1] = -cross + wz_dot
        a[:, 2, 2] = -p.c_xx
        a[:, 2, 3] = -p.c_xy + 2.0 * wz
        a[:, 3, 0] = -cross - wz_dot
        a[:, 3, 1] = -(p.k_yy - p.omega_x**2) + wz2
        a[:, 3, 2] = -p.c_xy - 2.0 * wz
        a[:, 3, 3] = -p.c_yy
        col = 4
        if has_drive:
            dr = self.drive
            assert dr is not None
            # a sin(ωt + p) = a sin p · cos ωt + a cos p · sin ωt; states c = cos ωt, s = sin ωt.
            a[:, 2, col] = dr.amp_x * math.sin(dr.phase_x)
            a[:, 2, col + 1] = dr.amp_x * math.cos(dr.phase_x)
            a[:, 3, col] = dr.amp_y * math.sin(dr.phase_y)
            a[:, 3, col + 1] = dr.amp_y * math.cos(dr.phase_y)
            a[:, col, col + 1] = -dr.omega
            a[:, col + 1, col] = dr.omega
            col += 2
        if has_const:
            a[:, 2, col] = -p.accel_x
            a[:, 3, col] = -p.accel_y
        return a

    def _scale(self) -> FloatArray:
        """Balancing of the augmented state: positions ×ωmax, everything else ×1."""
        d = self._general_layout()[0]
        scale = np.ones(d)
        scale[:2] = self.params.omega_max
        return scale

    def _general_start(self) -> FloatArray:
        d, has_drive, has_const = self._general_layout()
        q0 = np.zeros(d)
        q0[:4] = self.state
        col = 4
        if has_drive:
            assert self.drive is not None
            # Re-seeded from the exact clock each block, so the drive phase never drifts.
            q0[col] = math.cos(self.drive.omega * self.t)
            q0[col + 1] = math.sin(self.drive.omega * self.t)
            col += 2
        if has_const:
            q0[col] = 1.0
        return q0

    def _general_noise(self, w: FloatArray, n: int) -> tuple[FloatArray, FloatArray] | None:
        """Thermal noise of the physical state: white draws (N, 4) and their mixing root.

        The increments are ``draws @ root.T`` (exact covariance over a step); ``None``
        when there is no thermal noise.
        """
        p = self.params
        if self.thermal is None or self.rng is None or (p.c_xx == 0.0 and p.c_yy == 0.0):
            return None
        # np.mean's own sum and division, without its per-call overhead (asked per block).
        mean = float(np.add.reduce(w)) / w.shape[0]
        slope = float(w[-1] - w[0]) / (self.dt * max(1, w.shape[0] - 1))
        root = self._memo(("noise", mean, slope), lambda: self._noise_root(mean, slope))
        return draw_normal(self.rng, (n, 4)), root

    def _constant_step(self, rate: float) -> FloatArray:
        """Exact one-sample exponential of the augmented system at a constant rate."""
        a = self._general_matrix(np.array([rate]), np.zeros(1))
        m: FloatArray = expm_batched(a * self.dt, scale=self._scale())[0]
        return m

    def _noise_root(self, mean: float, slope: float) -> FloatArray:
        """Root of the thermal increment's exact covariance over one step (4×4)."""
        p = self.params
        assert self.thermal is not None
        a = self._general_matrix(np.array([mean]), np.array([slope]))[0][:4, :4]
        b = np.zeros((4, 2))
        b[2, 0] = b[3, 1] = 1.0
        # Fluctuation–dissipation with a damping matrix: covariance density 2 k_B T C / m.
        damping = np.array([[p.c_xx, p.c_xy], [p.c_xy, p.c_yy]])
        density = self.thermal.two_sided_density(1.0) * damping
        root: FloatArray = _sqrt_psd(
            noise_covariance(a, b, density, self.dt, scale=self._scale()[:4])
        ).real
        return root

    def _drive_input(
        self, m: NDArray[Any], gain: ComplexArray, start: ComplexArray
    ) -> tuple[FloatArray, FloatArray]:
        """Drive-error input of each step as ``(draw-like columns (N, 2), mixing (4, 2))``.

        A drive with gain ``1 + g`` adds ``Im[f g e^{i(ωt+p)}]``, i.e. the nominal drive at
        the rotated drive state ``Re/Im[g (cos ωt_j + i sin ωt_j)]``; the increment over step
        ``j`` is the exponential's drive block ``m[:4, drive]`` applied to it.
        """
        col = 4
        rotated = gain * start
        return rotated.view(np.float64).reshape(-1, 2), m[..., :4, col : col + 2]

    def _filter_constant_block(
        self,
        m: NDArray[Any],
        q0: FloatArray,
        *,
        noise: tuple[FloatArray, FloatArray] | None,
        drive_state: FloatArray | None,
    ) -> FloatArray:
        """A constant-rate block with a drive or random inputs: one blocked filter pass.

        The deterministic response rides in the same pass as inputs of the physical 4×4
        block instead of matrix powers of the augmented one: the initial state
        (``m[:4, :4] q0`` at the first step), the drive and the constant state
        (``m[:4, const]`` at every step). The drive of step ``j`` is the exponential's
        drive block ``m[:4, drive]`` applied to the oscillator at the step's start,
        ``(1 + g_j) e^{iωt_{j−1}}``; that is the sample's drive state ``(1 + g_j) e^{iωt_j}``
        turned back by ``e^{−iωdt}``, a fixed 2×2 rotation folded into the mixing matrix, so
        the one drive-state array serves the force and the propagation.
        """
        _, has_drive, has_const = self._general_layout()
        pairs: list[tuple[FloatArray, FloatArray]] = []
        if noise is not None:
            pairs.append(noise)
        col = 4
        if has_drive and drive_state is not None and self.drive is not None:
            psi = self.drive.omega * self.dt
            back = np.array([[math.cos(psi), math.sin(psi)], [-math.sin(psi), math.cos(psi)]])
            pairs.append((drive_state, m[:4, col : col + 2] @ back))
            col += 2
        every = m[:4, col] if has_const else None
        # Called with thermal noise or a drive: never empty.
        head, head_mix = pairs[0]
        return filter_constant(
            m[:4, :4], head, mix=head_mix, more=pairs[1:], first=m[:4, :4] @ q0[:4], every=every
        )

    def _magnus_steps_direct(self, lo: FloatArray, sl: FloatArray, h: float) -> FloatArray:
        """Magnus-4 step propagators for steps starting at rate ``lo`` with slope ``sl``."""
        dw = sl * h
        a1 = self._general_matrix(lo + _GL1 * dw, sl)
        a2 = self._general_matrix(lo + _GL2 * dw, sl)
        comm = np.matmul(a2, a1) - np.matmul(a1, a2)
        omega = 0.5 * h * (a1 + a2) + (_SQRT3 * h * h / 12.0) * comm
        steps: FloatArray = expm_batched(omega, scale=self._scale())
        return steps

    def _magnus_steps(self, lo: FloatArray, sl: FloatArray, h: float) -> FloatArray:
        """:meth:`_magnus_steps_direct` for many steps, by Chebyshev interpolation.

        Each step propagator is an entire function of its start rate and slope, and over
        a block those vary by a tiny fraction of ωn·h (the rate enters ``A h`` as
        ``2Ωz h`` against ``ωn h``): a tensor Chebyshev interpolant over the block's range,
        fitted on (degree + 1)² exact exponentials, reproduces them to rounding, and
        evaluating it is one GEMM, where 12 batched d×d products per step cost ~3 µs a
        step. Degrees 4 × 2, then 8 × 4, are tried against exact exponentials at spread-out
        steps; a block that both miss by more than 1e-14 (relative, balanced) is computed
        exactly.
        """
        n = int(lo.shape[0])
        if n < _INTERP_MIN_STEPS:
            return self._magnus_steps_direct(lo, sl, h)
        ranges = ((float(np.min(lo)), float(np.max(lo))), (float(np.min(sl)), float(np.max(sl))))
        check = np.unique(np.linspace(0, n - 1, _INTERP_CHECKS).round().astype(np.intp))
        exact = self._magnus_steps_direct(lo[check], sl[check], h)
        bal = self._scale()
        weight = bal[None, :, None] / bal[None, None, :]
        tol = 1e-14 * max(1.0, float(np.max(np.abs(exact * weight))))
        for wanted in _INTERP_DEGREES:
            # One node for a variable that does not vary (a constant slope is common).
            degrees = (
                wanted[0] if ranges[0][1] > ranges[0][0] else 0,
                wanted[1] if ranges[1][1] > ranges[1][0] else 0,
            )
            coef = self._chebyshev_fit(degrees, ranges, h)
            trial = _chebyshev_eval(coef, degrees, ranges, lo[check], sl[check])
            if float(np.max(np.abs((trial - exact) * weight))) <= tol:
                return _chebyshev_eval(coef, degrees, ranges, lo, sl)
        return self._magnus_steps_direct(lo, sl, h)

    def _chebyshev_fit(
        self,
        degrees: tuple[int, int],
        ranges: tuple[tuple[float, float], tuple[float, float]],
        h: float,
    ) -> FloatArray:
        """Tensor Chebyshev coefficients ``(P, d, d)`` of the step propagators."""
        nodes = [_chebyshev_nodes(deg, *r) for deg, r in zip(degrees, ranges, strict=True)]
        grid_a, grid_b = np.meshgrid(nodes[0], nodes[1], indexing="ij")
        at_nodes = self._magnus_steps_direct(grid_a.reshape(-1), grid_b.reshape(-1), h)
        d = at_nodes.shape[-1]
        values = at_nodes.reshape(degrees[0] + 1, degrees[1] + 1, d * d)
        inv = [
            np.linalg.inv(_chebyshev_basis(x, deg, r))
            for x, deg, r in zip(nodes, degrees, ranges, strict=True)
        ]
        coef: FloatArray = np.einsum("ia,jb,abk->ijk", inv[0], inv[1], values)
        return coef.reshape(-1, d, d)

    def _step_general(
        self,
        w: FloatArray,
        *,
        gain: ComplexArray | None = None,
        hold: int = 1,
        offset: int = 0,
        nominal: FloatArray | None = None,
        drive_state: FloatArray | None = None,
    ) -> FloatArray:
        q0 = self._general_start()
        n = int(w.shape[0] - 1)
        noise = self._general_noise(w, n)
        if np.all(w == w[0]):
            m = self._memo(("step", float(w[0]), 0.0), lambda: self._constant_step(float(w[0])))
            if noise is None and drive_state is None:
                q: NDArray[Any] = scan_constant(m, q0, n)
                return np.ascontiguousarray(q[:, :4])
            return self._filter_constant_block(m, q0, noise=noise, drive_state=drive_state)
        else:
            w0, w1 = w[:-1], w[1:]
            slope = (w1 - w0) / self.dt
            wmax = float(np.max(np.abs(w)))
            scale = (self.params.omega_max**2 + wmax**2) * 2.0 * float(np.max(np.abs(slope)))
            sub = self._substeps(scale=scale)
            h = self.dt / sub
            frac = np.arange(sub, dtype=np.float64) / sub
            lo = (w0[:, None] + (w1 - w0)[:, None] * frac[None, :]).reshape(-1)
            sl = np.repeat(slope, sub)
            steps = self._magnus_steps(lo, sl, h)
            if noise is None and gain is None:
                q = scan_linear(steps, q0)
            else:
                fine = np.zeros((n * sub, q0.shape[0]))
                if noise is not None:
                    fine[sub - 1 :: sub, :4] = noise[0] @ noise[1].T
                if gain is not None and nominal is not None and self.drive is not None:
                    # Sub-step starts: e^{iωt} at each sample's start, advanced by ωh.
                    offsets = np.exp(1j * self.drive.omega * h * (np.arange(sub) - sub))
                    fine_start = (nominal.view(np.complex128)[:, :1] * offsets[None, :]).reshape(-1)
                    per_sample = gain if hold == 1 else np.repeat(gain, hold)[offset : offset + n]
                    dcols, dmix = self._drive_input(steps, np.repeat(per_sample, sub), fine_start)
                    fine[:, :4] += np.einsum("kab,kb->ka", dmix, dcols)
                q = scan_affine(steps, fine, q0)
            if sub > 1:
                q = q[sub - 1 :: sub]
        return np.ascontiguousarray(q[:, :4])


def simulate(
    params: ResonatorParams,
    *,
    t: ArrayLike,
    omega_z: ArrayLike,
    state0: ArrayLike,
    drive: Drive | None = None,
    phi0: float = 0.0,
) -> Block:
    """Simulate on a uniform time grid ``t`` with Ωz sampled on the same grid.

    The returned block includes the initial sample at ``t[0]``.
    """
    tt = check_time_grid(t)
    w = params.check_rate(np.asarray(omega_z, dtype=np.float64).reshape(-1))
    if w.shape != tt.shape:
        raise ValueError(f"omega_z: needs one sample per time ({tt.size}), got {w.size}")
    if tt.size > 1:
        steps = np.diff(tt)
        dt = float(tt[-1] - tt[0]) / (tt.size - 1)
        if float(np.max(np.abs(steps - dt))) > 1e-9 * dt:
            raise ValueError("t: time grid must be uniform (use Propagator for other grids)")
    else:
        dt = params.check_sample_step(2.0 * math.pi / params.omega_max / 16.0)
    prop = Propagator(
        params, dt=dt, state0=state0, t0=float(tt[0]), omega_z0=float(w[0]), phi0=phi0, drive=drive
    )
    blk = prop.step(w[1:])
    s0 = check_state(state0)
    f0 = drive.force(tt[:1]) if drive is not None else np.zeros((1, 2))
    return Block(
        t=np.concatenate((tt[:1], blk.t)),
        state=np.vstack((s0[None, :], blk.state)),
        omega_z=w,
        phi=np.concatenate(([phi0], blk.phi)),
        force=np.vstack((f0, blk.force)),
    )
