"""Closed-loop throughput for ``vibrogyro bench core``: samples/s and where the time goes.

At the core benchmark's device (ωn = 2π·10 kHz, 32 samples a period, Q = 10³) in FTR mode
at a constant rate:

- ``closed_loop``: samples/s of :func:`~vibrogyro_ros.core.control.run_closed_loop` with
  one update per period (intervals by their particular and homogeneous parts), and
  ``closed_loop_general`` with every interval on the general path of the propagator;
- ``open_loop_forced``: the same device driven open loop (one :meth:`Propagator.step`
  over the whole run), the figure the closed loop is compared with;
- ``closed_loop_by_update_samples``: samples/s against samples per update (the loop's
  per-interval cost is fixed, so the throughput grows with the interval);
- ``closed_loop_us_per_update``: that per-interval cost split into the propagation (the
  harmonic stepper; and a :class:`Propagator` built for the interval's drive and stepped,
  the general path) and the controller (demodulation and the loops), and the batched
  interval the closed loop runs on (:mod:`~vibrogyro_ros.core.control.batch`);
- ``closed_loop_over_open_loop``: the two rates' ratio, which a loaded machine changes less;
- ``closed_loop_where_the_time_goes``: the batched update taken apart (the loops' update and
  new forces, the carrier's exponential, the ``(N,) @ (N, 16)`` product, the Python
  arithmetic left) beside the floor of any numpy closed loop (one Python call and one
  bare 4×4 matrix-vector product an update) and the budget of the 3 M samples/s target.
"""

from __future__ import annotations

import math
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from typing import Any

import numpy as np

from vibrogyro_ros.core.control import ControlConfig, Controller, kernel, run_closed_loop
from vibrogyro_ros.core.control.batch import IntervalBatch
from vibrogyro_ros.core.control.controller import LOOP_STATES
from vibrogyro_ros.core.control.harmonic import HarmonicStepper
from vibrogyro_ros.core.control.stream import ClosedLoopStream
from vibrogyro_ros.core.params import Drive, ResonatorParams
from vibrogyro_ros.core.propagator import Propagator

Q = 1e3
RATE = 10.0
#: Intervals per block of the long whole-angle run (its memory is that of one block).
_LONG_BLOCK_UPDATES = 2048


