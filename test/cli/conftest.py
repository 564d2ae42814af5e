"""Helpers of the CLI tests: run ``vibrogyro`` as a real subprocess."""

from __future__ import annotations

import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

import pytest

DATA = Path(__file__).resolve().parents[1] / "data"


@pytest.fixture
def vibrogyro() -> Callable[..., subprocess.CompletedProcess[str]]:
    def run(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess[str]:
        return subprocess.run(
            [sys.executable, "-m", "vibrogyro_ros.cli.main", *args],
            capture_output=True,
            text=True,
            timeout=120,
            cwd=cwd,
            check=False,
        )

    return run


def assert_clean_error(proc: subprocess.CompletedProcess[str], pattern: str) -> None:
    """Exit 2, one line on stderr matching ``pattern``, no traceback."""
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert "Traceback" not in proc.stderr
    import re

    assert re.search(pattern, lines[0]), lines[0]
