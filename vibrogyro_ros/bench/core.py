"""``vibrogyro bench core``: throughput of the propagator and estimators, as one JSON object.

All figures are measured in the same run, on one core (numpy's element-wise kernels are
single-threaded), as medians of several repeats, at ωn = 2π·10 kHz with 32 samples per
period and a time-varying Ωz (sine of 1 % of ωn at 50 Hz):

- ``propagator_undamped`` / ``propagator_damped`` (Q = 10⁴): samples/s of
  :meth:`Propagator.step` on blocks of ``--block`` samples;
- ``dop853``: scipy ``solve_ivp`` DOP853 (rtol 1e-12, atol 1e-15 relative to the amplitude)
  on the same problem in the case frame, with its error against the exact solution beside
  ours, so that "no worse accuracy" is shown rather than assumed;
- ``floor``: numpy computing one ``sin`` and one ``cos`` per sample over the same arrays,
  the least an exact oscillator solution can cost;
- ``estimator_free`` / ``estimator_forced``: samples/s of the streaming estimators, on
  ``--block`` samples and again on ``--estimator-block`` samples (their per-block overhead
  is amortized over longer blocks, while the propagator's arrays fall out of cache);
- ``closed_loop`` beside ``open_loop_forced``: FTR closed loop against the open-loop drive,
  with the scaling over the update interval (:mod:`vibrogyro_ros.bench.closed_loop`).

Ratios are given against the floor and against DOP853, so the numbers travel between
machines better than absolute rates.
"""

from __future__ import annotations

import argparse
import math
import statistics
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from vibrogyro_ros.allocator import tune_allocator
from vibrogyro_ros.bench.closed_loop import closed_loop_figures, jit_cost, whole_angle_run
from vibrogyro_ros.core.estimators import (
    ForcedEstimatorConfig,
    ForcedOscillationEstimator,
    FreeEstimatorConfig,
    FreeOscillationEstimator,
)
from vibrogyro_ros.core.params import Drive, ResonatorParams
from vibrogyro_ros.core.propagator import Propagator

