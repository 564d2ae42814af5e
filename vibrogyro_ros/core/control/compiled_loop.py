"""The compiled interval loop of :mod:`~vibrogyro_ros.core.control.kernel`, under numba.

Imported only through :func:`~vibrogyro_ros.core.control.kernel.compiled` (it needs numba:
an ``ImportError`` here means the numpy path). The packed layouts, :func:`pack`,
:func:`unpack` and every compiled function are in this one file on purpose: numba's disk
cache is invalidated by a change of the file a cached function is defined in, not of the
files its globals or callees come from. So nothing compiled here may come from another
module: :func:`_pattern` is a copy of
:func:`~vibrogyro_ros.core.control.whole_angle.pattern` (held to it by
``test/core/control/test_kernel.py``, as every function here is held to the method it
names).
"""

from __future__ import annotations

import cmath
import importlib
import math
from collections.abc import Callable
from typing import Any, TypeVar, cast

import numpy as np

from vibrogyro_ros.core.arrays import FloatArray
from vibrogyro_ros.core.control.controller import Controller
from vibrogyro_ros.core.control.forces import HeldForces
from vibrogyro_ros.core.control.loops import PhaseLockedLoop, PiLoop

MODE_DRIVE, MODE_FTR, MODE_WHOLE = 0, 1, 2

# The packed state (float64, :data:`N_STATE`): PLL; loop A (AGC or energy PI), loop B
# (rebalance in-phase PI), loop C (rebalance or whole-angle quadrature PI) as integral,
# output, saturated; drive; rebalance; whole angle; the held forces.
P_OMEGA, P_THETA, P_I1, P_I2, P_SAT = 0, 1, 2, 3, 4
A_PI, B_PI, C_PI = 5, 8, 11
D_AMP, D_PHASE, D_PERR, D_APPLIED = 14, 15, 16, 17
R_RATE, R_KXY, R_RES, R_ZXR, R_ZXI = 18, 19, 20, 21, 22
W_THETA, W_LEAD, W_PHASE, W_A, W_Q, W_RATE, W_STARTED = 23, 24, 25, 26, 27, 28, 29
H_OMEGA, H_THETA0, H_UXR, H_UXI, H_UYR, H_UYI = 30, 31, 32, 33, 34, 35
W_MID = 36
N_STATE = 37
# The constants (float64, :data:`N_CONST`): mode, interval, lead; PLL gains, centre and
# range; loops A, B, C as kp, ki, lo, hi, feed-forward; the amplitude set point, the
# drive's locked floor; the interval stepper's 2×2 (``s00, s11, k_xy, c_xx, c_yy, d01,
# d10``), the largest condition accepted, dt; the whole-angle force's middle (``T/2``).
G_MODE, G_T, G_LEAD = 0, 1, 2
G_PKP, G_PKI, G_PKII, G_PWC, G_PLO, G_PHI = 3, 4, 5, 6, 7, 8
GA, GB, GC = 9, 14, 19
G_SET, G_FLOOR = 24, 25
G_S00, G_S11, G_KXY, G_CXX, G_CYY, G_D01, G_D10, G_COND, G_DT = range(26, 35)
G_MID = 35
N_CONST = 36


def _pack_pi(loop: PiLoop, s: FloatArray, i: int, g: FloatArray, j: int) -> None:
    s[i], s[i + 1], s[i + 2] = loop.integral, loop.output, float(loop.saturated)
    g[j : j + 5] = (loop.gains.kp, loop.gains.ki, loop.lo, loop.hi, loop.feedforward)


def _unpack_pi(loop: PiLoop, s: list[float], i: int) -> None:
    loop.integral, loop.output, loop.saturated = s[i], s[i + 1], bool(s[i + 2])


def _pack_pll(pll: PhaseLockedLoop, s: FloatArray, g: FloatArray) -> None:
    s[P_OMEGA : P_SAT + 1] = (pll.omega, pll.theta, pll.i1, pll.i2, float(pll.saturated))
    g[G_PKP : G_PHI + 1] = (
        pll.gains.kp, pll.gains.ki, pll.gains.kii, pll.omega_center, pll.omega_lo, pll.omega_hi,
    )  # fmt: skip


