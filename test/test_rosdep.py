"""package.xml's pip keys resolve with rosdep, through the project's own rosdep file.

rosdistro has no key for the mcap, mcap-ros2-support or rosbags pip packages, so
``rosdep install --from-paths src`` in a plain ROS 2 install failed on ``python3-mcap-pip``.
``rosdep/vibrogyro.yaml`` defines them; here rosdep itself (offline: a sources list naming only
that file, an empty distribution index) resolves every key to the pip package that setup.py
and requirements-dev.txt install.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest
import yaml

ROOT = Path(__file__).resolve().parents[1]
ROSDEP_FILE = ROOT / "rosdep" / "vibrogyro.yaml"
#: The platforms a ROS 2 install of this package runs on (Kilted: Ubuntu 24.04, Debian 12).
PLATFORMS = ("ubuntu:noble", "debian:bookworm")


def _package_keys() -> set[str]:
    root = ET.parse(ROOT / "package.xml").getroot()
    tags = ("depend", "exec_depend", "build_depend", "test_depend", "buildtool_depend")
    return {el.text.strip() for tag in tags for el in root.iter(tag) if el.text}


def _pip_requirements() -> set[str]:
    """Distribution names that setup.py and requirements-dev.txt ask pip for."""
    setup = (ROOT / "setup.py").read_text()
    names = set(re.findall(r'"([A-Za-z0-9_.-]+)(?:\[[^\]]*\])?(?:[<>=!~][^"]*)?"', setup))
    for line in (ROOT / "requirements-dev.txt").read_text().splitlines():
        line = line.split("#")[0].strip()
        if line:
            names.add(re.split(r"[\[<>=!~ ]", line)[0])
    return {n.lower() for n in names}


def _rosdep(env: dict[str, str], *args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [env["ROSDEP_EXE"], *args],
        check=False,
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
    )


def test_every_pip_key_of_package_xml_is_defined_here_and_used() -> None:
    defined = set(yaml.safe_load(ROSDEP_FILE.read_text()))
    pip_keys = {k for k in _package_keys() if k.endswith("-pip")}
    assert pip_keys == defined, (pip_keys, defined)


@pytest.fixture(scope="module")
def rosdep_env(tmp_path_factory: pytest.TempPathFactory) -> dict[str, str]:
    # the venv's (requirements-dev.txt), else a ROS install's (package.xml's test_depend)
    exe = Path(sys.executable).with_name("rosdep")
    if not exe.is_file():
        found = shutil.which("rosdep")
        if found is None:
            pytest.fail("rosdep is not installed (requirements-dev.txt, or python3-rosdep)")
        exe = Path(found)
    home = tmp_path_factory.mktemp("rosdep")
    sources = home / "sources.list.d"
    sources.mkdir()
    (sources / "50-vibrogyro.list").write_text(f"yaml {ROSDEP_FILE.as_uri()}\n")
    index = home / "index.yaml"
    index.write_text("%YAML 1.1\n---\ndistributions: {}\ntype: index\nversion: 4\n")
    env = {
        "ROSDEP_EXE": str(exe),
        "PATH": os.environ.get("PATH", ""),
        "HOME": str(home),
        "ROSDEP_SOURCE_PATH": str(sources),
        "ROSDISTRO_INDEX_URL": index.as_uri(),
        "ROS_PYTHON_VERSION": "3",
    }
    done = _rosdep(env, "update")
    assert done.returncode == 0, done.stdout + done.stderr
    return env


def test_rosdep_resolves_each_key_to_the_pip_package_we_install(
    rosdep_env: dict[str, str],
) -> None:
    wanted = _pip_requirements()
    for key, rules in yaml.safe_load(ROSDEP_FILE.read_text()).items():
        package = rules["ubuntu"]["pip"]["packages"][0]
        assert package.lower() in wanted, (key, package)
        for platform in PLATFORMS:
            done = _rosdep(rosdep_env, "resolve", key, f"--os={platform}")
            assert done.returncode == 0, (key, platform, done.stdout + done.stderr)
            # "#pip" then the package names
            lines = done.stdout.split()
            assert lines == ["#pip", package], (key, platform, done.stdout)
    # and a key nobody defines does not resolve (the set-up is not a blanket "yes")
    assert _rosdep(rosdep_env, "resolve", "python3-no-such-key-pip", "--os=ubuntu:noble").returncode
