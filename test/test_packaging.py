"""The package builds with colcon and ``ros2 run vibrogyro <exe>`` finds and starts the nodes.

There is no ``ros2`` CLI here, so the test does the look-up ``ros2 run`` does: the ament
index (``share/ament_index/resource_index/packages/vibrogyro``) gives the prefix, and the
executable is ``<prefix>/lib/vibrogyro/<exe>``. The started node must appear on the graph.
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor

from vibrogyro_ros.contract import MODES

ROOT = Path(__file__).resolve().parents[1]
EXECUTABLES = ("sim_node", "estimator_node", "profile_node")

pytestmark = pytest.mark.timeout(240)


def _sources() -> list[str]:
    """Files of the package as git sees them (tracked and new), without build debris."""
    out = subprocess.run(
        ["git", "ls-files", "-co", "--exclude-standard"],
        cwd=ROOT,
        check=True,
        capture_output=True,
        text=True,
    ).stdout.split()
    return [
        p for p in out if not p.startswith(".") and "egg-info" not in p and (ROOT / p).is_file()
    ]


@pytest.fixture(scope="module")
def workspace(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Path]:
    ws = tmp_path_factory.mktemp("colcon_ws")
    pkg = ws / "src" / "vibrogyro"
    for rel in _sources():
        dst = pkg / rel
        dst.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(ROOT / rel, dst)
    colcon = Path(sys.executable).with_name("colcon")
    env = dict(os.environ)
    env["PATH"] = f"{colcon.parent}{os.pathsep}{env.get('PATH', '')}"
    proc = subprocess.run(
        [
            str(colcon),
            "--log-base",
            str(ws / "log"),
            "build",
            "--base-paths",
            str(ws / "src"),
            "--build-base",
            str(ws / "build"),
            "--install-base",
            str(ws / "install"),
        ],
        check=False,
        cwd=ws,
        env=env,
        capture_output=True,
        text=True,
        timeout=180,
    )
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    yield ws


def _ros2_run_lookup(prefix_path: str, package: str, executable: str) -> Path:
    """What ``ros2 run`` does: ament index -> package prefix -> lib/<package>/<executable>."""
    for prefix in prefix_path.split(os.pathsep):
        marker = Path(prefix) / "share" / "ament_index" / "resource_index" / "packages" / package
        if marker.is_file():
            exe = Path(prefix) / "lib" / package / executable
            if exe.is_file() and os.access(exe, os.X_OK):
                return exe
            raise FileNotFoundError(f"{exe} not found or not executable")
    raise LookupError(f"package {package!r} not found in AMENT_PREFIX_PATH")


def test_colcon_installs_the_executables_launch_and_config(workspace: Path) -> None:
    prefix = workspace / "install" / "vibrogyro"
    for exe in EXECUTABLES:
        assert os.access(prefix / "lib" / "vibrogyro" / exe, os.X_OK), exe
    assert (
        prefix / "share" / "ament_index" / "resource_index" / "packages" / "vibrogyro"
    ).is_file()
    assert (prefix / "share" / "vibrogyro" / "package.xml").is_file()
    # `source install/setup.bash` (the docs' next step): colcon-bash, of colcon-common-extensions
    assert (workspace / "install" / "setup.bash").is_file()
    launch = sorted(p.name for p in (prefix / "share" / "vibrogyro" / "launch").iterdir())
    assert launch == sorted(
        [
            *(f"{m}.launch.py" for m in MODES),
            "vibrogyro.launch.py",
        ]
    )
    config = {p.name for p in (prefix / "share" / "vibrogyro" / "config").iterdir()}
    assert {f"{m}.yaml" for m in MODES} <= config
    assert "fastdds_localhost.xml" in config


def test_ros2_run_lookup_starts_sim_node_on_the_graph(workspace: Path) -> None:
    prefix = workspace / "install" / "vibrogyro"
    env = dict(os.environ)
    env["AMENT_PREFIX_PATH"] = f"{prefix}{os.pathsep}{env.get('AMENT_PREFIX_PATH', '')}"
    site = next((prefix / "lib").glob("python3*/site-packages"))
    env["PYTHONPATH"] = f"{site}{os.pathsep}{env.get('PYTHONPATH', '')}"
    exe = _ros2_run_lookup(env["AMENT_PREFIX_PATH"], "vibrogyro", "sim_node")
    assert exe == prefix / "lib" / "vibrogyro" / "sim_node"
    name = f"sim_node_pkgtest_{os.getpid()}"
    proc = subprocess.Popen(
        [str(exe), "--ros-args", "-r", f"__node:={name}"],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
    )
    ctx = Context()
    rclpy.init(context=ctx, args=[])
    try:
        node = rclpy.create_node("packaging_probe", context=ctx)
        ex = SingleThreadedExecutor(context=ctx)
        ex.add_node(node)
        deadline = time.monotonic() + 60.0
        while name not in node.get_node_names():
            assert proc.poll() is None, proc.stdout.read().decode() if proc.stdout else ""
            assert time.monotonic() < deadline, "sim_node never appeared on the graph"
            ex.spin_once(timeout_sec=0.1)
        # registered on the graph: stop it like ros2 run's Ctrl-C
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=30) == 0
        node.destroy_node()
    finally:
        if proc.poll() is None:
            proc.kill()
        ctx.try_shutdown()