def _unpack_pll(pll: PhaseLockedLoop, s: list[float]) -> None:
    pll.omega, pll.theta, pll.i1, pll.i2 = s[P_OMEGA], s[P_THETA], s[P_I1], s[P_I2]
    pll.saturated = bool(s[P_SAT])


def pack(controller: Controller, consts: FloatArray) -> FloatArray:
    """The controller's state as the kernel's array; its constants into ``consts``.

    (All but the interval stepper's, which :class:`IntervalBatch` fills.)
    """
    s = np.zeros(N_STATE)
    c = controller
    consts[G_T] = c.interval
    consts[G_LEAD] = c.interval - 0.5 * c.dt
    if c.whole is not None:
        w = c.whole
        consts[G_MODE] = MODE_WHOLE
        _pack_pll(w.pll, s, consts)
        _pack_pi(w.energy, s, A_PI, consts, GA)
        _pack_pi(w.quad, s, C_PI, consts, GC)
        consts[G_SET] = w.amplitude_set
        s[W_THETA : W_STARTED + 1] = (w.theta, w.lead, w.phase, w.a, w.q, w.rate, w.started)
        s[W_MID] = w.mid
        consts[G_MID] = 0.5 * c.interval
    else:
        d = c._drive()
        consts[G_MODE] = MODE_DRIVE if c.rebalance is None else MODE_FTR
        _pack_pll(d.pll, s, consts)
        _pack_pi(d.agc, s, A_PI, consts, GA)
        consts[G_SET], consts[G_FLOOR] = d.amplitude_set, d.locked_floor
        s[D_AMP : D_APPLIED + 1] = (d.amplitude, d.phase, d.phase_error, d.applied_phase)
        rb = c.rebalance
        if rb is not None:
            _pack_pi(rb.in_phase, s, B_PI, consts, GB)
            _pack_pi(rb.quadrature, s, C_PI, consts, GC)
            s[R_RATE : R_ZXI + 1] = (rb.rate, rb.k_xy, rb.residual, rb.zx.real, rb.zx.imag)
    h = c.held
    s[H_OMEGA : H_UYI + 1] = (h.omega, h.theta0, h.ux.real, h.ux.imag, h.uy.real, h.uy.imag)
    return s


def unpack(controller: Controller, state: FloatArray) -> None:
    """Write the kernel's state back into the controller's loops and held forces."""
    s: list[float] = state.tolist()
    c = controller
    if c.whole is not None:
        w = c.whole
        _unpack_pll(w.pll, s)
        _unpack_pi(w.energy, s, A_PI)
        _unpack_pi(w.quad, s, C_PI)
        w.theta, w.lead, w.phase, w.a, w.q, w.rate = s[W_THETA : W_RATE + 1]
        w.started = bool(s[W_STARTED])
        w.mid = s[W_MID]
    else:
        d = c._drive()
        _unpack_pll(d.pll, s)
        _unpack_pi(d.agc, s, A_PI)
        d.amplitude, d.phase, d.phase_error, d.applied_phase = s[D_AMP : D_APPLIED + 1]
        rb = c.rebalance
        if rb is not None:
            _unpack_pi(rb.in_phase, s, B_PI)
            _unpack_pi(rb.quadrature, s, C_PI)
            rb.rate, rb.k_xy, rb.residual = s[R_RATE], s[R_KXY], s[R_RES]
            rb.zx = complex(s[R_ZXR], s[R_ZXI])
    c.held = HeldForces(
        omega=s[H_OMEGA], theta0=s[H_THETA0], ux=complex(s[H_UXR], s[H_UXI]),
        uy=complex(s[H_UYR], s[H_UYI]),
    )  # fmt: skip


_numba = importlib.import_module("numba")
_F = TypeVar("_F", bound=Callable[..., Any])


def _jit(fn: _F) -> _F:
    """``numba.njit`` with the compiled code cached on disk (typed for mypy)."""
    return cast(_F, _numba.njit(cache=True, nogil=True)(fn))


