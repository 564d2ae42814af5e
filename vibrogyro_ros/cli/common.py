"""Shared pieces of the command line: the error type, argument types, figures and JSON.

The argument types return the value or raise ``argparse.ArgumentTypeError`` with a one-line
reason, which the parser prints after the option's name.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from typing import Any

from vibrogyro_ros.core.files import (
    MAX_PARAMS_BYTES,
    MAX_RECORDING_BYTES,
    FileInputError,
    check_input,
)


class CliError(Exception):
    """A user-facing error: printed as one line on stderr, exit code 2."""


def finite_float(text: str) -> float:
    """A finite number."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"must be finite, got {text!r}")
    return value


def whole_number(text: str) -> int:
    """An integer."""
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a whole number: {text!r}") from None


def positive_int(text: str) -> int:
    """An integer >= 1."""
    value = whole_number(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {text!r}")
    return value


def positive_seconds(text: str) -> float:
    """A finite duration > 0 (s)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not value > 0.0 or value == math.inf:
        raise argparse.ArgumentTypeError(f"must be a positive number of seconds, got {text!r}")
    return value


def _input_file(text: str, cap: int) -> str:
    try:
        check_input(text, what="file", cap=cap)
    except FileInputError as exc:
        # the parser prints "argument IN: <reason>": the reason without the "file: " prefix
        raise argparse.ArgumentTypeError(str(exc).removeprefix("file: ")) from None
    return text


def recording_file(text: str) -> str:
    """An MCAP recording to read: a regular file (not a FIFO or device) under the cap."""
    return _input_file(text, MAX_RECORDING_BYTES)


def params_file(text: str) -> str:
    """A ROS 2 parameter file to read: a regular file (not a FIFO or device) under the cap."""
    return _input_file(text, MAX_PARAMS_BYTES)


def _clean(obj: Any) -> Any:
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    if isinstance(obj, dict):
        return {k: _clean(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_clean(v) for v in obj]
    return obj


def number(v: Any, spec: str, *, missing: str = "-") -> str:
    """A figure as the text reports print it: ``missing`` for None or a non-finite float."""
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return missing
    return format(v, spec)


def print_json(obj: Any) -> None:
    """Print one JSON object at full float precision (non-finite values become null)."""
    sys.stdout.write(json.dumps(_clean(obj), indent=2, allow_nan=False) + "\n")
