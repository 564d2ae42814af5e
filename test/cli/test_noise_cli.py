"""``vibrogyro noise`` and the device presets (config/presets/*.yaml).

* Every preset is a standard ROS 2 parameter file whose names are sim_node's declared
  parameters or the documented noise parameters, loads into the pipeline's SimConfig /
  EstimatorNodeConfig and runs through SimCore → EstimatorCore (noise-free: the steady-state
  start gives the configured rate at once).
* The presets' documented figures are the issue's: consumer thermal ARW in 0.1–0.5 °/√h,
  tactical ≈ 0.01 °/√h, Q ~ 1e6 at ~2 kHz.
* The Allan round trip for each preset: thermal noise only → measured / theoretical Allan
  deviation in [0.9, 1.1]; pick-off noise only → within 10 % of the Cramér–Rao curve. Four
  fixed seeds each; the stated confidence is the 99 % Student-t interval of the mean ratio,
  which must lie inside the band.
* The command as a subprocess: JSON keys, --bench JSON, bad arguments → one line, exit 2.
"""

from __future__ import annotations

import json
import math
import re
import subprocess
import sys
from dataclasses import fields
from pathlib import Path

import numpy as np
import pytest
from scipy import stats

from vibrogyro_ros.cli import noise as cli
from vibrogyro_ros.core.config import EstimatorNodeConfig, SimConfig
from vibrogyro_ros.core.estimator_stream import EstimatorCore
from vibrogyro_ros.core.limits import arw_to_deg_per_sqrt_h, thermal_arw
from vibrogyro_ros.core.sim_stream import SimCore

PRESETS = ("paper_model", "consumer_mems", "tactical_high_q")


def _run(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "vibrogyro_ros.cli.noise", *args],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )


def _sim_node_names() -> set[str]:
    pytest.importorskip("rclpy")
    from vibrogyro_ros.nodes.sim_node import ALL_PARAMS

    return {p.name for p in ALL_PARAMS}


@pytest.mark.parametrize("name", PRESETS)
def test_preset_names_are_sim_node_parameters_or_documented_noise_ones(name: str) -> None:
    params = cli.load_preset(name)
    unknown = set(params) - _sim_node_names() - set(cli.NOISE_PARAMS)
    assert not unknown
    assert set(cli.NOISE_PARAMS) <= set(params)  # every preset states its physics


@pytest.mark.parametrize("name", PRESETS)
def test_preset_runs_through_the_pipeline(name: str) -> None:
    params = cli.load_preset(name)
    sim_keys = {f.name for f in fields(SimConfig)}
    est_keys = {f.name for f in fields(EstimatorNodeConfig)}
    wn = float(params["omega_n"])
    # A short run: 40 periods (the presets start on their steady state), noise sources off:
    # this checks the presets' physics against the exact steady state (test_presets.py runs
    # them with their noise through DDS).
    sim_kw = {k: v for k, v in params.items() if k in sim_keys and k not in cli.NOISE_PARAMS}
    sim_kw["initial_state"] = tuple(sim_kw["initial_state"])
    sim_kw["duration"] = 40 * 2.0 * math.pi / wn
    sim = SimCore(config=SimConfig(**sim_kw))
    est_kw = {k: v for k, v in params.items() if k in est_keys}
    est = EstimatorCore(config=EstimatorNodeConfig(**est_kw))
    rates = []
    while (blk := sim.next_block()) is not None:
        rows = np.column_stack([blk.t, blk.state, blk.force])
        rates.append(est.feed(rows).estimates.rate)
    rate = np.concatenate(rates)
    assert rate.size >= 30
    # The pipeline's forced estimator starts with the start sample's transient window;
    # after the first outputs it reads the configured rate (exact steady state, eq. (4)).
    assert np.allclose(rate[5:], float(params["omega_z"]), rtol=1e-6)


def test_preset_figures_are_the_issues() -> None:
    def arw(name: str) -> float:
        p = cli.load_preset(name)
        wn, eps = float(p["omega_n"]), float(p["eps"])
        return arw_to_deg_per_sqrt_h(
            thermal_arw(
                temperature=float(p["temperature"]),
                mass=float(p["mass"]),
                amplitude=float(p["drive_amplitude"]) / (eps * wn),
                omega=wn,
                quality=wn / eps,
            )
        )

    c = cli.load_preset("consumer_mems")
    assert 1e-9 <= float(c["mass"]) <= 1e-8  # a few µg
    assert 10e3 <= float(c["omega_n"]) / (2 * math.pi) <= 30e3
    assert 1e3 <= float(c["omega_n"]) / float(c["eps"]) <= 1e4
    assert 0.1 <= arw("consumer_mems") <= 0.5
    t = cli.load_preset("tactical_high_q")
    assert float(t["omega_n"]) / float(t["eps"]) == pytest.approx(1e6)
    assert float(t["omega_n"]) / (2 * math.pi) == pytest.approx(2e3)
    assert arw("tactical_high_q") == pytest.approx(0.01, rel=0.1)
    m = cli.load_preset("paper_model")
    assert float(m["omega_n"]) ** 2 == pytest.approx(10.45)
    assert float(m["eps"]) == 2.0 and float(m["drive_amplitude"]) == 1.0


def _ci99(r: np.ndarray) -> tuple[float, float]:
    half = stats.t.ppf(0.995, r.size - 1) * float(np.std(r, ddof=1)) / math.sqrt(r.size)
    return float(np.mean(r)) - half, float(np.mean(r)) + half


@pytest.mark.parametrize("name", PRESETS)
@pytest.mark.parametrize("source", ["thermal", "pickoff"])
def test_preset_allan_round_trip(name: str, source: str) -> None:
    # 20000 periods at 8 samples per period: the paper model (Q = 1.6) shows the white ARW
    # over three decades; the high-Q presets the √τ rise of their thermal curve (τ ≪ 2Q/ω),
    # which measures the same N. Pick-off noise is white at every τ.
    exp, noise, _ = cli.build(
        cli.load_preset(name), sources=(source,), periods=20000, samples_per_period=8
    )
    r = np.asarray(
        [
            cli.forced_report(exp, noise, np.random.default_rng(seed))["allan_ratio"]
            for seed in range(4)
        ]
    )
    lo, hi = _ci99(r)
    assert lo > 0.9 and hi < 1.1, (r, lo, hi)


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
    src = cli.preset_path("consumer_mems").read_text(encoding="utf-8").splitlines()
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


def test_rate_option_stands_in_for_the_presets_omega_z() -> None:
    params = {k: v for k, v in cli.load_preset("consumer_mems").items() if k != "omega_z"}
    exp, _, _ = cli.build(params, sources=("thermal",), periods=100, rate=0.25)
    assert exp.rate == 0.25
    with pytest.raises(cli.CliError, match="missing parameter 'omega_z'"):
        cli.build(params, sources=("thermal",), periods=100)
