"""``vibrogyro bench NAME``: one benchmark, one JSON object (docs/cli.md lists them).

``pipeline``: :func:`vibrogyro_ros.bench.pipeline.run_pipeline` (sim_node -> estimator_node
over DDS: real-time factor, samples delivered, batches dropped, Imu latency). ``core``,
``mcap``, ``soak``, ``flood``, ``consistency`` (stated variances against errors),
``loop_pickoff`` (pick-off noise in the closed loop) and ``campaign`` call ``run(args)``
of ``vibrogyro_ros.bench.<name>``
(imported only when chosen; a module may add its options with ``add_arguments(parser)``).
"""

from __future__ import annotations

import argparse
import importlib
import math
import re
from typing import Any

from vibrogyro_ros.cli.common import CliError, print_json

#: Other benchmarks: sub-command -> module providing ``run(args) -> dict``.
EXTERNAL = {
    "core": "vibrogyro_ros.bench.core",
    "mcap": "vibrogyro_ros.bench.mcap",
    "campaign": "vibrogyro_ros.bench.campaign",
    "soak": "vibrogyro_ros.bench.soak",
    "flood": "vibrogyro_ros.bench.flood",
    "consistency": "vibrogyro_ros.bench.consistency",
    "loop_pickoff": "vibrogyro_ros.bench.loop_pickoff",
}


def register(subparsers: Any) -> None:
    """Add the ``bench`` sub-command and its benchmarks."""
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
    pp.add_argument(
        "--out",
        default=None,
        help="also run it recording every topic to this MCAP file (the 'recording' object)",
    )
    pp.set_defaults(func=handle_pipeline)
    for name, module in EXTERNAL.items():
        sp = subs.add_parser(name, help=_summary(module))
        adder = _optional_adder(module)
        if adder is not None:
            adder(sp)
        sp.set_defaults(func=_external(module))


def _summary(module: str) -> str:
    """The benchmark module's docstring's first line, without its command name."""
    if importlib.util.find_spec(module) is None:
        return "not part of this build"
    doc = (importlib.import_module(module).__doc__ or module).strip().splitlines()[0]
    doc = re.sub(r"^``vibrogyro bench \w+``: |^The \w+ benchmark: ", "", doc)
    return doc.replace("``", "").rstrip(".")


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
        from vibrogyro_ros.runner import RunError

        try:
            out = mod.run(args)
        except RunError as exc:
            raise CliError(f"bench {args.bench}: {exc}") from None
        print_json(out)
        return 0

    return handler


def handle_pipeline(args: argparse.Namespace) -> int:
    """Run the pipeline benchmark (:mod:`vibrogyro_ros.bench.pipeline`) and print its JSON."""
    from vibrogyro_ros.bench.pipeline import run_pipeline
    from vibrogyro_ros.runner import RunError

    if args.batch_samples < 2 or args.decimation < 1:
        raise CliError("--batch-samples must be >= 2 and --decimation >= 1")
    if not (math.isfinite(args.duration) and args.duration > 0.0):
        raise CliError("--duration must be > 0")
    try:
        out = run_pipeline(
            duration=args.duration,
            batch_samples=args.batch_samples,
            decimation=args.decimation,
            omega_z=args.omega_z,
            timeout=args.timeout,
            out=args.out,
        )
    except RunError as exc:
        raise CliError(f"bench pipeline: {exc}") from None
    print_json(out)
    kept = out.get("recording", {}).get("every_message_kept", True)
    return 0 if out["batches_dropped"] == 0 and out["every_sample_delivered"] and kept else 1
