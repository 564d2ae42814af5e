"""``vibrogyro analyze IN.mcap [--json] [--plots DIR] [--settle S]``: estimates vs truth.

Prints a short human summary (or, with ``--json``, one JSON object whose keys are listed
in ``docs/mcap.md``) of :func:`vibrogyro_ros.analysis.analyze_file`; ``--plots`` writes the
PNG figures. A progress bar is drawn on stderr only when stderr is a terminal.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from vibrogyro_ros.analysis import AnalysisOptions, analyze_file, write_plots
from vibrogyro_ros.cli.common import CliError, number, print_json, recording_file
from vibrogyro_ros.mcap_io.reader import McapError


class ProgressBar:
    """A one-line progress bar on a terminal; silent otherwise."""

    def __init__(self, stream: Any = None, *, width: int = 40) -> None:
        self.stream = stream if stream is not None else sys.stderr
        self.enabled = bool(getattr(self.stream, "isatty", lambda: False)())
        self.width = width
        self._last = -1

    def __call__(self, fraction: float) -> None:
        """Show ``fraction`` (0..1) done."""
        if not self.enabled:
            return
        pct = int(100 * min(max(fraction, 0.0), 1.0))
        if pct == self._last:
            return
        self._last = pct
        filled = self.width * pct // 100
        self.stream.write(f"\r[{'#' * filled}{'.' * (self.width - filled)}] {pct:3d}%")
        if pct == 100:
            self.stream.write("\n")
        self.stream.flush()


def _fmt(v: Any) -> str:
    return number(v, ".6g", missing="n/a")


def _human(s: dict[str, Any]) -> str:
    lines = [
        f"file: {s['file']}  (settled after {_fmt(s['settle_s'])} s, from the "
        f"{s.get('settle_source', 'recorded configuration')})"
    ]
    c = s["counts"]
    if c.get("before_settle"):
        lines.append(f"left out: {c['before_settle']} imu estimates stamped before settling")
    if s.get("note"):
        lines.append(f"note: {s['note']}")
    lines.append(
        f"messages: imu {c['imu']}, imu_truth {c['imu_truth']}, paired after settling "
        f"{c['paired']}, identification {c['identification']}"
    )
    if c.get("no_rate_estimate") or c.get("no_angle_estimate"):
        lines.append(
            f"after settling, without a rate estimate {c['no_rate_estimate']}, without an "
            f"angle estimate {c['no_angle_estimate']} (REP 145 none, or not finite)"
        )
    if c.get("nonfinite_truth"):
        lines.append(
            f"imu_truth messages with a value that is not finite: {c['nonfinite_truth']} "
            "(left out; the truth is interpolated over them)"
        )
    for key, unit in (("rate_error", "rad/s"), ("angle_error", "rad")):
        e = s[key]
        lines.append(
            f"{key.replace('_', ' ')}: rms {_fmt(e['rms'])} {unit}, max {_fmt(e['max_abs'])} "
            f"{unit}, mean {_fmt(e['mean'])} {unit}"
        )
    a = s["allan"]
    if a:
        for k, label in (
            ("arw", "angle random walk (rad/√s)"),
            ("bias_instability", "bias instability (rad/s)"),
            ("rrw", "rate random walk (rad/s/√s)"),
        ):
            t = a[k]
            lines.append(
                f"{label}: "
                + (
                    "not in the curve"
                    if t is None
                    else f"{t['value']:.4g} [{t['lo']:.3g}, {t['hi']:.3g}]"
                )
            )
    limits = s["limits"]
    if limits:
        lines.append(
            f"limits at {_fmt(limits['rate'])} rad/s: thermal ARW {_fmt(limits['thermal_arw'])}"
            f" rad/√s, Cramér–Rao {_fmt(limits['crb_arw'])} rad/√s; measured / theoretical "
            f"Allan deviation {_fmt(limits['allan_ratio'])}, ARW / limit "
            f"{_fmt(limits['arw_ratio'])}"
        )
    ident = s["identification"]
    if ident:
        est = ident["estimated"]
        lines.append("identification: " + ", ".join(f"{k}={v:.6g}" for k, v in est.items()))
        if ident["error"]:
            lines.append(
                "identification error: "
                + ", ".join(f"{k}={v:.3g}" for k, v in ident["error"].items())
            )
    return "\n".join(lines)


def handle(args: argparse.Namespace) -> int:
    """Run the analysis; exit code 0, or 2 for a bad input (raised as CliError)."""
    if args.plots and Path(args.plots).exists() and not Path(args.plots).is_dir():
        # Before the analysis, which may take a while on a long recording.
        raise CliError(f"--plots: {args.plots} exists and is not a directory")
    try:
        opts = AnalysisOptions(settle=args.settle)
        result = analyze_file(args.input, options=opts, progress=ProgressBar())
    except McapError as exc:
        raise CliError(str(exc)) from None
    if args.plots:
        write_plots(result, args.plots)
    if args.json:
        print_json(result.summary)
    else:
        sys.stdout.write(_human(result.summary) + "\n")
    return 0


def register(subparsers: Any) -> None:
    """Add the ``analyze`` sub-command."""
    p = subparsers.add_parser(
        "analyze",
        help="compare imu with imu_truth in a recording (errors, Allan deviation, plots)",
        description=__doc__,
    )
    p.add_argument("input", metavar="IN.mcap", type=recording_file, help="recording to analyze")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--plots", metavar="DIR", help="write PNG figures into DIR")
    p.add_argument(
        "--settle",
        type=float,
        default=None,
        metavar="S",
        help="seconds after the first truth sample excluded (default: as vibrogyro run, the "
        "forced estimator's settling time, 28.5/eps, in forced mode, else 0)",
    )
    p.set_defaults(func=handle)
