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
import statistics
import time
from typing import Any

import numpy as np

from vibrogyro_ros.core.control import ControlConfig, Controller, run_closed_loop
from vibrogyro_ros.core.control.batch import IntervalBatch
from vibrogyro_ros.core.control.harmonic import HarmonicStepper
from vibrogyro_ros.core.params import Drive, ResonatorParams
from vibrogyro_ros.core.propagator import Propagator

Q = 1e3
RATE = 10.0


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
    where = _where_the_time_goes(p, config(spp), dt, repeats)
    return {
        "samples_per_s": {
            "closed_loop": closed,
            "closed_loop_general": general,
            "open_loop_forced": n / open_secs,
        },
        "closed_loop_by_update_samples": by_update,
        "closed_loop_us_per_update": {
            "harmonic_stepper": harm_us,
            "general_path": prop_us,
            "controller": ctrl_us,
            "batched_interval": where["batched_update"],
        },
        "closed_loop_where_the_time_goes": where,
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


def whole_angle_run(
    *, omega_n: float, spp: int, amplitude: float, seconds: float
) -> dict[str, Any]:
    """The long whole-angle case: ideal resonator, Q = 10³, Ωz = 100 rad/s, ``seconds`` long.

    From the loop's own states (only they are kept over a long run): the largest amplitude
    error and b/a after 100 periods of settling, and the angle error's change per turn of
    the case (the angle refers to the mean of its interval's samples).
    """
    dt = 2.0 * math.pi / omega_n / spp
    eps = omega_n / Q
    wz = 100.0
    n_up = max(200, int(round(seconds * omega_n / (2.0 * math.pi))))
    cfg = ControlConfig(mode="whole_angle", amplitude=amplitude, omega_center=omega_n, eps=eps)
    start = time.perf_counter()
    run = run_closed_loop(
        ResonatorParams.isotropic(omega_n=omega_n, eps=eps), cfg, dt=dt, n_updates=n_up,
        omega_z=wz, state0=(amplitude, 0.0, 0.0, 0.0), keep_samples=False,
    )  # fmt: skip
    elapsed = time.perf_counter() - start
    loop = run.loop
    t_m = run.t_update - 0.5 * (spp - 1) * dt
    err = -loop["angle"] - wz * t_m
    k = 100
    turns = wz * float(t_m[-1] - t_m[k]) / (2.0 * math.pi)
    major, minor = loop["amplitude"][k:], loop["minor"][k:]
    return {
        "simulated_s": float(run.t_update[-1]),
        "turns": turns,
        "angle_error_per_turn_rad": abs(float(err[-1] - err[k])) / turns,
        "max_amplitude_error": float(np.max(np.abs(np.hypot(major, minor) / amplitude - 1.0))),
        "max_minor_over_major": float(np.max(np.abs(minor / major))),
        "samples_per_s": n_up * spp / elapsed,
    }