@_jit
def _pattern(zx: complex, zy: complex) -> tuple[float, float, float, float]:
    """:func:`~vibrogyro_ros.core.control.whole_angle.pattern`, copied (module docstring)."""
    e = abs(zx) ** 2 + abs(zy) ** 2
    p = zx.conjugate() * zy
    r = abs(zx) ** 2 - abs(zy) ** 2
    s = 2.0 * p.real
    theta = 0.5 * math.atan2(s, r)
    two_aq = -2.0 * p.imag
    d = math.sqrt(max(e * e - two_aq * two_aq, 0.0))
    a = math.sqrt(0.5 * (e + d))
    q = two_aq / (2.0 * a) if a > 0.0 else 0.0
    phi = cmath.phase(zx * math.cos(theta) + zy * math.sin(theta))
    return a, q, theta, phi


@_jit
def _pi_update(s: FloatArray, i: int, g: FloatArray, j: int, error: float, t: float) -> None:
    """:meth:`PiLoop.update` on the packed loop at ``s[i:i+3]``, gains ``g[j:j+5]``."""
    step = g[j + 1] * t * error
    raw = g[j + 4] + g[j] * error + s[i] + step
    if raw > g[j + 3]:
        s[i + 2] = 1.0
        if step < 0.0:
            s[i] += step
        s[i + 1] = g[j + 3]
    elif raw < g[j + 2]:
        s[i + 2] = 1.0
        if step > 0.0:
            s[i] += step
        s[i + 1] = g[j + 2]
    else:
        s[i + 2] = 0.0
        s[i] += step
        s[i + 1] = raw


@_jit
def _pll_advance_update(s: FloatArray, g: FloatArray, psi: float, t: float) -> None:
    """:meth:`PhaseLockedLoop.advance` then :meth:`PhaseLockedLoop.update`."""
    angle = s[P_THETA] + s[P_OMEGA] * t
    s[P_THETA] = angle - 2.0 * math.pi * math.floor((angle + math.pi) / (2.0 * math.pi))
    i2 = s[P_I2] + t * g[G_PKII] * psi
    i1 = s[P_I1] + t * (g[G_PKI] * psi + s[P_I2])
    raw = g[G_PWC] + g[G_PKP] * psi + i1
    if g[G_PLO] <= raw <= g[G_PHI]:
        s[P_I1], s[P_I2], s[P_SAT] = i1, i2, 0.0
        s[P_OMEGA] = raw
    else:
        s[P_SAT] = 1.0
        s[P_OMEGA] = min(max(raw, g[G_PLO]), g[G_PHI])


