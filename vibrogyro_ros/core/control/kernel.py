"""The batched interval loop compiled with numba: the same math as ``batch`` + ``Controller``.

With one update per period the closed loop's cost is the count of Python-level operations
per update (:mod:`~vibrogyro_ros.core.control.batch`: ~10 µs an update, the 3 M samples/s
target's whole budget). This module runs the same loop, interval solve, demodulated
amplitudes, the loops' update and new forces, and the interval's samples, as one compiled
function over the controller's state packed into a float array, when numba is installed
(an optional dependency): a few µs an update less. Without numba, or with
``VIBROGYRO_NUMBA=0`` in the environment, or :data:`ENABLED` False, the caller keeps the
pure-numpy path.

It is the second implementation of the controller's math (:mod:`loops`, :mod:`drive_loop`,
:mod:`rebalance`, :mod:`whole_angle`, :class:`Controller`): each function below names the
method it mirrors, operation for operation, and ``test/core/control/test_kernel.py`` holds
the two paths together to 1e-12 in every loop state and sample, in each mode, with thermal
noise and with saturated loops. :func:`~vibrogyro_ros.core.control.whole_angle.pattern` is
compiled from its one source.

The compiled code is cached on disk (numba's ``cache=True``, beside the module or in the
user's cache directory), so the JIT's cost (a few seconds) is paid once per installation.
"""

from __future__ import annotations

import functools
import importlib
import os
from collections.abc import Callable

import numpy as np

from vibrogyro_ros.core.arrays import FloatArray
from vibrogyro_ros.core.control.controller import Controller
from vibrogyro_ros.core.control.forces import HeldForces
from vibrogyro_ros.core.control.loops import PhaseLockedLoop, PiLoop

#: Whether the compiled loop is used when numba is there (tests switch it off to compare).
ENABLED = os.environ.get("VIBROGYRO_NUMBA", "1") != "0"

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


@functools.cache
def compiled() -> Callable[..., int] | None:
    """The compiled interval loop, or None without numba (compiled on first call, cached)."""
    try:
        module = importlib.import_module("vibrogyro_ros.core.control.compiled_loop")
    except ImportError:
        return None
    run: Callable[..., int] = module.run
    return run


def available() -> bool:
    """Whether the compiled loop is used: numba is there and :data:`ENABLED`."""
    return ENABLED and compiled() is not None
