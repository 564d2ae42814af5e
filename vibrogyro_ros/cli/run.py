"""``vibrogyro run``: the nodes of one operating mode as separate processes over DDS.

See :mod:`vibrogyro_ros.runner`: DDS on loopback, discovery waited for, the run followed in
simulation time, SIGINT at the end, a summary of the estimates against ``imu_truth``.
"""

from __future__ import annotations

import argparse
import importlib.util
import sys
from typing import Any

from vibrogyro_ros.cli.common import CliError, params_file, positive_seconds, print_json
from vibrogyro_ros.contract import MODES, live_url
from vibrogyro_ros.core.parameters import parameter, value_range

DESCRIPTION = """\
Run the simulated gyroscope as ROS 2 nodes in separate processes (profile_node -> sim_node ->
estimator_node, plus recorder_node with --out), over Fast DDS confined to this machine, for
--duration seconds of SIMULATION time, then stop them with SIGINT and print a summary:
rate and angle error of the estimator's imu against imu_truth, samples received, dropped
batches, real-time factor.

Modes: rate  - free oscillation, time-varying rate by eq. (22)
       angle - free line oscillation, rotation angle by eq. (8)
       forced - y driven at the resonance, rate from the x/y amplitude ratio (eqs. 3-5)
       identify - forcing (28), stiffness identification (paper's case 1, omega = 3, 4)
       ftr - closed loop: drive loop and force-to-rebalance, rate from the rebalance force
       whole_angle - closed loop: energy and quadrature control, angle by eq. (8)
Parameters come from the package's config/<mode>.yaml, then --params-file (standard
ROS 2 YAML, e.g. '/**: {ros__parameters: {eps: 5.0}}'), then --duration.
"""


def register(subparsers: Any) -> None:
    """Add the ``run`` sub-command."""
    p = subparsers.add_parser(
        "run",
        help="run the ROS 2 nodes of a mode over DDS and print a summary",
        description=DESCRIPTION,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--mode", choices=MODES, default="rate", help="operating mode (default rate)")
    p.add_argument(
        "--duration",
        type=positive_seconds,
        default=None,
        help="simulated seconds (default: the mode's)",
    )
    p.add_argument(
        "--params-file", default=None, type=params_file, help="ROS 2 parameter YAML applied last"
    )
    p.add_argument("--out", default=None, help="also record the topics to this MCAP file")
    p.add_argument("--json", action="store_true", help="print the summary as one JSON object")
    p.add_argument(
        "--timeout", type=positive_seconds, default=600.0, help="wall-clock limit in seconds (600)"
    )
    p.add_argument(
        "--live",
        action="store_true",
        help="serve the run on a Foxglove WebSocket on 127.0.0.1 (paced to 1x wall time unless "
        "the parameters set max_real_time_factor); see docs/foxglove.md",
    )
    p.add_argument(
        "--live-port",
        type=live_port,
        default=None,
        help=f"port of the live view (default {parameter('live_bridge', 'port').default})",
    )
    p.set_defaults(func=handle)


def live_port(text: str) -> int:
    """A TCP port in live_bridge's ``port`` range (argparse type)."""
    lo, hi = value_range("live_bridge", "port")
    try:
        port = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from None
    if not lo <= port <= hi:
        raise argparse.ArgumentTypeError(f"must be in {lo:g}..{hi:g}, got {port}")
    return port


def handle(args: argparse.Namespace) -> int:
    """Run and print the summary; exit 1 if the run failed, lost messages or refused input."""
    if args.out and importlib.util.find_spec("vibrogyro_ros.nodes.recorder_node") is None:
        raise CliError("--out: recorder_node is not part of this build")
    from vibrogyro_ros.runner import RunError, RunOptions, format_summary, run

    opts = RunOptions(
        mode=args.mode,
        duration=args.duration,
        params_file=args.params_file,
        out=args.out,
        timeout=args.timeout,
        live_port=_live(args),
    )
    for line in opts.unapplied_parameters():
        # as ROS 2 would, the run goes on without them; a misspelt name must not pass unseen
        sys.stderr.write(f"vibrogyro run: warning: {args.params_file}: {line} (ignored)\n")
    if opts.live_port is not None:
        sys.stderr.write(
            f"vibrogyro run: live view on {live_url(opts.live_port)} "
            "(Foxglove: Open connection, Foxglove WebSocket)\n"
        )
    try:
        summary = run(opts)
    except RunError as exc:
        sys.stderr.write(f"vibrogyro run: failed: {exc}\n")
        return 1
    if args.json:
        print_json(summary)
    else:
        sys.stdout.write(format_summary(summary) + "\n")
    bad_exit = any(code not in (0, -2) for code in summary["exit_codes"].values())
    for fault in summary.get("input_faults", ()):
        # refused or foreign input fails the run (its reasons and counts, on stderr too)
        sys.stderr.write(f"vibrogyro run: failed: {fault}\n")
    lost = summary.get("recording_missing")
    if lost:
        sys.stderr.write(f"vibrogyro run: the recording misses messages: {lost}\n")
    failed = summary["dropped_batches"] or bad_exit or lost or summary.get("input_faults")
    return 1 if failed else 0


def _live(args: argparse.Namespace) -> int | None:
    """The live view's port: ``--live-port`` implies ``--live``."""
    if args.live_port is not None:
        return int(args.live_port)
    return int(parameter("live_bridge", "port").default) if args.live else None