@_jit
def _update(s: FloatArray, g: FloatArray, zx: complex, zy: complex, row: FloatArray) -> None:
    """:meth:`Controller.update_amplitudes`: the loops, the row, the next held forces."""
    t = g[G_T]
    h_omega, h_theta0 = s[H_OMEGA], s[H_THETA0]
    row[0], row[1] = h_omega, h_theta0
    if g[G_MODE] == MODE_WHOLE:
        # WholeAngleLoop.update
        a, q, theta, _ = _pattern(zx, zy)
        last = s[W_THETA]
        theta = last + (theta - last + 0.5 * math.pi) % math.pi - 0.5 * math.pi
        phi = cmath.phase(zx * math.cos(theta) + zy * math.sin(theta))
        if s[W_STARTED] != 0.0:
            s[W_RATE] = -(theta - last) / t
        s[W_STARTED] = 1.0
        s[W_LEAD], s[W_MID] = g[G_LEAD], g[G_MID]
        s[W_THETA], s[W_A], s[W_Q], s[W_PHASE] = theta, a, q, phi
        _pll_advance_update(s, g, phi, t)
        _pi_update(s, A_PI, g, GA, g[G_SET] - math.hypot(a, q), t)
        _pi_update(s, C_PI, g, GC, -q, t)
        sat = s[A_PI + 2] != 0.0 or s[C_PI + 2] != 0.0 or s[P_SAT] != 0.0
        row[2], row[3], row[4], row[5], row[6] = a, phi, s[A_PI + 1], 0.0, s[C_PI + 1]
        row[7], row[8], row[9], row[10], row[11] = q, a * a + q * q, theta, s[W_RATE], 0.0
        row[12] = 1.0 if sat else 0.0
        # WholeAngleLoop.force
        th = s[W_THETA] - s[W_RATE] * s[W_LEAD]
        osc = s[P_THETA] + s[P_OMEGA] * s[W_MID] + s[W_PHASE]
        th += s[W_RATE] * math.sin(2.0 * osc) / (2.0 * s[P_OMEGA])
        c, sn = math.cos(th), math.sin(th)
        gg, k = s[A_PI + 1], s[C_PI + 1]
        rot = cmath.exp(1j * s[W_PHASE])
        ux = rot * (1j * gg * c - k * sn)
        uy = rot * (1j * gg * sn + k * c)
    else:
        # DriveLoop.update
        drive_phase = s[D_APPLIED]
        amp = abs(zy)
        s[D_AMP] = amp
        psi = cmath.phase(zy) if amp > g[G_FLOOR] else 0.0
        s[D_PERR] = psi - s[D_APPLIED]
        s[D_PHASE] = psi
        _pll_advance_update(s, g, psi, t)
        _pi_update(s, A_PI, g, GA, g[G_SET] - amp, t)
        s[D_APPLIED] = psi
        ftr = g[G_MODE] == MODE_FTR
        if ftr:
            # RebalanceLoop.update
            a2 = abs(zy) ** 2
            if a2 > 0.0:
                p = complex(s[H_UXR], s[H_UXI]) * zy.conjugate()
                s[R_RATE] = -p.imag / (2.0 * h_omega * a2)
                s[R_KXY] = p.real / a2
            s[R_ZXR], s[R_ZXI] = zx.real, zx.imag
            xr = zx * cmath.exp(-1j * drive_phase)
            s[R_RES] = abs(zx) / math.sqrt(a2) if a2 > 0.0 else 0.0
            _pi_update(s, B_PI, g, GB, -xr.real, t)
            _pi_update(s, C_PI, g, GC, -xr.imag, t)
        sat = s[A_PI + 2] != 0.0 or s[P_SAT] != 0.0
        if ftr:
            sat = sat or s[B_PI + 2] != 0.0 or s[C_PI + 2] != 0.0
        row[2], row[3], row[4] = s[D_AMP], s[D_PHASE], s[A_PI + 1]
        row[5] = s[B_PI + 1] if ftr else 0.0
        row[6] = s[C_PI + 1] if ftr else 0.0
        row[7] = s[R_RES] if ftr else 0.0
        row[8], row[9] = s[D_AMP] ** 2, 0.0
        row[10] = s[R_RATE] if ftr else 0.0
        row[11] = s[R_KXY] if ftr else 0.0
        row[12] = 1.0 if sat else 0.0
        # Controller.forces: DriveLoop.force, RebalanceLoop.force and decoupling
        uy = 1j * s[A_PI + 1] * cmath.exp(1j * s[D_APPLIED])
        ux = 0j
        if ftr:
            v = complex(s[B_PI + 1], s[C_PI + 1])
            ux = 1j * v * cmath.exp(1j * s[D_APPLIED])
            uy = uy + 2j * s[P_OMEGA] * s[R_RATE] * complex(s[R_ZXR], s[R_ZXI])
    s[H_OMEGA], s[H_THETA0] = s[P_OMEGA], s[P_THETA]
    s[H_UXR], s[H_UXI], s[H_UYR], s[H_UYI] = ux.real, ux.imag, uy.real, uy.imag


