"""``vibrogyro sweep``: a campaign of runs on Dask, and its report.

Parsing and printing only: the spec is :mod:`vibrogyro_ros.campaign.spec`, the engine
:mod:`vibrogyro_ros.campaign.engine`, the report :mod:`vibrogyro_ros.campaign.report`
(``docs/campaigns.md``).
"""

from __future__ import annotations

import argparse
import importlib.util
import sys
from typing import Any

from vibrogyro_ros.cli.common import CliError, positive_int, print_json, whole_number

DESCRIPTION = """\
Run a campaign: Monte Carlo draws and parameter grids of pure-core runs (no DDS; the same
code as the nodes) on Dask, one row per run in Parquet under --out. A LocalCluster of one
worker process per core by default (--workers N), or an existing Dask scheduler
(--scheduler tcp://HOST:PORT). A rerun with the same spec and --out computes only the runs
without a row. --mcap writes the full record of chosen runs (rerun in this process) as
MCAP under --out/mcap. With --report DIR: summary tables and PNG plots of a campaign.
"""


def _runs(text: str) -> list[int]:
    try:
        return [whole_number(t) for t in text.split(",") if t.strip()]
    except argparse.ArgumentTypeError as exc:
        raise argparse.ArgumentTypeError(f"run indices, comma separated: {exc}") from None


def register(subparsers: Any) -> None:
    """Add the ``sweep`` sub-command."""
    p = subparsers.add_parser(
        "sweep",
        help="run a Monte Carlo / parameter campaign on Dask, or report on one",
        description=DESCRIPTION,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("spec", nargs="?", help="campaign spec (YAML, docs/campaigns.md)")
    p.add_argument("--out", help="campaign directory (rows, records, report)")
    where = p.add_mutually_exclusive_group()
    where.add_argument("--scheduler", help="address of a running Dask scheduler")
    where.add_argument("--workers", type=positive_int, help="LocalCluster workers (one per core)")
    p.add_argument("--mcap", type=_runs, default=[], help="runs to write as MCAP, e.g. 3,17")
    p.add_argument(
        "--report", metavar="DIR", help="print the summary of a campaign, write its plots"
    )
    p.add_argument("--plots", metavar="DIR", help="with --report: where the PNGs go (DIR/report)")
    p.add_argument("--json", action="store_true", help="print the result as one JSON object")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=handle)


def _needs(*modules: str) -> None:
    missing = [m for m in modules if importlib.util.find_spec(m) is None]
    if missing:
        raise CliError(
            f"sweep: needs {', '.join(missing)} (pip install 'vibrogyro[campaign]', or "
            "rosdep install: package.xml)"
        )


def handle(args: argparse.Namespace) -> int:
    """Run the campaign (exit 1 if a run failed) or report on one."""
    _needs("pyarrow")
    if args.report is not None:
        if args.spec or args.out or args.scheduler or args.workers:
            raise CliError("--report: takes the campaign directory only")
        from vibrogyro_ros.campaign.report import format_summary, summarize, write_plots

        summary = summarize(args.report)
        summary["plots"] = [str(p) for p in write_plots(args.report, args.plots)]
        if args.json:
            print_json(summary)
        else:
            sys.stdout.write(format_summary(summary) + "\n")
            for p in summary["plots"]:
                sys.stdout.write(f"  plot: {p}\n")
        return 0
    if not args.spec or not args.out:
        raise CliError("need SPEC.yaml and --out DIR (or --report DIR)")
    _needs("dask", "distributed")
    from vibrogyro_ros.campaign.engine import run_campaign
    from vibrogyro_ros.campaign.plan import Planner
    from vibrogyro_ros.campaign.record import keep_records
    from vibrogyro_ros.campaign.spec import load_spec

    spec = load_spec(args.spec)
    progress = None if args.quiet or args.json else sys.stderr
    result = run_campaign(
        spec, args.out, scheduler=args.scheduler, workers=args.workers, progress=progress
    )
    runs = [*spec.mcap, *args.mcap]
    if runs:
        result.mcap = keep_records(Planner(spec), args.out, runs)
    if args.json:
        print_json(result.as_dict())
    else:
        r = result
        sys.stdout.write(
            f"vibrogyro sweep: {r.computed} runs computed ({r.already_done} already done) of "
            f"{r.runs} on {r.workers} workers in {r.wall_time:.3g} s wall, "
            f"{r.compute_time:.3g} s of run time; failed {r.failed}, invalid {r.invalid}\n"
            f"  rows: {args.out}/rows; report: vibrogyro sweep --report {args.out}\n"
        )
        for m in r.mcap:
            sys.stdout.write(f"  record: {m}\n")
    return 1 if result.failed else 0
