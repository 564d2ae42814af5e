"""Test set-up of the core tests: ``test/core`` on ``sys.path`` for its subdirectories.

The shared helpers here (``_reference``, the DOP853 reference) are imported by name from
tests in subdirectories too, which pytest's rootdir-relative imports would not find.
"""

from __future__ import annotations

import sys
from pathlib import Path

_HERE = str(Path(__file__).resolve().parent)
if _HERE not in sys.path:
    sys.path.insert(0, _HERE)
