"""Shared set-up of the propagator tests: runs compared with the DOP853 reference."""

from __future__ import annotations

import math

import numpy as np
from _reference import dop853_reference
from hypothesis import HealthCheck, Phase, settings
from hypothesis import strategies as st

from vibrogyro_ros.core.propagator import simulate

SPP = 32  # samples per period
# Each example integrates 1000 periods with DOP853 (seconds): few examples, a fixed
# (derandomized) sequence, and no shrinking, which would re-run the reference many times.
SLOW_PROPERTY = settings(
    max_examples=3,
    deadline=None,
    derandomize=True,
    phases=(Phase.explicit, Phase.generate),
    suppress_health_check=[HealthCheck.too_slow],
)


def profile(rng: np.random.Generator, *, wn: float, t: np.ndarray, amp: float, knots: int):
    # Knots on the sample grid: the propagator's profile is linear between samples, so a
    # knot between samples would be a different profile, not an error of the propagator.
    idx = np.linspace(0, t.size - 1, knots + 1).round().astype(int)
    knots_w = amp * wn * rng.uniform(-1.0, 1.0, knots + 1)
    return t[idx], knots_w


def compare(p, *, drive, state0, periods, amp, seed, knots=12):
    wn = p.omega_max
    dt = 2 * math.pi / wn / SPP
    n = periods * SPP
    t = np.arange(n + 1) * dt
    rng = np.random.default_rng(seed)
    knots_t, knots_w = profile(rng, wn=wn, t=t, amp=amp, knots=knots)
    w = np.interp(t, knots_t, knots_w)
    blk = simulate(p, t=t, omega_z=w, state0=state0, drive=drive)
    ref = dop853_reference(
        p, drive=drive, state0=state0, knots_t=knots_t, knots_w=knots_w, t_out=t[1:]
    )
    scale = float(np.max(np.abs(ref)))
    return float(np.max(np.abs(blk.state[1:] - ref))) / scale


state_st = st.tuples(st.floats(-1, 1), st.floats(-1, 1), st.floats(-1, 1), st.floats(-1, 1)).filter(
    lambda s: sum(v * v for v in s) > 0.05
)
