"""The package's layers: every import goes downward, and the core imports no ROS.

The layers, bottom first (docs/design.md): the contract and the process set-up; the core;
the message and recording layer; the nodes; the run, analysis and replay tools; benchmarks
and the command line. A module may import its own layer and the ones below it.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "vibrogyro_ros"

#: Top-level module or package of vibrogyro_ros -> layer (0 = bottom).
LAYERS = {
    "contract": 0,
    "allocator": 0,
    "core": 1,
    "conversions": 2,
    "batch_codec": 2,
    "loop_codec": 2,
    "mcap_io": 2,
    "live": 2,
    "nodes": 3,
    "runner": 4,
    "analysis": 4,
    "replay": 4,
    "campaign": 4,
    "layout_preview": 4,
    "bench": 5,
    "cli": 5,
}
#: What the core must never import (it is numpy/scipy only).
ROS_MODULES = ("rclpy", "std_msgs", "sensor_msgs", "geometry_msgs", "diagnostic_msgs")


def _modules() -> list[Path]:
    return sorted(
        p for p in PACKAGE.rglob("*.py") if p.name != "__init__.py" or p.parent != PACKAGE
    )


def _top(path: Path) -> str:
    return path.relative_to(PACKAGE).parts[0].removesuffix(".py")


def _imports(path: Path) -> list[str]:
    """Absolute names a module imports (``from vibrogyro_ros import x`` counts as ``x``)."""
    out: list[str] = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            out += [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            out.append(node.module)
            if node.module == "vibrogyro_ros":
                # the package's own attributes (__version__) are no module of a layer
                out += [f"vibrogyro_ros.{a.name}" for a in node.names if not a.name.startswith("_")]
    return out


def test_every_top_level_module_has_a_layer() -> None:
    tops = {_top(p) for p in _modules()} - {"__init__"}
    assert tops <= set(LAYERS), tops - set(LAYERS)


@pytest.mark.parametrize("path", _modules(), ids=lambda p: str(p.relative_to(PACKAGE)))
def test_imports_go_downward(path: Path) -> None:
    top = _top(path)
    if top == "__init__":
        return
    for name in _imports(path):
        parts = name.split(".")
        if parts[0] != "vibrogyro_ros" or len(parts) < 2:
            continue
        assert LAYERS[parts[1]] <= LAYERS[top], f"{path.name} (layer {top}) imports {name}"


@pytest.mark.parametrize(
    "path", sorted((PACKAGE / "core").rglob("*.py")), ids=lambda p: str(p.relative_to(PACKAGE))
)
def test_the_core_imports_no_ros(path: Path) -> None:
    for name in _imports(path):
        assert name.split(".")[0] not in ROS_MODULES, f"{path.name} imports {name}"


def test_the_check_sees_an_upward_import(tmp_path: Path) -> None:
    bad = tmp_path / "bad.py"
    bad.write_text("from vibrogyro_ros.nodes.common import qos_profile\nimport rclpy\n")
    assert _imports(bad) == ["vibrogyro_ros.nodes.common", "rclpy"]
