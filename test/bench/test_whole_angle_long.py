"""The long whole-angle bench streams: its block-by-block maxima are those of the whole run.

``vibrogyro bench core --whole-angle-seconds S`` reduces each block of loop states to
running maxima (the hour's run would otherwise keep 3.6e7 rows). Over a run of five blocks
the streamed figures equal the same measures taken over the whole run's loop states at
once (``run_closed_loop``, the same device, started at a temporal phase of 45°), and meet
the issue's targets; the bench's top level is the worst over its start phases.
"""

from __future__ import annotations

import math

import numpy as np

from vibrogyro_ros.bench.closed_loop import (
    _LONG_BLOCK_UPDATES,
    Q,
    whole_angle_case,
    whole_angle_run,
)
from vibrogyro_ros.core.control import ControlConfig, run_closed_loop
from vibrogyro_ros.core.params import ResonatorParams

OMEGA_N = 2.0 * math.pi * 1e4
SPP = 32
AMPLITUDE = 1e-6


def test_the_streamed_figures_are_those_of_the_whole_run() -> None:
    seconds = 1.0  # 10 000 updates: five blocks, the last one partial
    n_up = round(seconds * OMEGA_N / (2.0 * math.pi))
    assert n_up > 4 * _LONG_BLOCK_UPDATES
    beta = math.radians(45.0)
    out = whole_angle_case(
        omega_n=OMEGA_N, spp=SPP, amplitude=AMPLITUDE, seconds=seconds, phase_deg=45.0
    )

    dt = 2.0 * math.pi / OMEGA_N / SPP
    eps = OMEGA_N / Q
    cfg = ControlConfig(mode="whole_angle", amplitude=AMPLITUDE, omega_center=OMEGA_N, eps=eps)
    run = run_closed_loop(
        ResonatorParams.isotropic(omega_n=OMEGA_N, eps=eps), cfg, dt=dt, n_updates=n_up,
        omega_z=100.0, keep_samples=False,
        state0=(AMPLITUDE * math.cos(beta), 0.0, -AMPLITUDE * OMEGA_N * math.sin(beta), 0.0),
    )  # fmt: skip
    k = 100  # after the bench's settling
    loop = run.loop
    t_m = run.t_update[k:] - 0.5 * (SPP - 1) * dt
    err = -loop["angle"][k:] - 100.0 * t_m
    major, minor = loop["amplitude"][k:], loop["minor"][k:]
    turns = 100.0 * (t_m[-1] - t_m[0]) / (2.0 * math.pi)
    assert out["turns"] == turns
    assert out["angle_error_per_turn_rad"] == abs(err[-1] - err[0]) / turns
    assert out["max_angle_excursion_rad"] == np.max(np.abs(err - err[0]))
    assert out["max_amplitude_error"] == np.max(np.abs(np.hypot(major, minor) / AMPLITUDE - 1))
    assert out["max_minor_over_major"] == np.max(np.abs(minor / major))
    # the targets, on these 16 turns
    assert out["max_amplitude_error"] <= 1e-4
    assert out["max_minor_over_major"] <= 1e-4
    assert out["angle_error_per_turn_rad"] <= 1e-6
    assert out["rss_max_during_run_mib"] >= out["rss_after_first_block_mib"] > 0


def test_the_bench_reports_the_worst_phase() -> None:
    out = whole_angle_run(
        omega_n=OMEGA_N, spp=SPP, amplitude=AMPLITUDE, seconds=0.05, phases_deg=(0.0, 45.0)
    )
    runs = out["by_phase_deg"]
    assert set(runs) == {"0", "45"}
    for key in ("angle_error_per_turn_rad", "max_amplitude_error", "max_minor_over_major"):
        assert out[key] == max(r[key] for r in runs.values())
