"""Independent reference of the closed loop: DOP853 (rtol 1e-12) on eq. (1), interval by interval.

The controller (the device's discrete electronics, :class:`Controller`) is the one under
test; the resonator between its updates is integrated here from the digest's corrected
eq. (1) with the held forces written out as ``Re[U e^{i(θ0 + ω τ)}]``, not through the
propagator or :meth:`HeldForces.drive`. Each interval is one ``solve_ivp`` call, so the
jump of the forces at an update never sits inside a step. Also here: the measures of the
targets from the true states, independent of the controller's own estimates.
"""

from __future__ import annotations

import cmath
import math
from collections.abc import Callable

import numpy as np
from scipy.integrate import solve_ivp

from vibrogyro_ros.core.control import ControlConfig, Controller
from vibrogyro_ros.core.params import ResonatorParams


def _rhs(p: ResonatorParams, wz: float, ux: complex, uy: complex, w: float, th0: float):
    """Eq. (1) at constant Ωz with the forces ``Re[U e^{i(θ0 + ω τ)}]`` (τ local time)."""

    def f(tau: float, q: np.ndarray) -> list[float]:
        x, y, vx, vy = q
        c = cmath.exp(1j * (th0 + w * tau))
        ax = -p.c_xx * vx - p.c_xy * vy - (p.k_xx - wz * wz) * x - p.k_xy * y
        ay = -p.c_yy * vy - p.c_xy * vx - (p.k_yy - wz * wz) * y - p.k_xy * x
        return [vx, vy, ax + 2.0 * wz * vy + (ux * c).real, ay - 2.0 * wz * vx + (uy * c).real]

    return f


def reference_closed_loop(
    params: ResonatorParams | Callable[[float], ResonatorParams],
    config: ControlConfig,
    *,
    dt: float,
    n_updates: int,
    omega_z: float,
    state0: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0),
    rtol: float = 1e-12,
) -> tuple[np.ndarray, np.ndarray]:
    """True states ``(n_updates·N, 4)`` and the loop-state rows, for a constant Ωz."""
    ctrl = Controller(config, dt=dt)
    n = config.samples_per_update
    s = np.asarray(state0, dtype=float)
    scale = max(config.amplitude, float(np.max(np.abs(s))))
    out, rows = [], []
    wz = float(omega_z)
    for k in range(n_updates):
        p = params(k * n * dt) if callable(params) else params
        h = ctrl.held

        f = _rhs(p, wz, h.ux, h.uy, h.omega, h.theta0)
        te = dt * np.arange(1, n + 1)
        sol = solve_ivp(
            f, (0.0, n * dt), s, method="DOP853", rtol=rtol, atol=1e-15 * scale, t_eval=te
        )
        states = sol.y.T
        s = states[-1]
        out.append(states)
        rows.append(ctrl.update(states))
    return np.vstack(out), np.asarray(rows)


def amplitude_y(states: np.ndarray, omega: float) -> np.ndarray:
    """``√(y² + ẏ²/ω²)`` per sample: the amplitude of a sinusoid of frequency ω in y."""
    return np.hypot(states[:, 1], states[:, 3] / omega)


def force_phase_error(states: np.ndarray, carrier: np.ndarray, uy: complex, omega: float) -> float:
    """Phase of the y force against the displacement, less 90° (rad), over one interval.

    The displacement's complex amplitude is fitted here by least squares of y on
    ``cos θ, sin θ`` of the force's own carrier, not by the controller's demodulation.
    """
    basis = np.stack((np.cos(carrier), -np.sin(carrier)), axis=1)
    (re, im), *_ = np.linalg.lstsq(basis, states[:, 1], rcond=None)
    err = cmath.phase(uy) - cmath.phase(complex(re, im)) - 0.5 * math.pi
    return (err + math.pi) % (2.0 * math.pi) - math.pi


def pattern_truth(states: np.ndarray, omega: float, omega_z: float) -> tuple[np.ndarray, ...]:
    """``(a, b, θ)`` per sample from eqs. (31)/(32) and (8) with inertial velocities.

    Exact for a free elliptic pattern at frequency ω; θ unwrapped.
    """
    x, y = states[:, 0], states[:, 1]
    vx = states[:, 2] - omega_z * y
    vy = states[:, 3] + omega_z * x
    e = 0.5 * (omega**2 * (x * x + y * y) + vx * vx + vy * vy)
    hh = x * vy - y * vx
    d = np.sqrt(np.maximum(e * e - omega**2 * hh * hh, 0.0))
    a = np.sqrt(e + d) / omega
    b = np.sqrt(np.maximum(e - d, 0.0)) / omega
    two = np.arctan2(
        2.0 * (omega**2 * x * y + vx * vy), omega**2 * (x * x - y * y) + vx * vx - vy * vy
    )
    return a, b, 0.5 * np.unwrap(two)
