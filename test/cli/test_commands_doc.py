"""``vibrogyro commands``: docs/cli.md and README.md's command block are what the parser makes."""

from __future__ import annotations

from pathlib import Path

import pytest

from vibrogyro_ros.cli import commands as doc
from vibrogyro_ros.cli.main import SUBCOMMANDS, main

ROOT = Path(__file__).resolve().parents[2]


def test_committed_reference_is_what_the_parser_makes() -> None:
    committed = (ROOT / doc.DOCS_PATH).read_text(encoding="utf-8")
    assert committed == doc.markdown(), (
        "docs/cli.md is stale: vibrogyro commands --out docs/cli.md --readme README.md"
    )


def test_readme_block_is_the_synopsis() -> None:
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    assert doc.readme_with_synopsis(readme) == readme, (
        "README.md's command block is stale: vibrogyro commands --readme README.md"
    )


def test_every_command_and_benchmark_is_in_the_reference() -> None:
    text = doc.markdown()
    for name in SUBCOMMANDS:
        word = "mcap" if name == "mcap_tools" else name
        assert f"## `vibrogyro {word}" in text
    from vibrogyro_ros.cli.bench import EXTERNAL

    for bench in (*EXTERNAL, "pipeline"):
        assert f"    vibrogyro bench {bench} [" in text


def test_the_reference_does_not_depend_on_the_terminal(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("COLUMNS", "40")
    narrow = doc.markdown()
    monkeypatch.setenv("COLUMNS", "250")
    assert doc.markdown() == narrow


def test_the_command_writes_both_files(tmp_path: Path) -> None:
    readme = tmp_path / "README.md"
    readme.write_text(f"# x\n\n{doc.README_BEGIN}\nold\n{doc.README_END}\n\ntail\n")
    out = tmp_path / "cli.md"
    assert main(["commands", "--out", str(out), "--readme", str(readme)]) == 0
    assert out.read_text(encoding="utf-8") == doc.markdown()
    text = readme.read_text(encoding="utf-8")
    assert "old" not in text and text.endswith("tail\n")
    assert "    vibrogyro run [--mode" in text


def test_a_readme_without_the_block_is_refused_and_kept(tmp_path: Path) -> None:
    readme = tmp_path / "README.md"
    readme.write_text("# no block\n")
    assert main(["commands", "--readme", str(readme)]) == 2
    assert readme.read_text() == "# no block\n"