def _median_time(fn: Any, repeats: int) -> float:
    # one untimed call first: a process's first runs pay for growing the heap (page faults)
    fn()
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def closed_loop_figures(
    *, omega_n: float, spp: int, amplitude: float, periods: int, repeats: int
) -> dict[str, Any]:
    """The closed-loop figures over runs of ``periods`` periods (medians of ``repeats``)."""
    dt = 2.0 * math.pi / omega_n / spp
    eps = omega_n / Q
    p = ResonatorParams.isotropic(omega_n=omega_n, eps=eps)

    def config(spu: int) -> ControlConfig:
        return ControlConfig(
            mode="ftr", amplitude=amplitude, omega_center=omega_n, eps=eps, samples_per_update=spu
        )

    n = periods * spp
    by_update: dict[str, float] = {}
    for spu in (8, 16, 32, 64, 128, 320):
        cfg = config(spu)
        secs = _median_time(
            lambda cfg=cfg, spu=spu: run_closed_loop(
                p, cfg, dt=dt, n_updates=n // spu, omega_z=RATE
            ),
            repeats,
        )
        by_update[str(spu)] = (n // spu) * spu / secs
    compiled = kernel.available()
    # the numpy path beside it (what runs without numba)
    kernel.ENABLED, was = False, kernel.ENABLED
    try:
        numpy_rate = (
            (n // spp)
            * spp
            / _median_time(
                lambda: run_closed_loop(p, config(spp), dt=dt, n_updates=n // spp, omega_z=RATE),
                repeats,
            )
        )
        numpy_where = _where_the_time_goes(p, config(spp), dt, repeats)
    finally:
        kernel.ENABLED = was
    general = (
        (n // spp)
        * spp
        / _median_time(
            lambda: run_closed_loop(
                p, config(spp), dt=dt, n_updates=n // spp, omega_z=RATE, method="general"
            ),
            repeats,
        )
    )
    drive = Drive.forced_y(omega=omega_n, f=amplitude * eps * omega_n)
    open_secs = _median_time(
        lambda: Propagator(p, dt=dt, drive=drive, omega_z0=RATE).step(np.full(n, RATE)), repeats
    )
    # The per-interval split, over one period's interval.
    ctrl = Controller(config(spp), dt=dt)
    states = np.zeros((spp, 4))
    states[:, 1] = amplitude
    held = ctrl.held
    reps = 200

    def propagate() -> None:
        for _ in range(reps):
            Propagator(p, dt=dt, state0=states[-1], omega_z0=RATE, drive=held.drive()).step(
                np.full(spp, RATE)
            )

    stepper = HarmonicStepper(dt)

    def harmonic() -> None:
        for _ in range(reps):
            stepper.step(p, omega_z=RATE, state0=states[-1], held=held, n=spp)

    def control() -> None:
        for _ in range(reps):
            ctrl.update(states)

    prop_us = _median_time(propagate, repeats) / reps * 1e6
    harm_us = _median_time(harmonic, repeats) / reps * 1e6
    ctrl_us = _median_time(control, repeats) / reps * 1e6
    closed = by_update[str(spp)]
    where = _compiled_split(p, config(spp), dt, repeats) if compiled else numpy_where
    return {
        "samples_per_s": {
            "closed_loop": closed,
            "closed_loop_numpy": numpy_rate,
            "closed_loop_general": general,
            "open_loop_forced": n / open_secs,
        },
        # whether closed_loop ran the compiled interval loop (numba; control/kernel.py)
        "closed_loop_compiled": compiled,
        "closed_loop_by_update_samples": by_update,
        "closed_loop_us_per_update": {
            "harmonic_stepper": harm_us,
            "general_path": prop_us,
            "controller": ctrl_us,
            "batched_interval": where["batched_update"],
        },
        "closed_loop_where_the_time_goes": where,
        "closed_loop_where_the_time_goes_numpy": numpy_where,
        "closed_loop_real_time_factor": closed * dt,
        # the machine's speed divides out of this one (a loaded machine scales both)
        "closed_loop_over_open_loop": closed * open_secs / n,
        "closed_loop_periods": periods,
    }


def _best_us(fn: Any, reps: int, repeats: int) -> float:
    """The fastest of ``repeats`` runs of ``reps`` calls, per call (µs): the load's noise out."""
    best = math.inf
    for _ in range(max(repeats, 5)):
        start = time.perf_counter()
        for _ in range(reps):
            fn()
        best = min(best, time.perf_counter() - start)
    return best / reps * 1e6


def _where_the_time_goes(
    p: ResonatorParams, cfg: ControlConfig, dt: float, repeats: int
) -> dict[str, float]:
    """The batched update's cost (µs) taken apart, and the floor of a numpy closed loop."""
    n = cfg.samples_per_update
    reps = 1000
    stepper = HarmonicStepper(dt)
    batch = IntervalBatch(stepper, p, RATE, n)
    state = np.zeros(4)
    ctrl = Controller(cfg, dt=dt)
    out_state, out_force = np.empty((reps * n, 4)), np.empty((reps * n, 2))
    update = _best_us(lambda: batch.run(ctrl, state, reps, out_state, out_force), 1, repeats) / reps
    ctrl = Controller(cfg, dt=dt)
    zy = complex(cfg.amplitude, 0.0)
    loops = _best_us(lambda: ctrl.update_amplitudes(1e-3 * zy, zy), reps, repeats)
    steps = -1j * dt * np.arange(1, n + 1, dtype=np.float64)
    w = cfg.omega_center
    exp = _best_us(lambda: np.exp(w * steps), reps, repeats)
    ebar = np.exp(w * steps)
    powers = stepper.powers(p, RATE, n).reshape(n, 16).astype(np.complex128)

    def product() -> list[complex]:
        return (ebar @ powers).tolist()  # type: ignore[no-any-return]

    dot = _best_us(product, reps, repeats)
    step4 = np.ascontiguousarray(powers[-1].real.reshape(4, 4))
    vec = np.ones(4)
    floor = _best_us(lambda: step4 @ vec, reps, repeats)
    return {
        "batched_update": update,
        "loops_and_forces": loops,
        "carrier_exp": exp,
        "demod_product": dot,
        "python_arithmetic": max(update - loops - exp - dot, 0.0),
        "floor_matvec_4x4_and_call": floor,
        "budget_at_3M_samples_per_s": n / 3e6 * 1e6,
    }


def _compiled_split(
    p: ResonatorParams, cfg: ControlConfig, dt: float, repeats: int
) -> dict[str, float]:
    """The compiled batched update's cost (µs): the kernel alone, and what is around it.

    Around it: packing the controller's state, the call, unpacking, the rows' and held
    forces' tables (per update, over a batch of 1000).
    """
    n = cfg.samples_per_update
    reps = 1000
    batch = IntervalBatch(HarmonicStepper(dt), p, RATE, n)
    out_state, out_force = np.empty((reps * n, 4)), np.empty((reps * n, 2))
    ctrl = Controller(cfg, dt=dt)
    state = np.zeros(4)
    update = _best_us(lambda: batch.run(ctrl, state, reps, out_state, out_force), 1, repeats) / reps
    cl = kernel.compiled()
    assert cl is not None and batch.consts is not None  # (made by the run above)
    g = batch.consts
    s = cl.pack(Controller(cfg, dt=dt), g)
    rows, held = np.empty((reps, len(LOOP_STATES))), np.empty((reps, 6))

    def call() -> None:
        cl.run(s, g, state, reps, batch.powers3, batch.steps, batch.no_noise, batch.no_noise,
               out_state, out_force, rows, held)  # fmt: skip

    alone = _best_us(call, 1, repeats) / reps
    return {
        "batched_update": update,
        "compiled_kernel": alone,
        "around_the_kernel": max(update - alone, 0.0),
        "budget_at_3M_samples_per_s": n / 3e6 * 1e6,
    }


def jit_cost() -> dict[str, float]:
    """Seconds to the first compiled update in a fresh process: cold (empty cache), cached.

    Each in a subprocess with its own numba cache directory (the first run compiles and
    fills it, the second loads it), so the installation's own cache is left alone.
    """
    code = (
        "import time; t = time.perf_counter()\n"
        "from vibrogyro_ros.bench.closed_loop import first_update\n"
        "first_update(); print(time.perf_counter() - t)"
    )
    out: dict[str, float] = {}
    with tempfile.TemporaryDirectory() as cache:
        env = {**os.environ, "NUMBA_CACHE_DIR": cache}
        for key in ("cold_s", "cached_s"):
            done = subprocess.run(
                [sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True
            )
            out[key] = float(done.stdout.split()[-1])
    return out


def first_update() -> None:
    """One closed-loop update on the batched path (compiles it on first use)."""
    wn = 2.0 * math.pi * 1e4
    cfg = ControlConfig(mode="ftr", amplitude=1e-6, omega_center=wn, eps=wn / Q)
    p = ResonatorParams.isotropic(omega_n=wn, eps=wn / Q)
    run_closed_loop(p, cfg, dt=2.0 * math.pi / wn / 32, n_updates=1, omega_z=RATE)


#: Temporal phases of the long whole-angle case's start (deg): where the oscillation's phase
#: falls on the update grid sets the error of a controller that ignores it (sin 2β).
LONG_PHASES_DEG = (0.0, 45.0, 90.0, 135.0)


def whole_angle_run(
    *,
    omega_n: float,
    spp: int,
    amplitude: float,
    seconds: float,
    phases_deg: tuple[float, ...] = LONG_PHASES_DEG,
) -> dict[str, Any]:
    """The long whole-angle case at each start phase; the worst of each measure on top.

    ``by_phase_deg`` holds each run's figures (:func:`whole_angle_case`); the top level the
    largest error of each kind over the phases, the sum of the wall times and the largest
    memory.
    """
    runs = {
        f"{deg:g}": whole_angle_case(
            omega_n=omega_n, spp=spp, amplitude=amplitude, seconds=seconds, phase_deg=deg
        )
        for deg in phases_deg
    }
    first = next(iter(runs.values()))
    worst = {
        key: max(r[key] for r in runs.values())
        for key in (
            "angle_error_per_turn_rad", "max_angle_excursion_rad", "max_amplitude_error",
            "max_minor_over_major", "rss_max_during_run_mib", "process_peak_rss_mib",
        )
    }  # fmt: skip
    return {
        "simulated_s": first["simulated_s"],
        "turns": first["turns"],
        **worst,
        "wall_s": sum(r["wall_s"] for r in runs.values()),
        "samples_per_s": min(r["samples_per_s"] for r in runs.values()),
        "by_phase_deg": runs,
    }


def whole_angle_case(
    *, omega_n: float, spp: int, amplitude: float, seconds: float, phase_deg: float = 0.0
) -> dict[str, Any]:
    """The long whole-angle case: ideal resonator, Q = 10³, Ωz = 100 rad/s, ``seconds`` long.

    Started from the line ``x`` at temporal phase ``phase_deg`` (``x = A cos β``,
    ``ẋ = −A ωn sin β``). Streamed: the closed loop is advanced by blocks of
    :data:`_LONG_BLOCK_UPDATES` intervals
    (:class:`~vibrogyro_ros.core.control.stream.ClosedLoopStream`, its batched path) and
    each block's loop states are reduced to running maxima before the next, so the memory
    is that of one block whatever ``seconds`` is. The measures are independent of the
    controller: the truth of the ideal resonator's angle is ``θ0 − Ωz t`` at the mean time
    of each interval's samples (what the loop's θ refers to), the amplitude is the pattern's
    √(a² + q²) against the set point. After 100 periods of settling: the largest amplitude
    error and b/a, the angle error's change per turn of the case (end against start) and
    its largest excursion.
    """
    dt = 2.0 * math.pi / omega_n / spp
    eps = omega_n / Q
    wz = 100.0
    n_up = max(200, int(round(seconds * omega_n / (2.0 * math.pi))))
    settle = 100
    cfg = ControlConfig(mode="whole_angle", amplitude=amplitude, omega_center=omega_n, eps=eps)
    p = ResonatorParams.isotropic(omega_n=omega_n, eps=eps)
    beta = math.radians(phase_deg)
    state0 = (amplitude * math.cos(beta), 0.0, -amplitude * omega_n * math.sin(beta), 0.0)
    stream = ClosedLoopStream(cfg, dt=dt, state0=state0, omega_z0=wz)
    i_amp, i_minor, i_angle = (LOOP_STATES.index(k) for k in ("amplitude", "minor", "angle"))
    rates = np.full(_LONG_BLOCK_UPDATES * spp, wz)
    max_amp = max_ratio = max_excursion = 0.0
    err_start = err_end = t_start = t_end = math.nan
    done = 0
    rss_first = rss_max = math.nan
    start = time.perf_counter()
    while done < n_up:
        c = min(_LONG_BLOCK_UPDATES, n_up - done)
        blk = stream.step(p, rates[: c * spp])
        keep = slice(max(settle - done, 0), None)
        rows, t_u = blk.rows[keep], blk.t_update[keep]
        done += c
        if math.isnan(rss_first):  # after the first block (the compiled loop is loaded)
            rss_first = rss_max = _rss_mib()
        if not rows.shape[0]:
            continue
        major, minor = rows[:, i_amp], rows[:, i_minor]
        t_m = t_u - 0.5 * (spp - 1) * dt  # the mean time of the interval's samples
        err = -rows[:, i_angle] - wz * t_m  # θ0 = 0: the truth is −Ωz t
        if math.isnan(err_start):
            err_start, t_start = float(err[0]), float(t_m[0])
        err_end, t_end = float(err[-1]), float(t_m[-1])
        max_amp = max(max_amp, float(np.max(np.abs(np.hypot(major, minor) / amplitude - 1.0))))
        max_ratio = max(max_ratio, float(np.max(np.abs(minor / major))))
        max_excursion = max(max_excursion, float(np.max(np.abs(err - err_start))))
        rss_max = max(rss_max, _rss_mib())
    elapsed = time.perf_counter() - start
    turns = wz * (t_end - t_start) / (2.0 * math.pi)
    return {
        "simulated_s": n_up * spp * dt,
        "turns": turns,
        "angle_error_per_turn_rad": abs(err_end - err_start) / turns,
        "max_angle_excursion_rad": max_excursion,
        "max_amplitude_error": max_amp,
        "max_minor_over_major": max_ratio,
        "samples_per_s": n_up * spp / elapsed,
        "wall_s": elapsed,
        # the process's resident memory after the first block and its largest after any
        # (constant memory: the two alike), beside the peak of all the process ran before
        "rss_after_first_block_mib": rss_first,
        "rss_max_during_run_mib": rss_max,
        "process_peak_rss_mib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0,
    }


def _rss_mib() -> float:
    """The process's resident set now (MiB; Linux ``/proc``, NaN elsewhere)."""
    try:
        with open("/proc/self/statm", encoding="ascii") as f:
            pages = int(f.read().split()[1])
    except (OSError, ValueError, IndexError):
        return math.nan
    return pages * os.sysconf("SC_PAGE_SIZE") / 2**20
