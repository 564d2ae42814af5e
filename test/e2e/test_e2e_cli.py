"""``vibrogyro run`` and ``vibrogyro bench pipeline`` as a user runs them (subprocesses)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = [pytest.mark.e2e, pytest.mark.timeout(300)]

VIBROGYRO = [sys.executable, "-m", "vibrogyro_ros.cli.main"]


def _cli(*args: str, timeout: float = 240.0) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [*VIBROGYRO, *args], capture_output=True, text=True, timeout=timeout, check=False
    )


def test_run_prints_summary_and_records(tmp_path: Path) -> None:
    out = tmp_path / "run.mcap"
    p = _cli("run", "--mode", "rate", "--duration", "1.0", f"--out={out}")
    assert p.returncode == 0, p.stdout + p.stderr
    text = p.stdout
    assert "mode rate" in text and "real-time factor" in text
    assert "dropped batches: 0" in text
    assert "rate  error vs imu_truth" in text and "angle error vs imu_truth" in text
    assert f"recording: {out}" in text
    assert out.is_file() and out.stat().st_size > 10_000
    assert out.read_bytes()[:8] == b"\x89MCAP0\r\n"


def test_run_json_identify() -> None:
    p = _cli("run", "--mode", "identify", "--json")
    assert p.returncode == 0, p.stderr
    s = json.loads(p.stdout)
    sol = s["identification"]["identification/solution"]
    assert sol["status"] == "ok"
    assert float(sol["k_xx"]) == pytest.approx(10.95, abs=1e-9)
    assert s["dropped_batches"] == 0


@pytest.mark.parametrize(
    ("args", "word"),
    [
        (["run", "--duration", "-1"], "duration"),
        (
            ["run", "--params-file", "/nonexistent.yaml"],
            "--params-file: /nonexistent.yaml: no such",
        ),
        (["run", "--mode", "spin"], "mode"),
    ],
)
def test_run_bad_arguments_exit_2(args: list[str], word: str) -> None:
    p = _cli(*args, timeout=60)
    assert p.returncode == 2
    assert word in p.stderr and "Traceback" not in p.stderr


@pytest.mark.parametrize(
    ("line", "needle"),
    [
        ("mass: null", "mass: must be a number, got None"),
        ("initial_state: 5", "initial_state: must be a list of numbers, got 5"),
        ("eps: fast", "eps: must be a number, got 'fast'"),
        ("omega_n: true", "omega_n: must be a number, got True"),
    ],
)
def test_run_mistyped_parameter_file_one_line_exit_2(
    line: str, needle: str, tmp_path: Path
) -> None:
    # these gave a TypeError (or float()'s unnamed ValueError) traceback
    f = tmp_path / "user.yaml"
    f.write_text(f"/**:\n  ros__parameters:\n    {line}\n", encoding="utf-8")
    p = _cli("run", "--params-file", str(f), "--duration", "0.01", timeout=60)
    assert p.returncode == 2, p.stderr
    assert needle in p.stderr and "Traceback" not in p.stderr
    assert len(p.stderr.strip().splitlines()) == 1


def test_run_reads_exponents_without_a_dot_as_numbers_as_ros_does(tmp_path: Path) -> None:
    # rcl's parser reads "2e-9" as a double (strtod); PyYAML's YAML 1.1 read the string
    # '2e-9', which the run then refused ("mass: must be a number")
    from vibrogyro_ros.mcap_io.runconfig import load_yaml
    from vibrogyro_ros.runner import merged_parameters

    doc = "/**:\n  ros__parameters:\n    mass: 2e-9\n    omega_z: -1E-1\n    mode: 1e5x\n"
    assert load_yaml(doc)["/**"]["ros__parameters"] == {
        "mass": 2e-9,
        "omega_z": -0.1,
        "mode": "1e5x",
    }
    f = tmp_path / "user.yaml"
    f.write_text("/**:\n  ros__parameters:\n    mass: 2e-9\n", encoding="utf-8")
    assert merged_parameters([f], "sim_node")["mass"] == 2e-9
    p = _cli("run", "--params-file", str(f), "--duration", "0.02", "--json", timeout=120)
    assert p.returncode == 0, p.stderr


def test_run_warns_of_parameters_no_node_takes(tmp_path: Path) -> None:
    # ROS 2 ignores a name the node does not declare, so "omgea_n" ran on the default omega_n
    # without a word; the run still goes on, as the nodes would
    f = tmp_path / "user.yaml"
    f.write_text("/**:\n  ros__parameters:\n    omgea_n: 700.0\n", encoding="utf-8")
    p = _cli("run", "--params-file", str(f), "--duration", "0.02", "--json", timeout=120)
    assert p.returncode == 0, p.stderr
    assert (
        f"vibrogyro run: warning: {f}: /**: 'omgea_n' is a parameter of none of "
        "estimator_node, sim_node, profile_node (ignored)"
    ) in p.stderr.splitlines()


def test_bench_pipeline_json() -> None:
    p = _cli("bench", "pipeline", "--duration", "0.5")
    assert p.returncode == 0, p.stdout + p.stderr
    b = json.loads(p.stdout)
    assert b["omega_n_hz"] == 10000.0 and b["samples_per_period"] == 32
    assert b["samples_expected"] == round(0.5 / b["dt"]) + 1
    assert b["every_sample_delivered"] is True and b["batches_dropped"] == 0
    assert b["real_time_factor"] > 0.0
    assert b["imu_latency_median_s"] is not None and b["imu_latency_p99_s"] >= 0.0
