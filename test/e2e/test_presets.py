"""The device presets load into the nodes and run through the pipeline.

Three layers, each a preset at a time:

* static: every key of a preset's ``/**`` section is a parameter that a node of the forced
  mode declares, and every simulator / noise key is declared by sim_node itself;
* in-process: a real sim_node started with ``--params-file <preset>`` holds every value of
  the file (no undeclared key, no type clash) and its core has the preset's noise on;
* end-to-end: ``vibrogyro run --mode forced --params-file <preset> --duration D --out X``
  as a user runs it (subprocess, real DDS): exit 0, every sample, 0 dropped batches, finite
  rate estimates near the preset's Ωz, and the recorded ``mass_state_batch`` equal, bit for
  bit, to the offline :class:`SimCore` run of the same parameters and seed (the noise is on
  and reproducible whatever DDS does) and different from the noise-free run.

Duration override (documented): the presets' own durations (200 s, 2 s, 20 s) are for
noise studies; a pipeline run only needs some drive periods, so the e2e test passes
``--duration``: 40 s for paper_model (about 20 periods of its 1.94 s period: 661 samples),
0.05 s for consumer_mems (1000 periods, 32 001 samples) and tactical_high_q (100 periods,
3 201 samples). Everything else comes from the preset file itself. About 12 s wall each,
almost all of it process start-up and discovery.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
from dataclasses import fields, replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml

from vibrogyro_ros import batch_codec
from vibrogyro_ros.analysis import AnalysisOptions, analyze_file
from vibrogyro_ros.core.config import NOISE_FIELDS, SimConfig, sim_config_from_parameters
from vibrogyro_ros.core.sim_stream import SimCore
from vibrogyro_ros.mcap_io import cdr
from vibrogyro_ros.mcap_io.reader import McapStream
from vibrogyro_ros.runner import CONFIG_DIR, merged_parameters

PRESET_DIR = CONFIG_DIR / "presets"
PRESETS = ("paper_model", "consumer_mems", "tactical_high_q")
#: --duration of the e2e run per preset (module docstring).
E2E_DURATION = {"paper_model": 40.0, "consumer_mems": 0.05, "tactical_high_q": 0.05}
VIBROGYRO = [sys.executable, "-m", "vibrogyro_ros.cli.main"]


def _section(name: str) -> dict[str, Any]:
    doc = yaml.safe_load((PRESET_DIR / f"{name}.yaml").read_text(encoding="utf-8"))
    assert set(doc) == {"/**"}, "a preset is one /** section (all nodes read it)"
    params: dict[str, Any] = doc["/**"]["ros__parameters"]
    return params


def test_every_preset_is_tested() -> None:
    # the closed-loop variants DEVICE_MODE are run by test/core/test_closed_loop_presets.py
    from vibrogyro_ros.contract import CLOSED_LOOP_MODES
    from vibrogyro_ros.core.noise.presets import noise_presets

    loops = [f"{d}_{m}" for d in PRESETS for m in CLOSED_LOOP_MODES]
    assert sorted(p.stem for p in PRESET_DIR.glob("*.yaml")) == sorted([*PRESETS, *loops])
    assert noise_presets() == sorted(PRESETS)


@pytest.mark.parametrize("name", PRESETS)
def test_preset_keys_are_declared_by_the_nodes_that_read_them(name: str) -> None:
    pytest.importorskip("rclpy")
    from vibrogyro_ros.contract import MODE_NODES
    from vibrogyro_ros.nodes.estimator_node import ESTIMATOR_PARAMS
    from vibrogyro_ros.nodes.profile_node import PROFILE_PARAMS
    from vibrogyro_ros.nodes.sim_node import ALL_PARAMS

    declared = {
        "sim_node": {p.name for p in ALL_PARAMS},
        "estimator_node": {p.name for p in ESTIMATOR_PARAMS},
        "profile_node": {p.name for p in PROFILE_PARAMS},
    }
    params = _section(name)
    assert params["mode"] == "forced"
    nodes = {s.name for s in MODE_NODES["forced"]}
    assert nodes <= set(declared)
    by_any = set().union(*(declared[n] for n in nodes))
    assert not set(params) - by_any, "keys no node of the mode declares"
    # the simulator's physics and every error source are sim_node's own parameters
    sim_keys = {f.name for f in fields(SimConfig)} & set(params)
    assert set(NOISE_FIELDS) <= sim_keys
    assert sim_keys <= declared["sim_node"]


@pytest.mark.parametrize("name", PRESETS)
def test_preset_loads_into_a_real_sim_node(name: str) -> None:
    rclpy = pytest.importorskip("rclpy")
    from rclpy.context import Context

    from vibrogyro_ros.nodes.sim_node import SimNode

    params = _section(name)
    ctx = Context()
    rclpy.init(context=ctx, args=["--ros-args", "--params-file", str(PRESET_DIR / f"{name}.yaml")])
    try:
        node = SimNode(context=ctx)
        try:
            for key, value in params.items():
                got = node.get_parameter(key).value
                if isinstance(value, list):
                    assert list(got) == value, key
                else:
                    assert got == value and type(got) is type(value), key
            cfg = node._core.config
            assert cfg.thermal is not None and cfg.measures and cfg.draws_random
            assert cfg.noise_seed == params["noise_seed"]
        finally:
            node.destroy_node()
    finally:
        ctx.try_shutdown()


def _sim_config(name: str, duration: float) -> SimConfig:
    """What sim_node runs in ``vibrogyro run --mode forced --params-file <preset>``."""
    files = [CONFIG_DIR / "forced.yaml", PRESET_DIR / f"{name}.yaml"]
    merged = merged_parameters(files, "sim_node")
    return replace(sim_config_from_parameters(merged), duration=duration)


def _rows(cfg: SimConfig) -> np.ndarray:
    core = SimCore(config=cfg)
    out = []
    while (b := core.next_block()) is not None:
        out.append(np.column_stack((b.t, b.state, b.force)))
    return np.concatenate(out)


@pytest.mark.e2e
@pytest.mark.timeout(120)
@pytest.mark.parametrize("name", PRESETS)
def test_preset_runs_through_the_pipeline(name: str, tmp_path: Path) -> None:
    duration = E2E_DURATION[name]
    out = tmp_path / f"{name}.mcap"
    p = subprocess.run(
        [
            *VIBROGYRO,
            "run",
            "--mode",
            "forced",
            "--params-file",
            str(PRESET_DIR / f"{name}.yaml"),
            "--duration",
            repr(duration),
            f"--out={out}",
            "--json",
        ],
        capture_output=True,
        text=True,
        timeout=110,
        check=False,
    )
    assert p.returncode == 0, p.stdout + p.stderr
    s = json.loads(p.stdout)
    assert s["dropped_batches"] == 0 and s["missing_samples"] == 0
    assert s["samples"] == s["samples_expected"] > 100
    assert set(s["exit_codes"].values()) == {0}

    params = _section(name)
    rates: list[float] = []
    batches: list[np.ndarray] = []
    with McapStream(out) as st:
        for m in st.messages():
            topic = m.channel.topic.lstrip("/")
            if topic == "imu":
                rates.append(cdr.imu_numbers(m.data)[1])
            elif topic == "mass_state_batch":
                batches.append(batch_codec.decode(m.data))
    rate = np.asarray(rates)
    assert rate.size >= 15 and np.all(np.isfinite(rate))
    # noisy estimates of the preset's constant Ωz (the first outputs hold the start window)
    wz = float(params["omega_z"])
    assert abs(float(np.median(rate[5:])) / wz - 1.0) < 0.2, (np.median(rate[5:]), wz)

    # the recorded batches are the offline core's run of the same parameters and seed
    rows = np.concatenate(batches)
    rows = rows[np.argsort(rows[:, 0], kind="stable")]
    cfg = _sim_config(name, duration)
    assert cfg.draws_random and cfg.measures
    assert np.array_equal(rows, _rows(cfg))
    quiet = replace(
        cfg,
        thermal_noise=False,
        pickoff_position_density=0.0,
        pickoff_velocity_density=0.0,
        adc_position_lsb=0.0,
        adc_velocity_lsb=0.0,
        adc_position_full_scale=0.0,
        adc_velocity_full_scale=0.0,
    )
    ref = _rows(quiet)
    assert not np.array_equal(rows[:, 1:5], ref[:, 1:5])
    # ... by errors small next to the driven motion (y, ẏ; the Coriolis x is tiny and its
    # per-sample pick-off noise is large: the estimator averages over an output interval)
    scale = np.max(np.abs(ref[:, [2, 4]]), axis=0)
    assert np.all(np.max(np.abs(rows[:, [2, 4]] - ref[:, [2, 4]]), axis=0) < 0.05 * scale)
    assert math.isfinite(s["real_time_factor"])
    # `vibrogyro analyze` finds the noise parameters in the recording and reports the
    # device's limits at the run's rate
    limits = analyze_file(out, options=AnalysisOptions(settle=0.0)).summary["limits"]
    exp = cfg.forced_experiment()
    assert limits is not None and exp is not None
    assert limits["rate"] == pytest.approx(wz, rel=1e-9)
    for key, value in exp.limits(cfg.noise).items():
        assert limits[key] == pytest.approx(value, rel=1e-9), key
