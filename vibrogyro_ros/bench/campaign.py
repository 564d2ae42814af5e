"""The campaign benchmark: throughput of ``vibrogyro sweep`` on 1 and on 2 Dask workers.

One campaign of ``--runs`` consumer-MEMS devices (forced mode, thermal and pick-off noise,
``--duration`` simulated seconds each, a mass tolerance drawn per device), run on a
LocalCluster of one worker and then of two (each into its own temporary directory). For
each: the wall time from the first submission to the last row, the runs per second, the
summed compute time of the runs as the jobs measured it, and the scheduling overhead
``1 - compute / (workers x wall)`` (the share of the workers' time not spent in a run:
scheduling, transfers of the chunk states, writing rows). The speedup is the two-worker
throughput over the one-worker one; ``rows_identical`` checks that both gave the same rows.
Targets (issue 21): speedup >= 1.7 and overhead <= 5 % on a 2-core machine, with >= 20
runs of >= 1 s each.

The machine's own ceiling is measured beside it, in the same run: the same runs as plain
jobs (``job.run_whole``) in a process pool of one and of two processes, without Dask.
``ceiling_speedup`` is what two cores give this work at all (below 2 when the two virtual
cores share one physical core, or other work takes one); ``speedup_of_ceiling`` is Dask's
share of it.
"""

from __future__ import annotations

import argparse
import os
import statistics
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

from vibrogyro_ros.campaign import results
from vibrogyro_ros.campaign.engine import run_campaign
from vibrogyro_ros.campaign.job import TIMING_COLUMNS, run_whole
from vibrogyro_ros.campaign.plan import Planner
from vibrogyro_ros.campaign.spec import parse_spec


def add_arguments(p: argparse.ArgumentParser) -> None:
    """The benchmark's options."""
    p.add_argument("--runs", type=int, default=20, help="runs in the campaign (20)")
    p.add_argument(
        "--duration", type=float, default=8.0, help="simulated seconds per run (8: >= 1 s each)"
    )
    p.add_argument("--chunk", type=float, default=4.0, help="simulated seconds per task (4)")


def bench_spec(*, runs: int, duration: float, chunk: float) -> dict[str, Any]:
    """The benchmark's campaign spec."""
    return {
        "mode": "forced",
        "base": "consumer_mems",
        "duration": duration,
        "devices": runs,
        "seed": 21,
        "chunk": chunk,
        "settle": 0.0,
        "vary": {"mass": {"dist": "normal", "rel_std": 0.05}},
    }


def _strip(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    return [{k: v for k, v in r.items() if k not in TIMING_COLUMNS} for r in rows]


def _pool_wall(spec: Any, processes: int) -> float:
    """Wall seconds of every run of ``spec`` as plain jobs in a pool of ``processes``."""
    planner = Planner(spec)
    setups = [planner.setup(i) for i in range(spec.runs)]
    with ProcessPoolExecutor(max_workers=processes) as pool:
        list(pool.map(run_whole, setups[:processes]))  # start-up and imports, not timed
        t0 = time.perf_counter()
        list(pool.map(run_whole, setups))
        return time.perf_counter() - t0


def run(args: argparse.Namespace) -> dict[str, Any]:
    """Run the benchmark; its JSON."""
    if args.runs < 1 or not args.duration > 0 or not args.chunk > 0:
        raise ValueError("runs: need --runs >= 1, --duration > 0 and --chunk > 0")
    spec = parse_spec(bench_spec(runs=args.runs, duration=args.duration, chunk=args.chunk))
    out: dict[str, Any] = {
        "runs": spec.runs,
        "sim_seconds_per_run": args.duration,
        "cpus": len(os.sched_getaffinity(0)),
        # other work on the machine slows the two-worker run most: say how loaded it was
        "load_average_before": os.getloadavg()[0],
    }
    rows = {}
    with tempfile.TemporaryDirectory(prefix="vibrogyro-bench-campaign-") as tmp:
        for n, key in ((1, "one_worker"), (2, "two_workers")):
            d = Path(tmp) / key
            r = run_campaign(spec, d, workers=n, progress=None)
            rows[key] = results.read_rows(d)
            times = [float(x["compute_time"]) for x in rows[key]]
            out[key] = {
                "workers": r.workers,
                "wall_s": r.wall_time,
                "runs_per_s": r.computed / r.wall_time,
                "compute_s": r.compute_time,
                # the runs' CPU over their wall time: below 1 when other work took the cores
                "cpu_share": r.cpu_time / r.compute_time if r.compute_time > 0 else None,
                "run_compute_median_s": statistics.median(times),
                "run_compute_min_s": min(times),
                "tasks": r.tasks,
                "overhead": 1.0 - r.compute_time / (r.workers * r.wall_time),
            }
    pool = {n: _pool_wall(spec, n) for n in (1, 2)}
    out["load_average_after"] = os.getloadavg()[0]
    out["speedup"] = out["two_workers"]["runs_per_s"] / out["one_worker"]["runs_per_s"]
    out["pool_wall_s"] = {"one_process": pool[1], "two_processes": pool[2]}
    out["ceiling_speedup"] = pool[1] / pool[2]
    out["speedup_of_ceiling"] = out["speedup"] / out["ceiling_speedup"]
    out["rows_identical"] = _strip(rows["one_worker"]) == _strip(rows["two_workers"])
    over = max(out["one_worker"]["overhead"], out["two_workers"]["overhead"])
    out["targets"] = {
        "speedup_min": 1.7,
        "overhead_max": 0.05,
        "runs_of_at_least_1s": out["one_worker"]["run_compute_min_s"] >= 1.0,
        "met": out["speedup"] >= 1.7 and over <= 0.05 and spec.runs >= 20,
    }
    return out
