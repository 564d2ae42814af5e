"""Entry point of the ``vibrogyro`` command: builds the parser from the sub-command modules.

Each sub-command module exposes ``register(subparsers)`` which adds its parser and sets
``func`` (called with the parsed namespace, returning an exit code). User errors
(:class:`CliError`, :class:`ValueError`, :class:`OSError`) become one line on stderr and
exit code 2, never a traceback.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

from vibrogyro_ros.allocator import tune_allocator
from vibrogyro_ros.cli.common import CliError

#: Sub-command modules under ``vibrogyro_ros.cli``, in help order.
SUBCOMMANDS = (
    "run",
    "identify",
    "trim",
    "replay",
    "analyze",
    "mcap_tools",
    "noise",
    "bench",
    "parameters",
    "commands",
    "sweep",
)


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # type: ignore[override]
        # One clear line and exit 2 (argparse prints the whole usage block otherwise).
        sys.stderr.write(f"{self.prog}: error: {message}\n")
        raise SystemExit(2)


def build_parser() -> argparse.ArgumentParser:
    """The full ``vibrogyro`` parser with every available sub-command."""
    parser = _Parser(
        prog="vibrogyro",
        description=(
            "Physics-level vibratory (Coriolis) gyroscope after Bugrov (2005): simulate the "
            "resonator, estimate rate and angle, identify the suspension, record to MCAP."
        ),
    )
    subs = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    subs.required = True
    for name in SUBCOMMANDS:
        try:
            module = importlib.import_module(f"vibrogyro_ros.cli.{name}")
        except ModuleNotFoundError as exc:
            if exc.name == f"vibrogyro_ros.cli.{name}":
                continue  # sub-command not part of this build
            raise
        module.register(subs)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; return the process exit code."""
    tune_allocator()
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except (CliError, ValueError, OSError) as exc:
        sys.stderr.write(f"vibrogyro {args.command}: error: {exc}\n")
        return 2
    except KeyboardInterrupt:
        sys.stderr.write(f"vibrogyro {args.command}: interrupted\n")
        return 130


if __name__ == "__main__":
    sys.exit(main())
