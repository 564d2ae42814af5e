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
import subprocess
import sys
from dataclasses import fields

import numpy as np
import pytest
from scipy import stats

from vibrogyro_ros.cli import noise as cli
from vibrogyro_ros.core.limits import arw_to_deg_per_sqrt_h, thermal_arw
from vibrogyro_ros.core.pipeline import EstimatorCore, EstimatorNodeConfig, SimConfig, SimCore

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
    exp, noise = cli.build(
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
    assert f["limits"]["thermal_arw_deg_per_sqrt_h"] == pytest.approx(0.1974, rel=1e-3)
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
    proc = _run("--preset", "paper_model", "--sources", "pickoff", "--periods", "2000")
    assert proc.returncode == 0, proc.stderr
    assert "Cramér–Rao" in proc.stdout and "ARW" in proc.stdout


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
        (("--samples-per-period", "4"), "--samples-per-period"),
        (("--periods", "0"), "--periods"),
    ],
)
def test_cli_bad_arguments_one_line_exit_2(args: tuple[str, ...], needle: str) -> None:
    proc = _run(*args)
    assert proc.returncode == 2
    assert needle in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1
    assert "Traceback" not in proc.stderr
