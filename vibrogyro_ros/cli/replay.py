"""``vibrogyro replay IN.mcap --out OUT.mcap [--params-file F.yaml]``: offline estimator run.

Re-runs the estimator over the recorded ``mass_state_batch`` messages
(:func:`vibrogyro_ros.replay.replay`) and writes a new recording with the replayed
``imu`` / ``identification`` in place of the recorded ones. Estimator parameters come from
the recording's run configuration, overridden by ``--params-file`` (ROS 2 parameter YAML:
``/**`` and ``estimator_node`` sections). Prints a JSON report.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from vibrogyro_ros.cli.analyze import ProgressBar
from vibrogyro_ros.cli.common import CliError, params_file, print_json, recording_file
from vibrogyro_ros.mcap_io.reader import McapError
from vibrogyro_ros.mcap_io.runconfig import load_params_file
from vibrogyro_ros.mcap_io.writer import WriterOptions
from vibrogyro_ros.replay import replay


def handle(args: argparse.Namespace) -> int:
    """Run the replay; the exit code is 0, 1 or 2.

    0 on success; 1 when input batches were rejected or had gaps (the output is complete
    and valid, one line on stderr says what was skipped); 2 (via CliError) for bad input.
    """
    src, dst = Path(args.input), Path(args.out)
    overrides = load_params_file(args.params_file) if args.params_file else None
    try:
        report = replay(
            src,
            dst,
            overrides=overrides,
            options=WriterOptions(compression=args.compression),
            progress=ProgressBar(),
        )
    except McapError as exc:
        raise CliError(str(exc)) from None
    print_json(report.as_dict())
    if report.rejected_batches or report.gaps:
        why = f" (first: {report.first_rejection})" if report.first_rejection else ""
        sys.stderr.write(
            f"vibrogyro replay: warning: {report.rejected_batches} of {report.batches} batches "
            f"rejected{why}, {report.gaps} time gaps (the estimator restarted after each); "
            f"{dst} holds the estimates of the rest\n"
        )
        return 1
    return 0


def register(subparsers: Any) -> None:
    """Add the ``replay`` sub-command."""
    p = subparsers.add_parser(
        "replay", help="re-run the estimator offline over a recording", description=__doc__
    )
    p.add_argument("input", metavar="IN.mcap", type=recording_file)
    p.add_argument("--out", required=True, metavar="OUT.mcap", help="new recording")
    p.add_argument(
        "--params-file",
        metavar="F.yaml",
        type=params_file,
        help="estimator parameters to use instead",
    )
    p.add_argument("--compression", choices=("none", "zstd", "lz4"), default="zstd")
    p.set_defaults(func=handle)
