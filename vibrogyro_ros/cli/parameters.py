"""``vibrogyro parameters``: the reference of every node parameter, from the one table.

Renders :data:`vibrogyro_ros.core.parameters.TABLE` as Markdown, one table per node: what
``docs/parameters.md`` holds (``vibrogyro parameters --out docs/parameters.md``).
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from vibrogyro_ros.core.parameters import NODES, Parameter, node_parameters
from vibrogyro_ros.core.params import format_number

#: Path of the generated reference, relative to the repository root.
DOCS_PATH = Path("docs") / "parameters.md"

_HEADER = """\
# Node parameters

Every parameter of the vibrogyro nodes: its ROS type, default, range, whether it may change
while the node runs, unit and description. This file is generated from the one parameter
table, `vibrogyro_ros/core/parameters.py`, from which the nodes also build their ROS
descriptors and the configurations check their ranges; do not edit it by hand. Regenerate it
with `vibrogyro parameters --out docs/parameters.md`
(`test/cli/test_parameters_doc.py` fails when it is stale).
"""


def _default_cell(p: Parameter) -> str:
    d = list(p.default) if isinstance(p.default, tuple) else p.default
    return f"`{json.dumps(d)}`"


def _range_cell(p: Parameter) -> str:
    if p.lo is None or p.hi is None:
        return ""
    span = f"[{format_number(p.lo)}, {format_number(p.hi)}]"
    return f"each in {span}" if isinstance(p.default, tuple) else span


def _table(params: Sequence[Parameter]) -> list[str]:
    lines = [
        "| parameter | type | default | range | unit | runtime | description |",
        "|---|---|---|---|---|---|---|",
    ]
    for p in params:
        cells = (
            f"`{p.name}`",
            p.type_name,
            _default_cell(p),
            _range_cell(p),
            p.unit,
            "read-only" if p.read_only else "yes",
            p.description.replace("|", "\\|"),
        )
        lines.append("| " + " | ".join(cells) + " |")
    return lines


def markdown() -> str:
    """``docs/parameters.md``: the header, then one table per node."""
    lines = [_HEADER]
    for node in NODES:
        lines += [f"## {node}", ""]
        lines += _table(node_parameters(node))
        lines.append("")
    return "\n".join(lines)


def register(subparsers: Any) -> None:
    """Add the ``parameters`` sub-command."""
    p = subparsers.add_parser(
        "parameters", help="print the reference of every node parameter (Markdown)"
    )
    p.add_argument(
        "--out", default=None, metavar="PATH", help=f"write it to PATH (usually {DOCS_PATH})"
    )
    p.set_defaults(func=handle)


def handle(args: argparse.Namespace) -> int:
    """Print or write the reference."""
    text = markdown()
    if args.out is None:
        sys.stdout.write(text)
    else:
        Path(args.out).write_text(text, encoding="utf-8")
    return 0
