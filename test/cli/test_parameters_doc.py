"""``vibrogyro parameters``: docs/parameters.md is what the parameter table makes."""

from __future__ import annotations

from pathlib import Path

from vibrogyro_ros.cli import parameters as doc
from vibrogyro_ros.cli.main import main

ROOT = Path(__file__).resolve().parents[2]


def test_committed_docs_are_what_the_generator_makes() -> None:
    committed = (ROOT / doc.DOCS_PATH).read_text(encoding="utf-8")
    assert committed == doc.markdown(), (
        "docs/parameters.md is stale: vibrogyro parameters --out docs/parameters.md"
    )


def test_the_generator_writes_the_file(tmp_path: Path) -> None:
    out = tmp_path / "parameters.md"
    assert main(["parameters", "--out", str(out)]) == 0
    text = out.read_text(encoding="utf-8")
    assert text == doc.markdown()
    for node in doc.NODES:
        assert f"## {node}\n" in text
    assert "| `omega_n` | double | `628.3185307179587` | [0.001, 1e+07] | rad/s | read-only |" in (
        text
    )
    assert (
        "| `initial_state` | double[] | `[1e-06, 0.0, 0.0, 0.0]` | each in [-1e+30, 1e+30] |"
        in (text)
    )
