"""The soak benchmark: a long run, each process's memory followed (``vibrogyro bench soak``).

:func:`run_soak` runs a mode's node set (rate mode on its defaults: profile_node, sim_node,
estimator_node) for ``duration`` simulated seconds (600 by default) and samples the resident
set size (``VmRSS`` of ``/proc/PID/status``) of the runner itself and of every node process
every ``interval`` wall seconds while the simulation runs (from the first ``/clock`` tick to
the last: start-up and stop are left out). A process whose memory holds what it received
grows with the run; the report gives each one's growth in MB per wall minute, the
least-squares slope of its RSS after a warm-up (the first :data:`WARMUP` fraction of the
samples), beside its RSS at the start and end of that window. Linux only (``/proc``).
"""

from __future__ import annotations

import argparse
import os
import threading
import time
from typing import Any

import numpy as np

#: Fraction of the samples left out at the start (imports, discovery, first allocations).
WARMUP = 0.2


def rss_mb(pid: int) -> float | None:
    """Resident set size of a process (MB), None once it is gone."""
    try:
        for line in open(f"/proc/{pid}/status", encoding="ascii"):  # noqa: SIM115
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    except OSError:
        return None
    return None


def growth(samples: list[tuple[float, float]], *, warmup: float = WARMUP) -> dict[str, Any]:
    """RSS growth (MB/min) of ``(wall s, RSS MB)`` samples: the slope after the warm-up."""
    use = samples[int(len(samples) * warmup) :]
    if len(use) < 3:
        return {"samples": len(samples), "rss_growth_mb_per_min": None}
    t = np.array([s[0] for s in use]) / 60.0
    m = np.array([s[1] for s in use])
    slope = float(np.polyfit(t - t[0], m, 1)[0])
    return {
        "samples": len(samples),
        "rss_start_mb": float(m[0]),
        "rss_end_mb": float(m[-1]),
        "rss_max_mb": float(m.max()),
        "window_s": float(60.0 * (t[-1] - t[0])),
        "rss_growth_mb_per_min": slope,
    }


def run_soak(
    *, mode: str = "rate", duration: float = 600.0, interval: float = 1.0, timeout: float = 3600.0
) -> dict[str, Any]:
    """Run ``duration`` simulated seconds and report each process's RSS growth."""
    from vibrogyro_ros.runner import Runner, RunOptions

    runner = Runner(RunOptions(mode=mode, duration=duration, timeout=timeout))
    series: dict[str, list[tuple[float, float]]] = {"runner": []}
    stop = threading.Event()
    t0 = time.monotonic()

    def sample() -> None:
        while not stop.wait(interval):
            sim_t = runner.mon.last_clock_t
            if sim_t is None or sim_t >= duration - 1e-9:
                continue  # only while the simulation runs: not start-up, not the stop
            now = time.monotonic() - t0
            pids = {"runner": os.getpid()}
            pids.update({p.spec.name: p.proc.pid for p in list(runner.procs) if p.alive()})
            for name, pid in pids.items():
                mb = rss_mb(pid)
                if mb is not None:
                    series.setdefault(name, []).append((now, mb))

    sampler = threading.Thread(target=sample, daemon=True)
    sampler.start()
    try:
        summary = runner.run()
    finally:
        stop.set()
        sampler.join()
    return {
        "benchmark": "soak",
        "mode": mode,
        "sim_time": summary["sim_time"],
        "wall_time": summary["wall_time_total"],
        "real_time_factor": summary.get("real_time_factor"),
        "imu_messages": summary["imu_messages"],
        "imu_truth_messages": summary["imu_truth_messages"],
        "dropped_batches": summary["dropped_batches"],
        "interval_s": interval,
        "warmup_fraction": WARMUP,
        "processes": {name: growth(s) for name, s in series.items()},
        "cpu_count": os.cpu_count(),
        "exit_codes": summary["exit_codes"],
    }


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``vibrogyro bench soak``."""
    parser.add_argument("--mode", default="rate", help="operating mode (rate)")
    parser.add_argument("--duration", type=float, default=600.0, help="simulated seconds (600)")
    parser.add_argument("--interval", type=float, default=1.0, help="RSS sampling period, s (1)")
    parser.add_argument("--timeout", type=float, default=3600.0, help="wall-clock limit, s")


def run(args: argparse.Namespace) -> dict[str, Any]:
    """``vibrogyro bench soak``: :func:`run_soak` with the command's options."""
    return run_soak(
        mode=args.mode, duration=args.duration, interval=args.interval, timeout=args.timeout
    )
