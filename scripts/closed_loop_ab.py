"""Closed-loop throughput of an older commit and of this tree, timed alternately in one process.

Usage: ``python scripts/closed_loop_ab.py OLD_COMMIT [CASE ...]`` from the repository root,
with the tree on PYTHONPATH. The older commit's ``vibrogyro_ros`` is extracted
(``git archive``) into a temporary directory and imported under another package name, so
both versions run in the same process and share the machine's load: each case is run 7
times per version, alternately, and the fastest of each is kept. On a shared machine the
ratio is the figure to read. The allocator is tuned first, as the CLI and the nodes do
(:func:`vibrogyro_ros.allocator.tune_allocator`: a block's large temporaries then come
from the heap, not from fresh pages). Prints one JSON line per case.
"""

from __future__ import annotations

import importlib
import io
import json
import math
import subprocess
import sys
import tarfile
import tempfile
import time
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np

CASES = {
    "ftr_32": (32, "ftr", False),
    "ftr_32_thermal": (32, "ftr", True),
    "whole_angle_32": (32, "whole_angle", False),
    "drive_32": (32, "drive", False),
    "ftr_8": (8, "ftr", False),
    "ftr_64": (64, "ftr", False),
    "ftr_320": (320, "ftr", False),
}
SAMPLES = 32000


def _old_package(commit: str, into: Path) -> None:
    """``vibrogyro_ros`` at ``commit`` as the package ``vibrogyro_old`` under ``into``."""
    blob = subprocess.run(
        ["git", "archive", commit, "vibrogyro_ros"], check=True, capture_output=True
    ).stdout
    with tarfile.open(fileobj=io.BytesIO(blob)) as tar:
        tar.extractall(into, filter="data")
    root = into / "vibrogyro_ros"
    for path in root.rglob("*.py"):
        path.write_text(path.read_text().replace("vibrogyro_ros", "vibrogyro_old"))
    root.rename(into / "vibrogyro_old")


def _case(control: ModuleType, params: ModuleType, spu: int, mode: str, thermal: bool) -> Any:
    wn = 2.0 * math.pi * 1e4
    dt = 2.0 * math.pi / wn / 32
    eps = wn / 1e3
    p = params.ResonatorParams.isotropic(omega_n=wn, eps=eps)
    cfg = control.ControlConfig(
        mode=mode, amplitude=1e-6, omega_center=wn, eps=eps, samples_per_update=spu
    )
    noise = params.ThermalNoise(temperature=300.0, mass=2e-9) if thermal else None
    start = (1e-6, 0.0, 0.0, 0.0) if mode == "whole_angle" else (0.0,) * 4
    return lambda: control.run_closed_loop(
        p, cfg, dt=dt, n_updates=SAMPLES // spu, omega_z=10.0, state0=start, thermal=noise,
        rng=np.random.default_rng(1),
    )  # fmt: skip


def main(argv: list[str]) -> int:
    """Time the cases named in ``argv[1:]`` (all by default) at ``argv[0]`` and here."""
    if not argv:
        print("usage: closed_loop_ab.py OLD_COMMIT [CASE ...]", file=sys.stderr)
        return 2
    from vibrogyro_ros.allocator import tune_allocator

    tune_allocator()
    names = argv[1:] or list(CASES)
    with tempfile.TemporaryDirectory() as tmp:
        _old_package(argv[0], Path(tmp))
        sys.path.insert(0, tmp)
        versions = {
            tag: (importlib.import_module(f"{pkg}.core.control"),
                  importlib.import_module(f"{pkg}.core.params"))
            for tag, pkg in (("old", "vibrogyro_old"), ("new", "vibrogyro_ros"))
        }  # fmt: skip
        for name in names:
            runs = {tag: _case(c, p, *CASES[name]) for tag, (c, p) in versions.items()}
            best = dict.fromkeys(runs, math.inf)
            for _ in range(7):
                for tag, run in runs.items():
                    start = time.perf_counter()
                    run()
                    best[tag] = min(best[tag], time.perf_counter() - start)
            out = {f"{tag}_samples_per_s": round(SAMPLES / s) for tag, s in best.items()}
            print(json.dumps({"case": name, **out, "ratio": round(best["old"] / best["new"], 2)}))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
