"""No committed file, and no fixture recording's metadata, names a path of the machine that made it.

A recording's configuration names the package's own parameter files by package URL and the
output as the user gave it (:meth:`vibrogyro_ros.runner.options.RunOptions.file_names`), so the
fixtures ``test/data/regenerate.sh`` writes hold no checkout or temporary directory.
"""

from __future__ import annotations

import json
import re
import subprocess
from pathlib import Path

import pytest
from mcap.reader import make_reader

from vibrogyro_ros.runner.options import CONFIG_URL, RunOptions

ROOT = Path(__file__).resolve().parents[1]
#: An absolute path into a home, a checkout, or a temporary directory.
MACHINE_PATH = re.compile(r"(?<![\w.:/])/(?:work|home|root|tmp|Users|var/folders)/")


def _committed() -> list[Path]:
    try:
        out = subprocess.run(
            ["git", "-C", str(ROOT), "ls-files", "-z"],
            check=True,
            capture_output=True,
        ).stdout
    except (OSError, subprocess.CalledProcessError):
        pytest.skip("not a git checkout")
    return [ROOT / p for p in out.decode().split("\0") if p]


def test_the_pattern_finds_a_machine_path() -> None:
    # spelled in two parts, or this file would hold what it looks for
    assert MACHINE_PATH.search('"output": "/' + 'work/main/test/data/rate.tmp.mcap"')
    assert MACHINE_PATH.search("logs: /" + "tmp/vibrogyro-rate-x")
    assert not MACHINE_PATH.search("package://vibrogyro/config/rate.yaml")
    assert not MACHINE_PATH.search("see https://example.org/tmp/x")


def test_no_committed_text_file_names_a_machine_path() -> None:
    found = []
    for path in _committed():
        if path.suffix == ".mcap" or not path.is_file():
            continue
        try:
            text = path.read_text(encoding="utf-8")
        except UnicodeDecodeError:
            continue  # images and other binaries
        for n, line in enumerate(text.splitlines(), 1):
            if MACHINE_PATH.search(line):
                found.append(f"{path.relative_to(ROOT)}:{n}: {line.strip()[:100]}")
    assert not found, "\n".join(found)


@pytest.mark.parametrize(
    "fixture", sorted((ROOT / "test" / "data").glob("*.mcap")), ids=lambda p: p.name
)
def test_no_fixture_metadata_names_a_machine_path(fixture: Path) -> None:
    with fixture.open("rb") as fh:
        metadata = [dict(m.metadata) for m in make_reader(fh).iter_metadata()]
    assert metadata
    for record in metadata:
        for key, value in record.items():
            assert not MACHINE_PATH.search(value), f"{fixture.name}: {key}: {value[:200]}"
    config = json.loads(metadata[0]["config_json"])
    assert all(not Path(f).is_absolute() for f in config["params_files"])


def test_package_files_are_named_by_package_url(tmp_path: Path) -> None:
    user = tmp_path / "mine.yaml"
    user.write_text("sim_node:\n  ros__parameters:\n    eps: 0.1\n")
    opt = RunOptions(mode="rate", duration=1.0, params_file=str(user))
    assert opt.file_names() == [f"{CONFIG_URL}/rate.yaml", str(user)]
