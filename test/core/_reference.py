"""Independent high-accuracy reference: DOP853 on the case-frame equations (1).

Written from the digest's corrected eq. (1), not from the propagator's code paths. The
rate profile is piecewise linear between coarse knots; each segment is integrated on its
own so that the piecewise-constant Ω̇z never puts a discontinuity inside a DOP853 step.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.integrate import solve_ivp

from vibrogyro_ros.core.params import Drive, ResonatorParams


def case_frame_rhs(p: ResonatorParams, drive: Drive | None, wa: float, slope: float, ta: float):
    """Right-hand side of eq. (1) for Ωz(t) = wa + slope·(t − ta)."""
    cross = p.k_xy + p.omega_x * p.omega_y

    def f(t: float, q: np.ndarray) -> list[float]:
        x, y, vx, vy = q
        wz = wa + slope * (t - ta)
        fx = fy = 0.0
        if drive is not None:
            fx = drive.amp_x * math.sin(drive.omega * t + drive.phase_x)
            fy = drive.amp_y * math.sin(drive.omega * t + drive.phase_y)
        ax = (
            -p.accel_x
            - p.c_xx * vx
            - p.c_xy * vy
            - (p.k_xx - p.omega_y**2 - wz * wz) * x
            - cross * y
            + slope * y
            + 2.0 * wz * vy
            + fx
        )
        ay = (
            -p.accel_y
            - p.c_yy * vy
            - p.c_xy * vx
            - (p.k_yy - p.omega_x**2 - wz * wz) * y
            - cross * x
            - slope * x
            - 2.0 * wz * vx
            + fy
        )
        return [vx, vy, ax, ay]

    return f


def dop853_reference(
    p: ResonatorParams,
    *,
    drive: Drive | None,
    state0: tuple[float, float, float, float],
    knots_t: np.ndarray,
    knots_w: np.ndarray,
    t_out: np.ndarray,
    rtol: float = 1e-12,
) -> np.ndarray:
    """States at ``t_out`` (all within (knots_t[0], knots_t[-1]]), shape (len(t_out), 4)."""
    out = []
    s = np.asarray(state0, dtype=float)
    for i in range(len(knots_t) - 1):
        ta, tb = float(knots_t[i]), float(knots_t[i + 1])
        slope = (knots_w[i + 1] - knots_w[i]) / (tb - ta)
        f = case_frame_rhs(p, drive, float(knots_w[i]), float(slope), ta)
        mask = (t_out > ta) & (t_out <= tb)
        te = t_out[mask]
        if te.size and te[-1] != tb:
            te = np.append(te, tb)
        elif not te.size:
            te = np.array([tb])
        sol = solve_ivp(f, (ta, tb), s, method="DOP853", rtol=rtol, atol=1e-14, t_eval=te)
        keep = sol.y.T[: int(mask.sum())]
        out.append(keep)
        s = sol.y[:, -1]
    return np.vstack(out)