OMEGA_N = 2.0 * math.pi * 1.0e4
SPP = 32
DT = 2.0 * math.pi / OMEGA_N / SPP
AMPLITUDE = 1e-6  # m: a µm drive


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``vibrogyro bench core``."""
    parser.add_argument("--block", type=int, default=32000, help="samples per block (32000)")
    parser.add_argument("--repeats", type=int, default=7, help="repeats per figure (7)")
    parser.add_argument(
        "--estimator-block",
        type=int,
        default=320000,
        help="samples per estimator block for the second estimator figure (320000)",
    )
    parser.add_argument(
        "--whole-angle-seconds",
        type=float,
        default=0.0,
        help="also run the long whole-angle case for this many simulated seconds (0: skip; "
        "the issue's hour is 3600, about 40 min here)",
    )


def _profile(t: np.ndarray) -> np.ndarray:
    return 0.01 * OMEGA_N * np.sin(2.0 * math.pi * 50.0 * t)


def _median_rate(fn: Callable[[], Any], samples: int, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return samples / statistics.median(times)


def _propagator_rate(eps: float, block: int, repeats: int) -> tuple[float, str]:
    prop = Propagator(
        ResonatorParams.isotropic(omega_n=OMEGA_N, eps=eps), dt=DT, state0=(AMPLITUDE, 0, 0, 0)
    )
    profiles = [
        _profile(prop.t + DT * np.arange(1 + k * block, 1 + (k + 1) * block))
        for k in range(repeats + 1)
    ]
    prop.step(profiles[0])  # warm caches
    it = iter(profiles[1:])
    return _median_rate(lambda: prop.step(next(it)), block, repeats), prop.path


def _dop853(periods: int) -> tuple[float, float]:
    """DOP853 samples/s and its max error relative to the exact (inertial) solution."""
    from scipy.integrate import solve_ivp

    wn2 = OMEGA_N**2
    a = 0.01 * OMEGA_N
    nu = 2.0 * math.pi * 50.0

    def rhs(t: float, q: np.ndarray) -> list[float]:
        x, y, vx, vy = q
        w = a * math.sin(nu * t)
        wd = a * nu * math.cos(nu * t)
        return [
            vx,
            vy,
            -(wn2 - w * w) * x + wd * y + 2.0 * w * vy,
            -(wn2 - w * w) * y - wd * x - 2.0 * w * vx,
        ]

    n = periods * SPP
    t = DT * np.arange(1, n + 1)
    start = time.perf_counter()
    sol = solve_ivp(
        rhs,
        (0.0, t[-1]),
        [AMPLITUDE, 0, 0, 0],
        method="DOP853",
        rtol=1e-12,
        atol=1e-15 * AMPLITUDE,
        t_eval=t,
    )
    elapsed = time.perf_counter() - start
    # The smooth sine profile sampled finely: the propagator's linear interpolation between
    # samples differs from it by O(dt² Ω̈z), far below both errors at this rate.
    exact = (
        Propagator(
            ResonatorParams.isotropic(omega_n=OMEGA_N), dt=DT / 16, state0=(AMPLITUDE, 0, 0, 0)
        )
        .step(_profile(DT / 16 * np.arange(1, 16 * n + 1)))
        .state[15::16]
    )
    # Positions against the amplitude, velocities against amplitude·ωn.
    scale = AMPLITUDE * np.array([1.0, 1.0, OMEGA_N, OMEGA_N])
    err = float(np.max(np.abs(sol.y.T - exact) / scale))
    return n / elapsed, err


def _floor_rate(block: int, repeats: int) -> float:
    arg = OMEGA_N * DT * np.arange(1, block + 1)

    def trig() -> None:
        np.sin(arg)
        np.cos(arg)

    return _median_rate(trig, block, repeats)


def _estimator_rates(block: int, repeats: int) -> dict[str, float]:
    n = block * (repeats + 1)
    free_p = ResonatorParams.isotropic(omega_n=OMEGA_N)
    blk = Propagator(free_p, dt=DT, state0=(AMPLITUDE, 0, 0, 0)).step(
        _profile(DT * np.arange(1, n + 1))
    )
    free = FreeOscillationEstimator(FreeEstimatorConfig(params=free_p, dt=DT, decimation=SPP))
    chunks = [(blk.t[k : k + block], blk.state[k : k + block]) for k in range(0, n, block)]
    it = iter(chunks)
    free.update(*next(it))
    free_rate = _median_rate(lambda: free.update(*next(it)), block, repeats)

    forced_p = ResonatorParams.isotropic(omega_n=OMEGA_N, eps=OMEGA_N / 1e3)
    drive = Drive.forced_y(omega=OMEGA_N, f=1.0)
    fblk = Propagator(forced_p, dt=DT, drive=drive, omega_z0=10.0).step(np.full(n, 10.0))
    forced = ForcedOscillationEstimator(
        ForcedEstimatorConfig(params=forced_p, dt=DT, decimation=SPP * 100, drive_omega=OMEGA_N)
    )
    fchunks = [
        (fblk.t[k : k + block], fblk.state[k : k + block], fblk.force[k : k + block])
        for k in range(0, n, block)
    ]
    fit = iter(fchunks)
    forced.update(*next(fit))
    forced_rate = _median_rate(lambda: forced.update(*next(fit)), block, repeats)
    return {"estimator_free": free_rate, "estimator_forced": forced_rate}


def run(args: argparse.Namespace) -> dict[str, Any]:
    """Measure everything; return the JSON-ready result."""
    block = int(getattr(args, "block", 32000))
    repeats = int(getattr(args, "repeats", 7))
    if block < 1000 or repeats < 1:
        raise ValueError("block: needs >= 1000 samples and repeats >= 1")
    undamped, path_u = _propagator_rate(0.0, block, repeats)
    damped, path_d = _propagator_rate(OMEGA_N / 1e4, block, repeats)
    floor = _floor_rate(block, repeats)
    dop_rate, dop_err = _dop853(periods=100)
    est = _estimator_rates(block, repeats)
    big = int(getattr(args, "estimator_block", 320000))
    est_big = {f"{k}_block_{big}": v for k, v in _estimator_rates(big, repeats).items()}
    seconds = float(getattr(args, "whole_angle_seconds", 0.0))
    if not (math.isfinite(seconds) and seconds >= 0.0):
        raise ValueError(f"--whole-angle-seconds: must be finite and >= 0, got {seconds!r}")
    closed = closed_loop_figures(
        omega_n=OMEGA_N, spp=SPP, amplitude=AMPLITUDE, periods=1000, repeats=min(repeats, 3)
    )
    long_run: dict[str, Any] = {}
    if closed["closed_loop_compiled"]:
        # the compiled loop's JIT: a fresh process with an empty numba cache, then cached
        long_run["closed_loop_jit_s"] = jit_cost()
    if seconds > 0.0:
        long_run["whole_angle_long"] = whole_angle_run(
            omega_n=OMEGA_N, spp=SPP, amplitude=AMPLITUDE, seconds=seconds
        )
    return {
        "omega_n_rad_s": OMEGA_N,
        "samples_per_period": SPP,
        # Whether freed memory stays in the heap (vibrogyro_ros.allocator); run with
        # VIBROGYRO_MALLOC_TUNING=0 for the allocator's defaults.
        "allocator_tuned": tune_allocator(),
        "block_samples": block,
        "repeats": repeats,
        "samples_per_s": {
            "propagator_undamped": undamped,
            "propagator_damped": damped,
            "dop853": dop_rate,
            "floor_sin_cos": floor,
            **est,
            **est_big,
            **closed.pop("samples_per_s"),
        },
        **closed,
        **long_run,
        "paths": {"undamped": path_u, "damped": path_d},
        "dop853_max_rel_error": dop_err,
        "ratios": {
            "undamped_vs_dop853": undamped / dop_rate,
            "damped_vs_dop853": damped / dop_rate,
            "floor_over_undamped": floor / undamped,
            "floor_over_damped": floor / damped,
            "undamped_real_time_factor": undamped * DT,
            "damped_real_time_factor": damped * DT,
        },
        "targets": {
            "propagator_vs_dop853_min": 300.0,
            "floor_over_undamped_max": 4.0,
            "propagator_samples_per_s_min": 1e7,
            "estimator_samples_per_s_min": 1e7,
        },
    }
