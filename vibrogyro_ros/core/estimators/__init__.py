"""Streaming estimators of the base rate Ωz and rotation angle φ from the proof-mass motion.

Two estimators, each built from a frozen config and fed successive blocks of samples with
``update(t, state, force=None) -> Estimates`` (``t`` (N,), ``state`` (N, 4) case-frame
``x, y, ẋ, ẏ``, ``force`` (N, 2) per unit mass). They keep everything they need between
blocks, and every reduction is done row by row (no BLAS, whose last bit depends on the batch
shape), so the outputs are bit-for-bit the same however a stream is cut into blocks;
``reset()`` starts over. The time grid must be uniform with the configured step ``dt``.

:class:`FreeOscillationEstimator` (:mod:`.free`) — free (or known-forced) oscillation, rate by
eq. (22) and angle by eq. (8); :class:`ForcedOscillationEstimator` (:mod:`.forced`) — the
forced mode, eqs. (3)–(5); :class:`ClosedLoopEstimator` (:mod:`.closed_loop`) — the closed-loop
modes, from the controller's loop states. All output :class:`Estimates` with :class:`Flag` bits
(:mod:`.results`); :mod:`.common` holds their input checks, :mod:`.quadrature` the step
rules and :mod:`.linalg` the batched SPD solve of the free estimator's fits.

Usage::

    cfg = FreeEstimatorConfig(params=params, dt=dt, decimation=32, omega_z0=0.0)
    est = FreeOscillationEstimator(cfg)
    for blk in blocks:                       # e.g. Propagator.step(...) results
        out = est.update(blk.t, blk.state, blk.force)
        out.t, out.rate, out.angle, out.rate_var, out.angle_var, out.flags

Measured throughput (one ``update`` of 10⁶ samples, 32 samples/period, ωn = 2π·10 kHz, on
this shared 2-core machine while a numpy sin+cos floor ran at 35–42 million samples/s):
free estimator 13–14 million samples/s undamped, 8–11 million samples/s with damping (the
kink correction; decimation 32 to 320), forced estimator 33–50 million samples/s.
"""

from vibrogyro_ros.core.estimators.closed_loop import (
    ClosedLoopEstimator,
    ClosedLoopEstimatorConfig,
)
from vibrogyro_ros.core.estimators.forced import (
    ForcedEstimatorConfig,
    ForcedOscillationEstimator,
    forced_settling_time,
    transient_envelope,
)
from vibrogyro_ros.core.estimators.free import FreeEstimatorConfig, FreeOscillationEstimator
from vibrogyro_ros.core.estimators.results import NOT_PROVIDED, Estimates, Flag

__all__ = [
    "NOT_PROVIDED",
    "ClosedLoopEstimator",
    "ClosedLoopEstimatorConfig",
    "Estimates",
    "Flag",
    "ForcedEstimatorConfig",
    "ForcedOscillationEstimator",
    "FreeEstimatorConfig",
    "FreeOscillationEstimator",
    "forced_settling_time",
    "transient_envelope",
]
