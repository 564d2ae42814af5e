"""``vibrogyro mcap info IN`` and ``vibrogyro mcap recover IN OUT``.

``info`` streams the file and prints (JSON) its profile, completeness, topics with types,
counts and time ranges, and the metadata records. ``recover`` rewrites an interrupted or
damaged recording as a complete indexed file (:func:`vibrogyro_ros.mcap_io.recover.recover`)
and prints what was kept; it exits 0 when something was recovered.
"""

from __future__ import annotations

import argparse
import sys
from typing import Any

from vibrogyro_ros.cli.common import CliError, print_json, recording_file
from vibrogyro_ros.mcap_io.reader import McapError, scan
from vibrogyro_ros.mcap_io.recover import recover


def _info(args: argparse.Namespace) -> int:
    try:
        r = scan(args.input, strict=not args.partial)
    except McapError as exc:
        raise CliError(str(exc)) from None
    print_json(
        {
            "file": args.input,
            "size_bytes": r.size,
            "profile": r.profile,
            "library": r.library,
            "complete": r.complete,
            "end_reason": r.end_reason,
            "chunks": r.chunks,
            "message_count": r.message_count,
            "topics": [
                {
                    "topic": t.topic,
                    "type": t.type,
                    "count": t.count,
                    "first_ns": t.first_ns,
                    "last_ns": t.last_ns,
                }
                for t in sorted(r.topics.values(), key=lambda t: t.topic)
            ],
            "metadata": r.metadata,
        }
    )
    return 0


def _recover(args: argparse.Namespace) -> int:
    try:
        report = recover(args.input, args.output, compression=args.compression)
    except McapError as exc:
        raise CliError(str(exc)) from None
    print_json(report.as_dict())
    if report.chunks_skipped:
        sys.stderr.write(
            f"vibrogyro mcap recover: warning: {report.chunks_skipped} damaged chunk(s) passed "
            f"over, their messages lost; {report.messages} messages kept\n"
        )
    return 0


def register(subparsers: Any) -> None:
    """Add the ``mcap`` sub-command with ``info`` and ``recover``."""
    p = subparsers.add_parser(
        "mcap", help="inspect or recover MCAP recordings", description=__doc__
    )
    sub = p.add_subparsers(dest="mcap_command", metavar="ACTION")
    sub.required = True
    info = sub.add_parser("info", help="topics, counts, time range, metadata (JSON)")
    info.add_argument("input", metavar="IN", type=recording_file)
    info.add_argument(
        "--partial", action="store_true", help="read an interrupted file up to the damage"
    )
    info.set_defaults(func=_info)
    rec = sub.add_parser("recover", help="rewrite an interrupted file as a complete one")
    rec.add_argument("input", metavar="IN", type=recording_file)
    rec.add_argument("output", metavar="OUT")
    rec.add_argument("--compression", choices=("none", "zstd", "lz4"), default="zstd")
    rec.set_defaults(func=_recover)
