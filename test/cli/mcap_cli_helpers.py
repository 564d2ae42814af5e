"""Helpers of the MCAP CLI tests (replay, analyze, mcap): run ``vibrogyro`` as a subprocess."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

DATA = Path(__file__).resolve().parents[1] / "data"


def vibrogyro(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess[str]:
    """Run ``vibrogyro ARGS`` in a fresh interpreter (real exit code, stdout, stderr)."""
    return subprocess.run(
        [sys.executable, "-m", "vibrogyro_ros.cli.main", *args],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=cwd,
        check=False,
    )


def assert_clean_error(proc: subprocess.CompletedProcess[str], pattern: str) -> None:
    """Exit 2, one line on stderr matching ``pattern``, no traceback."""
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert "Traceback" not in proc.stderr
    import re

    assert re.search(pattern, lines[0]), lines[0]
