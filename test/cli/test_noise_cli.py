"""``vibrogyro noise`` as a subprocess.

JSON keys, the text form stating the JSON figures, --bench JSON, bad arguments and broken
preset files → one line, exit 2. (The presets themselves: test/core/noise/.)
"""

from __future__ import annotations

import json
import math
import re
import subprocess
import sys
from pathlib import Path

import pytest

from vibrogyro_ros.core.noise.presets import preset_path


def _run(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "vibrogyro_ros.cli.noise", *args],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )


def test_cli_json_reports_terms_limits_and_ratios() -> None:
    proc = _run(
        "--preset", "consumer_mems", "--sources", "thermal,pickoff", "--periods", "4000",
        "--samples-per-period", "8", "--free", "--json",
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout)
    f = out["forced"]
    assert set(f["terms"]) == {"arw", "bias_instability", "rrw"}
    # √(k_B T/(m A² ω Q)) of consumer_mems (2 µg, 1 µm, 20 kHz, Q 5000, 300 K), in °/√h
    n = math.sqrt(1.380649e-23 * 300.0 / (2e-9 * 1e-12 * 2 * math.pi * 20e3 * 5000.0))
    assert f["limits"]["thermal_arw_deg_per_sqrt_h"] == pytest.approx(
        n * 180.0 / math.pi * 60.0, rel=1e-3
    )
    assert 0.9 < f["allan_ratio"] < 1.1
    assert len(f["allan"]["tau"]) == len(f["allan"]["adev"]) == len(f["allan"]["theory"])
    fr = out["free"]
    assert fr["rate_std_ratio"] > 1.0  # no estimator beats its Cramér–Rao bound
    # the averaged angle uses the whole interval: several times closer to the bound
    assert fr["angle_average_std_ratio"] < 0.5 * fr["angle_std_ratio"]
    assert fr["crb_decay_factor"] >= 1.0  # damped record: bounds at the decayed amplitude
    assert fr["rate_fusion_std_ratio"] < 0.5 * fr["rate_std_ratio"]  # the pattern's turning
    assert out["sources"] == ["thermal", "pickoff"]


def test_cli_text_output() -> None:
    # The text form states the JSON form's figures (same seed), and the round trip closes.
    args = ("--preset", "paper_model", "--sources", "pickoff", "--periods", "2000")
    proc = _run(*args)
    assert proc.returncode == 0, proc.stderr
    out = json.loads(_run(*args, "--json").stdout)["forced"]
    found = re.search(
        r"measured / theoretical Allan deviation: ([0-9.e+-]+); ARW / limit: ([0-9.e+-]+)",
        proc.stdout,
    )
    assert found is not None, proc.stdout
    allan, arw = float(found.group(1)), float(found.group(2))
    assert allan == pytest.approx(out["allan_ratio"], rel=1e-3)
    assert arw == pytest.approx(out["arw_ratio"], rel=1e-3)
    assert 0.9 < allan < 1.1 and 0.9 < arw < 1.1
    crb = re.search(r"Cramér–Rao ([0-9.e+-]+) rad/√s", proc.stdout)
    assert crb is not None
    assert float(crb.group(1)) == pytest.approx(out["limits"]["crb_arw"], rel=1e-3)


def test_cli_bench_prints_both_throughputs() -> None:
    proc = _run("--bench", "--bench-samples", "20000")
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout)
    assert out["noise_free_samples_per_s"] > 0 and out["all_noise_samples_per_s"] > 0
    assert "ratio" in out and out["target_ratio"] == 0.5
    # sim_node's stream core, in its default blocks, beside the one-call simulator
    assert out["stream_batch_samples"] == 320.0
    assert out["ratio_stream"] == pytest.approx(
        out["stream_all_noise_samples_per_cpu_s"] / out["stream_noise_free_samples_per_cpu_s"]
    )


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (("--preset", "no_such_device"), "no preset 'no_such_device'"),
        (("--sources", "thermal,magic"), "unknown source 'magic'"),
        (("--samples-per-period", "4"), "--samples-per-period: must be in [8, 100000], got 4"),
        # an option's value is named by the option, not by the preset parameter it sets
        (("--temperature", "0"), "--temperature: must be in [0.001, 10000], got 0.0"),
        (("--seed", "-1"), "--seed: must be in [0, 2147483647], got -1"),
        (("--rate", "1e9"), "--rate: must be in [-1e+07, 1e+07], got 1000000000.0"),
        (("--periods", "0"), "--periods"),
    ],
)
def test_cli_bad_arguments_one_line_exit_2(args: tuple[str, ...], needle: str) -> None:
    proc = _run(*args)
    assert proc.returncode == 2
    assert needle in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1
    assert "Traceback" not in proc.stderr


def _broken_preset(text: str, tmp_path: Path) -> str:
    """``consumer_mems`` with its lines edited by ``text`` (``key: value`` replacements)."""
    src = preset_path("consumer_mems").read_text(encoding="utf-8").splitlines()
    edits = dict(line.split(":", 1) for line in text.splitlines() if line.strip())
    out = []
    for line in src:
        key = line.strip().split(":", 1)[0]
        if key in edits:
            if edits[key].strip() == "DELETE":
                continue
            line = f"{line.split(':', 1)[0]}:{edits[key]}"
        out.append(line)
    path = tmp_path / "device.yaml"
    path.write_text("\n".join(out) + "\n", encoding="utf-8")
    return str(path)


@pytest.mark.parametrize(
    ("edit", "needle"),
    [
        ("mass: DELETE", "missing parameter 'mass'"),
        ("mass:", "mass: must be a number, got None"),
        ("eps: fast", "eps: must be a number, got 'fast'"),
        ("samples_per_period: 2.5", "samples_per_period: must be an integer, got 2.5"),
        ("k_xy: 0.1", "mode-matched forced mode"),
        ("noise_seed: -3", "noise_seed: must be in [0, 2147483647], got -3"),
        ("mode: rate", "noise presets use mode forced"),
    ],
)
def test_cli_broken_preset_file_one_line_exit_2(edit: str, needle: str, tmp_path: Path) -> None:
    path = _broken_preset(edit, tmp_path)
    # the noise command's own entry point and the vibrogyro dispatcher's
    for cmd in (
        [sys.executable, "-m", "vibrogyro_ros.cli.noise", "--preset", path],
        [sys.executable, "-m", "vibrogyro_ros.cli.main", "noise", "--preset", path],
    ):
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=120, check=False)
        assert proc.returncode == 2, proc.stderr
        assert needle in proc.stderr
        assert len(proc.stderr.strip().splitlines()) == 1
        assert "Traceback" not in proc.stderr


def test_cli_preset_not_yaml_one_line_exit_2(tmp_path: Path) -> None:
    path = tmp_path / "device.yaml"
    path.write_text("/**:\n  ros__parameters: {mass: [1\n", encoding="utf-8")
    proc = _run("--preset", str(path))
    assert proc.returncode == 2
    assert "not valid YAML" in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1
