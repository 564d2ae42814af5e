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
    Ωz is constant over the step), computed in closed form for the 2×2 system.
``general``
    Everything else (anisotropic suspension, cross-damping, drive, Ωx, Ωy, W) in the case
    frame, on the state augmented with the drive oscillator (cos ωt, sin ωt) and a constant
    (for W), so the system is homogeneous and linear. Blocks with constant Ωz use the
    exact matrix exponential of the constant system (the modal solution); blocks with
    varying Ωz use fourth-order Magnus steps, sub-stepped to keep the a-priori local error
    below ``rtol``.

The per-step propagators are computed vectorized and the linear recurrence
``q[n+1] = M[n] q[n]`` is solved with a two-level chunked scan (O(√N) Python iterations on
O(√N)-long numpy arrays), so nothing loops per sample in Python.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache
from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from vibrogyro_ros.core.params import (
    Drive,
    ResonatorParams,
    ThermalNoise,
    check_state,
    check_time_grid,
)

Path = Literal["inertial", "complex", "general"]

FloatArray = NDArray[np.float64]
ComplexArray = NDArray[np.complex128]

_SQRT3 = math.sqrt(3.0)
#: Gauss–Legendre nodes on [0, 1] for the fourth-order Magnus exponent.
_GL1 = 0.5 - _SQRT3 / 6.0
_GL2 = 0.5 + _SQRT3 / 6.0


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
    n, d, _ = m.shape
    dtype = np.result_type(m, q0)
    if n == 0:
        return np.empty((0, d), dtype=dtype)
    length = _chunk_len(n)
    chunks = -(-n // length)
    pad = chunks * length - n
    if pad:
        eye = np.broadcast_to(np.eye(d, dtype=dtype), (pad, d, d))
        m = np.concatenate([m, eye], axis=0)
    mr = m.reshape(chunks, length, d, d)
    prod = np.empty((chunks, length, d, d), dtype=dtype)
    prod[:, 0] = mr[:, 0]
    for j in range(1, length):
        np.matmul(mr[:, j], prod[:, j - 1], out=prod[:, j])
    starts = np.empty((chunks, d), dtype=dtype)
    s = np.asarray(q0, dtype=dtype)
    last = prod[:, -1]
    for c in range(chunks):
        starts[c] = s
        s = last[c] @ s
    out: NDArray[np.generic] = np.einsum("cjab,cb->cja", prod, starts)
    return out.reshape(chunks * length, d)[:n]


def _powers_and_starts(
    m: NDArray[Any], q0: NDArray[Any], *, length: int, chunks: int, tails: NDArray[Any] | None
) -> tuple[NDArray[Any], NDArray[Any]]:
    """``m^1..m^L`` and the chunk starts ``s_c = m^L s_{c-1} (+ tails[c-1])``, ``s_0 = q0``."""
    d = m.shape[0]
    dtype = np.result_type(m, q0) if tails is None else np.result_type(m, q0, tails)
    powers = np.empty((length, d, d), dtype=dtype)
    powers[0] = m
    for j in range(1, length):
        powers[j] = m @ powers[j - 1]
    starts = np.empty((chunks, d), dtype=dtype)
    s = np.asarray(q0, dtype=dtype)
    for c in range(chunks):
        starts[c] = s
        s = powers[-1] @ s
        if tails is not None:
            s = s + tails[c]
    return powers, starts


def scan_constant(m: NDArray[np.generic], q0: NDArray[np.generic], n: int) -> NDArray[np.generic]:
    """Solve ``q[k+1] = m @ q[k]`` with one constant matrix; return ``q[1..n]``, (n, d)."""
    d = m.shape[0]
    if n == 0:
        return np.empty((0, d), dtype=np.result_type(m, q0))
    length = min(n, _chunk_len(n))
    chunks = -(-n // length)
    powers, starts = _powers_and_starts(m, q0, length=length, chunks=chunks, tails=None)
    out: NDArray[np.generic] = np.einsum("jab,cb->cja", powers, starts)
    return out.reshape(chunks * length, d)[:n]


def scan_2x2(
    m00: ComplexArray,
    m01: ComplexArray,
    m10: ComplexArray,
    m11: ComplexArray,
    *,
    q0: tuple[complex, complex],
    add: tuple[ComplexArray, ComplexArray] | None = None,
    length: int = 16,
) -> tuple[ComplexArray, ComplexArray]:
    """:func:`scan_linear` for 2×2 complex matrices given entry-wise (the hot path).

    Solves ``q[k+1] = M[k] q[k] (+ add[k])``. Entry-wise products on contiguous ``(L, C)``
    arrays avoid numpy's slow stacked ``matmul`` for tiny matrices; the chunk totals
    (and, with ``add``, the chunks' particular solutions) are chained by recursion.
    """
    n = int(m00.shape[0])
    if n <= 2 * length:
        qa = np.empty(n, dtype=np.complex128)
        qb = np.empty(n, dtype=np.complex128)
        a, b = complex(q0[0]), complex(q0[1])
        for k in range(n):
            a, b = m00[k] * a + m01[k] * b, m10[k] * a + m11[k] * b
            if add is not None:
                a += add[0][k]
                b += add[1][k]
            qa[k] = a
            qb[k] = b
        return qa, qb
    chunks = -(-n // length)
    pad = chunks * length - n

    def lay(x: ComplexArray, fill: float) -> ComplexArray:
        if pad:
            x = np.concatenate([x, np.full(pad, fill, dtype=np.complex128)])
        return np.ascontiguousarray(x.reshape(chunks, length).T)

    x00, x01, x10, x11 = lay(m00, 1.0), lay(m01, 0.0), lay(m10, 0.0), lay(m11, 1.0)
    p00, p01, p10, p11 = (np.empty((length, chunks), dtype=np.complex128) for _ in range(4))
    p00[0], p01[0], p10[0], p11[0] = x00[0], x01[0], x10[0], x11[0]
    for j in range(1, length):
        a00, a01, a10, a11 = x00[j], x01[j], x10[j], x11[j]
        b00, b01, b10, b11 = p00[j - 1], p01[j - 1], p10[j - 1], p11[j - 1]
        p00[j] = a00 * b00 + a01 * b10
        p01[j] = a00 * b01 + a01 * b11
        p10[j] = a10 * b00 + a11 * b10
        p11[j] = a10 * b01 + a11 * b11
    chain: tuple[ComplexArray, ComplexArray] | None = None
    if add is not None:
        # Particular solution of each chunk from a zero start: v[j] = M[j] v[j-1] + n[j].
        n0, n1 = lay(add[0], 0.0), lay(add[1], 0.0)
        v0 = np.empty((length, chunks), dtype=np.complex128)
        v1 = np.empty((length, chunks), dtype=np.complex128)
        v0[0], v1[0] = n0[0], n1[0]
        for j in range(1, length):
            v0[j] = x00[j] * v0[j - 1] + x01[j] * v1[j - 1] + n0[j]
            v1[j] = x10[j] * v0[j - 1] + x11[j] * v1[j - 1] + n1[j]
        chain = (v0[-1], v1[-1])
    sa, sb = scan_2x2(p00[-1], p01[-1], p10[-1], p11[-1], q0=q0, add=chain, length=length)
    sa = np.concatenate(([q0[0]], sa[:-1]))[None, :]
    sb = np.concatenate(([q0[1]], sb[:-1]))[None, :]
    ra = p00 * sa + p01 * sb
    rb = p10 * sa + p11 * sb
    if add is not None:
        ra += v0
        rb += v1
    return ra.T.reshape(-1)[:n], rb.T.reshape(-1)[:n]


def scan_affine(
    m: NDArray[np.generic], add: NDArray[np.generic], q0: NDArray[np.generic]
) -> NDArray[np.generic]:
    """Solve ``q[k+1] = m[k] @ q[k] + add[k]``; return ``q[1..N]`` (via a homogeneous lift)."""
    n, d, _ = m.shape
    dtype = np.result_type(m, add, q0)
    lift = np.zeros((n, d + 1, d + 1), dtype=dtype)
    lift[:, :d, :d] = m
    lift[:, :d, d] = add
    lift[:, d, d] = 1.0
    q = scan_linear(lift, np.concatenate([np.asarray(q0, dtype=dtype), [1.0]]))
    return q[:, :d]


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
    out: NDArray[Any] = np.einsum("jab,cb->cja", powers, starts) + r
    return out.reshape(chunks * length, d)[:n]


def filter_constant(m: NDArray[Any], add: NDArray[Any]) -> NDArray[Any]:
    """Response ``y[k] = m @ y[k-1] + add[k]`` (``y[-1] = 0``) of a constant real ``m``.

    In the eigenbasis of ``m`` this is one first-order recursion per mode, run by
    ``scipy.signal.lfilter`` in C; a complex-conjugate pair of modes needs one complex
    filter (real input). Falls back to :func:`scan_affine_constant` when the eigenvectors
    are ill-conditioned (a defective or nearly defective ``m``).
    """
    from scipy.signal import lfilter

    d = add.shape[1]
    lam, vec = np.linalg.eig(m)
    if not np.all(np.isfinite(vec)) or np.linalg.cond(vec) > 1e6:
        return scan_affine_constant(m, add, np.zeros(d))
    inv = np.linalg.inv(vec)
    # One representative per mode: complex modes with Im λ > 0 (their conjugates are the
    # complex conjugate responses of the real input), and the real modes.
    modes: list[int] = []
    for i in range(d):
        li = complex(lam[i])
        if li.imag > 1e-12 * max(abs(li), 1e-300):
            partner = np.abs(lam - np.conj(li))
            partner[i] = np.inf
            if float(np.min(partner)) > 1e-9 * abs(li):
                return scan_affine_constant(m, add, np.zeros(d))
            modes.append(i)
        elif abs(li.imag) <= 1e-12 * max(abs(li), 1e-300):
            modes.append(i)
    w = inv[modes, :].T  # (d, k): input of each mode
    z = add @ w
    # Real responses side by side, mapped to the state by one product: a complex mode
    # contributes 2 Re(v y) = [Re y, Im y] @ [2 Re v; −2 Im v].
    cols: list[FloatArray] = []
    rows: list[FloatArray] = []
    for col, i in enumerate(modes):
        li = complex(lam[i])
        v = vec[:, i]
        if li.imag > 0.0:
            y = lfilter([1.0], [1.0, -li], z[:, col])
            cols += [y.real, y.imag]
            rows += [2.0 * v.real, -2.0 * v.imag]
        else:
            cols.append(lfilter([1.0], [1.0, -li.real], z[:, col].real))
            rows.append(v.real)
    out: NDArray[Any] = np.column_stack(cols) @ np.array(rows)
    return out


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
    nodes, weights = np.polynomial.legendre.leggauss(16)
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
    """A factor ``L`` with ``L Lᴴ = cov`` for a positive semi-definite ``cov``."""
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


def _entire_taylor(u0: complex, radius: float) -> tuple[list[complex], list[complex]]:
    """Taylor coefficients about ``u0`` of ``C(u) = cosh √u`` and ``S(u) = sinh √u / √u``.

    Both are entire: ``C = Σ u^k/(2k)!``, ``S = Σ u^k/(2k+1)!``, so the j-th coefficient is
    ``Σ_k binom(k, j) u0^(k−j) / (2k)!`` (resp. ``(2k+1)!``). Enough terms are returned for
    the truncation error within ``|u − u0| ≤ radius`` to be below 1e-18.
    """
    c_coef: list[complex] = []
    s_coef: list[complex] = []
    for j in range(24):
        cj = sj = 0j
        power = 1.0 + 0j  # u0^(k−j)
        for k in range(j, j + 40):
            term = math.comb(k, j) * power
            dc = term / math.factorial(2 * k)
            cj += dc
            sj += term / math.factorial(2 * k + 1)
            # |u0| < 1 here and (2k)! grows fast: a few terms reach rounding.
            if abs(dc) <= 1e-20 * max(abs(cj), 1e-300):
                break
            power *= u0
        c_coef.append(cj)
        s_coef.append(sj)
        if j >= 1 and (radius**j) * max(abs(cj), abs(sj)) < 1e-18:
            break
    return c_coef, s_coef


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
        Random generator for the noise; required with ``thermal`` (no hidden seeds).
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
        rng: np.random.Generator | None = None,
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
        self.rng = rng
        self.n_samples = 0
        self.path: Path = self._select_path()

    # -- public API --------------------------------------------------------------------

    @property
    def t(self) -> float:
        """Current time (s): ``t0 + n·dt`` (no accumulated round-off)."""
        return self.t0 + self.n_samples * self.dt

    def step(self, omega_z: ArrayLike) -> Block:
        """Advance by ``len(omega_z)`` samples; ``omega_z[k]`` is Ωz at ``t + (k+1)·dt``."""
        w_new = self.params.check_rate(np.asarray(omega_z, dtype=np.float64).reshape(-1))
        n = int(w_new.shape[0])
        k = np.arange(self.n_samples + 1, self.n_samples + n + 1, dtype=np.float64)
        t = self.t0 + k * self.dt
        w = np.concatenate(([self.omega_z], w_new))
        phi = _cumulative_angle(self.phi, w, self.dt)
        if n == 0:
            state = np.empty((0, 4))
        elif self.path == "inertial":
            state = self._step_inertial(w, phi)
        elif self.path == "complex":
            state = self._step_complex(w, phi)
        else:
            state = self._step_general(w, t)
        force = self.drive.force(t) if self.drive is not None else np.zeros((n, 2))
        if n:
            self.state = state[-1].copy()
            self.omega_z = float(w_new[-1])
            self.phi = float(phi[-1])
            self.n_samples += n
        return Block(t=t, state=state, omega_z=w_new, phi=phi, force=force)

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

    def _complex_matrices(self, w: FloatArray, sub: int) -> tuple[ComplexArray, ...]:
        """Entries ``(m00, m01, m10, m11)`` of the Magnus-4 step propagators.

        For ``A = [[0, 1], [−κ, −ε]]`` the exponent is
        ``Ω = (h/2)(A1 + A2) + (√3 h²/12)[A2, A1]``; with ``μ = tr Ω / 2`` and
        ``u = det(μI − Ω)`` ... its exponential is ``e^μ (C(u) I + S(u) (Ω − μI))`` with
        ``C(u) = cosh √u`` and ``S(u) = sinh √u / √u``, both entire in ``u``: their Taylor
        series (|u| ≤ (2π/8)² at the coarsest allowed step) is cheaper than complex
        sqrt/cosh/sinh and exact to rounding.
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
        mid = 0.5 * (w0 + w1)
        cc = _SQRT3 * h * h / 12.0
        # κ_i = ωn² − iεΩz(t_i) at the Gauss nodes, δ = κ2 − κ1 = −i g with g real:
        #   a − tr/2 = hε/2 − i cc g,   Ω10 = cl = −h ωn² + i (cc ε g + h ε mid),
        #   u = a² + h cl = h²ε²/4 − h²ωn² − cc² g² + i h² ε mid   (the g-terms of Im cancel).
        n = mid.shape[0]
        g = (eps * (_GL2 - _GL1)) * (w1 - w0)
        a = np.empty(n, dtype=np.complex128)
        a.real = 0.5 * h * eps
        a.imag = -cc * g
        cl = np.empty(n, dtype=np.complex128)
        cl.real = -h * wn2
        cl.imag = (cc * eps) * g + (h * eps) * mid
        # Expand C and S about the block's reference u0 (its mean rate): Ωz enters u only
        # through the small iεΩz h² term, so |u − u0| is tiny and few terms reach rounding.
        m_ref = float(np.mean(mid)) if n else 0.0
        u0 = complex(0.25 * (h * eps) ** 2 - h * h * wn2, h * h * eps * m_ref)
        du = np.empty(n, dtype=np.complex128)
        du.real = -((cc * g) ** 2)
        du.imag = (h * h * eps) * (mid - m_ref)
        dmax = float(np.max(np.abs(du))) if n else 0.0
        c_coef, s_coef = _entire_taylor(u0, dmax)
        # e^{tr/2} folded into the coefficients.
        e = math.exp(-0.5 * h * eps)
        c_coef = [e * c for c in c_coef]
        s_coef = [e * c for c in s_coef]
        ch = du * c_coef[-1] + c_coef[-2] if len(c_coef) > 1 else np.full(n, c_coef[0])
        sh = du * s_coef[-1] + s_coef[-2] if len(s_coef) > 1 else np.full(n, s_coef[0])
        for cj, sj in zip(c_coef[-3::-1], s_coef[-3::-1], strict=True):
            ch *= du
            ch += cj
            sh *= du
            sh += sj
        sa = sh * a
        return ch + sa, sh * h, sh * cl, ch - sa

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
        g = self.rng.standard_normal((n, 4))
        u0 = (g[:, 0] + 1j * g[:, 1]) * math.sqrt(0.5)
        u1 = (g[:, 2] + 1j * g[:, 3]) * math.sqrt(0.5)
        return root[0, 0] * u0 + root[0, 1] * u1, root[1, 0] * u0 + root[1, 1] * u1

    def _step_complex(self, w: FloatArray, phi: FloatArray) -> FloatArray:
        zeta0, zeta_dot0 = self._inertial_start()
        n = int(w.shape[0] - 1)
        noise = self._complex_noise(w, n)
        if np.all(w == w[0]):
            entries = self._complex_matrices(w[:2], 1)
            if noise is None:
                m = np.array(entries).reshape(2, 2)
                q = scan_constant(m, np.array([zeta0, zeta_dot0]), n).astype(np.complex128)
                qa, qb = q[:, 0], q[:, 1]
            else:
                full = tuple(np.full(n, e[0], dtype=np.complex128) for e in entries)
                qa, qb = scan_2x2(*full, q0=(zeta0, zeta_dot0), add=noise)
        else:
            dwdt = float(np.max(np.abs(np.diff(w)))) / self.dt
            # Magnus-4 local error ~ h^5 ωn² ε |Ω̇z| / 720 (nested commutators).
            sub = self._substeps(scale=self.params.omega_n**2 * self.params.c_xx * dwdt)
            mats = self._complex_matrices(w, sub)
            if noise is not None and sub > 1:
                # Noise enters once per sample, at the last sub-step of each sample.
                fine = [np.zeros(n * sub, dtype=np.complex128) for _ in range(2)]
                fine[0][sub - 1 :: sub] = noise[0]
                fine[1][sub - 1 :: sub] = noise[1]
                noise = (fine[0], fine[1])
            qa, qb = scan_2x2(*mats, q0=(zeta0, zeta_dot0), add=noise)
            if sub > 1:
                qa, qb = qa[sub - 1 :: sub], qb[sub - 1 :: sub]
        return self._to_case(qa.real, qa.imag, qb.real, qb.imag, w[1:], phi)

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

    def _general_noise(self, w: FloatArray, n: int) -> FloatArray | None:
        """Per-sample thermal noise increments of the augmented state, or ``None``."""
        p = self.params
        if self.thermal is None or self.rng is None or (p.c_xx == 0.0 and p.c_yy == 0.0):
            return None
        mean = float(np.mean(w))
        slope = float(w[-1] - w[0]) / (self.dt * max(1, w.shape[0] - 1))
        a = self._general_matrix(np.array([mean]), np.array([slope]))[0][:4, :4]
        b = np.zeros((4, 2))
        b[2, 0] = b[3, 1] = 1.0
        # Fluctuation–dissipation with a damping matrix: covariance density 2 k_B T C / m.
        damping = np.array([[p.c_xx, p.c_xy], [p.c_xy, p.c_yy]])
        density = self.thermal.two_sided_density(1.0) * damping
        root = _sqrt_psd(noise_covariance(a, b, density, self.dt, scale=self._scale()[:4])).real
        noise: FloatArray = self.rng.standard_normal((n, 4)) @ root.T
        return noise

    def _step_general(self, w: FloatArray, t: FloatArray) -> FloatArray:
        q0 = self._general_start()
        n = int(w.shape[0] - 1)
        noise = self._general_noise(w, n)
        if np.all(w == w[0]):
            a = self._general_matrix(w[:1], np.zeros(1))
            m = expm_batched(a * self.dt, scale=self._scale())[0]
            q: NDArray[Any] = scan_constant(m, q0, n)
            if noise is not None:
                # Linear: the noise response adds to the deterministic one, and the drive
                # and constant states receive none, so it lives in the physical 4×4 block.
                q[:, :4] += filter_constant(m[:4, :4], noise)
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
            dw = sl * h
            a1 = self._general_matrix(lo + _GL1 * dw, sl)
            a2 = self._general_matrix(lo + _GL2 * dw, sl)
            comm = np.matmul(a2, a1) - np.matmul(a1, a2)
            omega = 0.5 * h * (a1 + a2) + (_SQRT3 * h * h / 12.0) * comm
            steps = expm_batched(omega, scale=self._scale())
            if noise is None:
                q = scan_linear(steps, q0)
            else:
                fine = np.zeros((n * sub, q0.shape[0]))
                fine[sub - 1 :: sub, :4] = noise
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
