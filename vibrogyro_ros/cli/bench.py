"""``vibrogyro bench {core,pipeline,mcap}``: benchmarks printed as one JSON object.

``pipeline`` (here): sim_node -> estimator_node in separate processes over DDS at
ωn = 2π·10 kHz, 32 samples per period, every sample on ``mass_state_batch``; reports the
real-time factor, samples delivered, batches dropped and the Imu latency. ``core`` and
``mcap`` call ``vibrogyro_ros.bench_core.run(args)`` and ``vibrogyro_ros.bench.mcap.run(args)``
(imported only when chosen; a module may add its options with ``add_arguments(parser)``).
"""

from __future__ import annotations

import argparse
import importlib
import math
import os
from typing import Any

from vibrogyro_ros.cli.common import CliError, print_json

#: Benchmark resonator: ωn = 2π·10 kHz (a real device's order, paper's remark).
BENCH_OMEGA_N = 2.0 * math.pi * 1.0e4
BENCH_SAMPLES_PER_PERIOD = 32
#: Other benchmarks: sub-command -> module providing ``run(args) -> dict``.
EXTERNAL = {"core": "vibrogyro_ros.bench_core", "mcap": "vibrogyro_ros.bench.mcap"}


def register(subparsers: Any) -> None:
    """Add the ``bench`` sub-command and its three benchmarks."""
    p = subparsers.add_parser("bench", help="benchmarks (JSON on stdout)")
    subs = p.add_subparsers(dest="bench", metavar="BENCH")
    subs.required = True
    pp = subs.add_parser(
        "pipeline",
        help="sim_node -> estimator_node over DDS at 10 kHz: real-time factor, drops, latency",
    )
    pp.add_argument("--duration", type=float, default=20.0, help="simulated seconds (20)")
    pp.add_argument(
        "--batch-samples", type=int, default=32000, help="samples per batch message (32000)"
    )
    pp.add_argument(
        "--decimation",
        type=int,
        default=32000,
        help="samples per Imu output (32000 = 10 Hz, keeping the monitor's own load small); "
        "every sample still reaches the estimator",
    )
    pp.add_argument("--omega-z", type=float, default=1.0, help="constant base rate, rad/s (1)")
    pp.add_argument("--timeout", type=float, default=600.0, help="wall-clock limit, s (600)")
    pp.set_defaults(func=handle_pipeline)
    for name, module in EXTERNAL.items():
        sp = subs.add_parser(name, help=f"benchmark from {module}")
        adder = _optional_adder(module)
        if adder is not None:
            adder(sp)
        sp.set_defaults(func=_external(module))


def _optional_adder(module: str) -> Any:
    # the module is imported here only if it exists and is cheap enough to ask for options
    if importlib.util.find_spec(module) is None:
        return None
    return getattr(importlib.import_module(module), "add_arguments", None)


def _external(module: str) -> Any:
    def handler(args: argparse.Namespace) -> int:
        try:
            mod = importlib.import_module(module)
        except ModuleNotFoundError as exc:
            raise CliError(f"bench {args.bench}: {module} is not part of this build") from exc
        print_json(mod.run(args))
        return 0

    return handler


def pipeline_options(args: argparse.Namespace) -> Any:
    """RunOptions of the pipeline benchmark (no profile node: a constant rate parameter)."""
    from vibrogyro_ros.runner import RunOptions

    w = BENCH_OMEGA_N
    if args.batch_samples < 2 or args.decimation < 1:
        raise CliError("--batch-samples must be >= 2 and --decimation >= 1")
    if not (math.isfinite(args.duration) and args.duration > 0.0):
        raise CliError("--duration must be > 0")
    shared = {
        "omega_n": w,
        "samples_per_period": BENCH_SAMPLES_PER_PERIOD,
        "decimation": args.decimation,
        "eps": 0.0,
    }
    sim = dict(shared)
    sim.update(
        batch_samples=args.batch_samples,
        rate_source="parameter",
        omega_z=args.omega_z,
        # elliptic start (b/a = 1/2): x² + y² never vanishes
        initial_state=[1e-6, 0.0, 0.0, 0.5 * w * 1e-6],
    )
    est = dict(shared)
    est["omega_z0"] = args.omega_z
    return RunOptions(
        mode="rate",
        duration=args.duration,
        overrides={"sim_node": sim, "estimator_node": est},
        without=("profile_node",),
        timeout=args.timeout,
    )


def handle_pipeline(args: argparse.Namespace) -> int:
    """Run the pipeline benchmark and print its JSON."""
    from vibrogyro_ros.runner import RunError, run

    opts = pipeline_options(args)
    try:
        s = run(opts)
    except RunError as exc:
        raise CliError(f"bench pipeline: {exc}") from None
    delivered = s["samples"] == s["samples_expected"] and s["missing_samples"] == 0
    rtf = s.get("real_time_factor")
    out = {
        "benchmark": "pipeline",
        "omega_n_hz": BENCH_OMEGA_N / (2.0 * math.pi),
        "samples_per_period": BENCH_SAMPLES_PER_PERIOD,
        "dt": s["dt"],
        "sim_time": s["sim_time"],
        "batch_samples": args.batch_samples,
        "imu_decimation": args.decimation,
        "samples_expected": s["samples_expected"],
        "samples_received": s["samples"],
        "every_sample_delivered": delivered,
        "batches": s["batches"],
        "batches_dropped": s["dropped_batches"],
        "wall_time": s.get("wall_time"),
        "real_time_factor": rtf,
        "samples_per_second": None if rtf is None else rtf / s["dt"],
        "imu_messages": s["imu_messages"],
        "imu_latency_median_s": s.get("imu_latency_median_s"),
        "imu_latency_p99_s": s.get("imu_latency_p99_s"),
        "rate_error_max": s.get("rate_error_max"),
        "target_real_time_factor": 10.0,
        "target_met": bool(delivered and s["dropped_batches"] == 0 and (rtf or 0.0) >= 10.0),
        "transport": "Fast DDS, reliable KEEP_ALL, SHM 32 MiB + UDPv4 127.0.0.1 "
        f"({os.environ.get('FASTDDS_DEFAULT_PROFILES_FILE', 'package profile')})",
        "cpu_count": os.cpu_count(),
        "exit_codes": s["exit_codes"],
    }
    print_json(out)
    return 0 if out["batches_dropped"] == 0 and delivered else 1
