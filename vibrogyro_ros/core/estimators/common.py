"""What both estimators share: checks of their inputs, the damping rates, the stream's grid.

The resonator check and the damping's principal rates (digest §7), the validation of an input
block and of its place on the uniform time grid, and the chunk sizes of the per-sample passes.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike

from vibrogyro_ros.core.arrays import FloatArray
from vibrogyro_ros.core.params import ResonatorParams, check_bounded, check_time_steps

#: Samples per estimator output at most: an interval's buffers are allocated whole, and a
#: billion-sample interval would only exhaust memory (2^24 samples is ~27 min at 10 kHz).
MAX_DECIMATION = 1 << 24

#: Samples per internal chunk of intervals (per-sample passes in cache, few Python calls).
CHUNK = 65536
#: Rows per piece of a transposing copy.
TRANSPOSE_CHUNK = 8192


def check_params(params: object) -> ResonatorParams:
    """``params`` if it is a resonator the estimators model (no Ωx, Ωy, W), else raise."""
    if not isinstance(params, ResonatorParams):
        raise ValueError(f"params: must be a ResonatorParams, got {type(params).__name__}")
    if params.has_base_extras:
        # Ωx, Ωy and W add torques that eq. (22) and (4) do not model.
        raise ValueError("params: Ωx, Ωy and W must be zero for the estimators of eqs. (4), (22)")
    return params


def damping_split(p: ResonatorParams) -> float:
    """Difference of the principal damping rates, ε_x − ε_y of digest §7."""
    return math.hypot(p.c_xx - p.c_yy, 2.0 * p.c_xy)


def damping_min(p: ResonatorParams) -> float:
    """Smaller principal damping rate: the mean less half of :func:`damping_split`."""
    return 0.5 * (p.c_xx + p.c_yy - damping_split(p))


def as_block(
    t: ArrayLike, state: ArrayLike, force: ArrayLike | None
) -> tuple[FloatArray, FloatArray, FloatArray | None]:
    """One input block as float arrays ``t`` (N,), ``state`` (N, 4), ``force`` (N, 2) or None."""
    tt = np.asarray(t, dtype=np.float64)
    if tt.ndim != 1:
        raise ValueError(f"t: must be 1-D, got shape {tt.shape}")
    n = tt.shape[0]
    ss = np.asarray(state, dtype=np.float64)
    if ss.shape != (n, 4):
        raise ValueError(f"state: must have shape ({n}, 4), got {ss.shape}")
    if not np.all(np.isfinite(tt)):
        raise ValueError("t: must be finite (NaN or inf found)")
    check_bounded("state", ss)
    ff = None
    if force is not None:
        ff = np.asarray(force, dtype=np.float64)
        if ff.shape != (n, 2):
            raise ValueError(f"force: must have shape ({n}, 2), got {ff.shape}")
        check_bounded("force", ff)
    return tt, ss, ff


class Grid:
    """Checks that successive blocks continue one uniform time grid of step dt."""

    def __init__(self, dt: float) -> None:
        self.dt = dt
        self.last: float | None = None

    def check(self, t: FloatArray) -> None:
        """Raise unless ``t`` is uniform with step dt and continues the last block."""
        if t.size == 0:
            return
        tol = check_time_steps("t", t, self.dt)
        if self.last is not None and abs(float(t[0]) - self.last - self.dt) > tol:
            raise ValueError(
                f"t: block starts at {float(t[0])!r}, expected {self.last + self.dt!r} "
                "(blocks must continue the stream; call reset() to start over)"
            )
        self.last = float(t[-1])


def transpose_into(dst: FloatArray, src: FloatArray) -> None:
    """``dst[:] = src.T`` in cache-sized pieces (a strided copy is slow in one go)."""
    for a in range(0, src.shape[0], TRANSPOSE_CHUNK):
        dst[:, a : a + TRANSPOSE_CHUNK] = src[a : a + TRANSPOSE_CHUNK].T
