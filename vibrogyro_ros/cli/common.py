"""Shared pieces of the command line: the error type and JSON output."""

from __future__ import annotations

import json
import math
import sys
from typing import Any


class CliError(Exception):
    """A user-facing error: printed as one line on stderr, exit code 2."""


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