@_jit
def run(
    s: FloatArray,
    g: FloatArray,
    state0: FloatArray,
    count: int,
    powers: FloatArray,
    steps: FloatArray,
    noise: FloatArray,
    errors: FloatArray,
    out_state: FloatArray,
    out_force: FloatArray,
    rows: FloatArray,
    held: FloatArray,
) -> int:
    """:meth:`IntervalBatch.run`'s loop: up to ``count`` intervals; how many were done.

    ``powers`` ``(n, 4, 4)`` is ``e^{A j dt}``, ``steps`` ``j dt``; ``noise`` the thermal
    responses ``(count, n, 4)`` or ``(0, n, 4)``; ``errors`` the pick-off errors of the
    samples the loop reads (``(count, n, 4)``, demodulated into the amplitudes only: the
    ``MeasuredController``'s correction) or ``(0, n, 4)``; ``rows`` ``(count, 13)`` and ``held``
    ``(count, 6)`` (ω, θ0, ux, uy as pairs) are written for the intervals done.
    """
    n = steps.shape[0]
    inv_n = 1.0 / n
    has_noise = noise.shape[0] > 0
    has_errors = errors.shape[0] > 0
    x = np.empty(4)
    x[:] = state0
    a = np.empty(4, dtype=np.complex128)
    hh = np.empty(4)
    sm = np.empty(4, dtype=np.complex128)
    ebar = np.empty(n, dtype=np.complex128)
    b = np.empty((4, 4), dtype=np.complex128)
    for idx in range(count):
        w, th0 = s[H_OMEGA], s[H_THETA0]
        ux, uy = complex(s[H_UXR], s[H_UXI]), complex(s[H_UYR], s[H_UYI])
        iw = 1j * w
        w2 = w * w
        m00 = g[G_S00] - w2 + iw * g[G_CXX]
        m01 = g[G_KXY] + iw * g[G_D01]
        m10 = g[G_KXY] + iw * g[G_D10]
        m11 = g[G_S11] - w2 + iw * g[G_CYY]
        det = m00 * m11 - m01 * m10
        size = max(abs(m00), abs(m01), abs(m10), abs(m11))
        if not abs(det) * g[G_COND] > size * size:
            return idx
        rx = (m11 * ux - m01 * uy) / det
        ry = (m00 * uy - m10 * ux) / det
        a[0], a[1], a[2], a[3] = rx, ry, iw * rx, iw * ry
        c0 = cmath.exp(1j * th0)
        for r in range(4):
            hh[r] = x[r] - (c0 * a[r]).real
        # b = Σ_j Ē_j P_j (and Σ Ē_j² where the geometric form is unsafe)
        e2 = 0j
        for j in range(n):
            e = cmath.exp(complex(0.0, -w * steps[j]))
            ebar[j] = e
            e2 += e * e
        b[:, :] = 0j
        for j in range(n):
            e = ebar[j]
            for r in range(4):
                for col in range(4):
                    b[r, col] += e * powers[j, r, col]
        z = cmath.exp(-2j * w * g[G_DT])
        g2 = z * (1.0 - z**n) / (1.0 - z) if abs(1.0 - z) > 1e-3 else e2
        cb = c0.conjugate()
        half = 0.5 * cb * cb * g2
        for r in range(4):
            acc = b[r, 0] * hh[0] + b[r, 1] * hh[1] + b[r, 2] * hh[2] + b[r, 3] * hh[3]
            sm[r] = 0.5 * n * a[r] + half * a[r].conjugate() + cb * acc
        # the thermal responses' demodulation and (MeasuredController.update_amplitudes)
        # the pick-off errors': the loop reads true + errors, the samples hold the true
        if has_noise or has_errors:
            for r in range(4):
                v = 0j
                for j in range(n):
                    nu = noise[idx, j, r] if has_noise else 0.0
                    v += ebar[j] * (nu + errors[idx, j, r] if has_errors else nu)
                sm[r] += cb * v
        # the samples and the end state: Re[c_j a] + P_j h (+ ν_j)
        base = idx * n
        for j in range(n):
            cj = ebar[j].conjugate() * c0
            for r in range(4):
                acc = (
                    powers[j, r, 0] * hh[0] + powers[j, r, 1] * hh[1]
                    + powers[j, r, 2] * hh[2] + powers[j, r, 3] * hh[3]
                )  # fmt: skip
                if has_noise:
                    acc += noise[idx, j, r]
                out_state[base + j, r] = acc + (cj.real * a[r].real - cj.imag * a[r].imag)
            out_force[base + j, 0] = cj.real * ux.real - cj.imag * ux.imag
            out_force[base + j, 1] = cj.real * uy.real - cj.imag * uy.imag
        x[:] = out_state[base + n - 1]
        inv = 1.0 / w
        rate = s[W_RATE] if g[G_MODE] == MODE_WHOLE else 0.0
        zx = (sm[0] - 1j * inv * (sm[2] - rate * sm[1])) * inv_n
        zy = (sm[1] - 1j * inv * (sm[3] + rate * sm[0])) * inv_n
        held[idx, 0], held[idx, 1] = w, th0
        held[idx, 2], held[idx, 3], held[idx, 4], held[idx, 5] = ux.real, ux.imag, uy.real, uy.imag
        _update(s, g, zx, zy, rows[idx])
    return count
