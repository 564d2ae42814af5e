"""Device presets (config/presets/*.yaml) read by core/noise/presets.py.

* Every preset is a standard ROS 2 parameter file whose names are sim_node's declared
  parameters or the documented noise parameters, loads into the pipeline's SimConfig /
  EstimatorNodeConfig and runs through SimCore → EstimatorCore (noise-free: the steady-state
  start gives the configured rate at once).
* The presets' documented figures are the issue's: consumer thermal ARW in 0.1–0.5 °/√h,
  tactical ≈ 0.01 °/√h, Q ~ 1e6 at ~2 kHz.
* A given rate stands in for a preset's omega_z; a refused given value names its parameter.
"""

from __future__ import annotations

import math
from dataclasses import fields

import numpy as np
import pytest

from vibrogyro_ros.core.config import NOISE_FIELDS, EstimatorNodeConfig, SimConfig
from vibrogyro_ros.core.estimator_stream import EstimatorCore
from vibrogyro_ros.core.limits import arw_to_deg_per_sqrt_h, thermal_arw
from vibrogyro_ros.core.noise.presets import OverrideError, build, load_preset
from vibrogyro_ros.core.sim_stream import SimCore

PRESETS = ("paper_model", "consumer_mems", "tactical_high_q")


def _sim_node_names() -> set[str]:
    pytest.importorskip("rclpy")
    from vibrogyro_ros.nodes.sim_node import ALL_PARAMS

    return {p.name for p in ALL_PARAMS}


@pytest.mark.parametrize("name", PRESETS)
def test_preset_names_are_sim_node_parameters_or_documented_noise_ones(name: str) -> None:
    params = load_preset(name)
    unknown = set(params) - _sim_node_names() - set(NOISE_FIELDS)
    assert not unknown
    assert set(NOISE_FIELDS) <= set(params)  # every preset states its physics


@pytest.mark.parametrize("name", PRESETS)
def test_preset_runs_through_the_pipeline(name: str) -> None:
    params = load_preset(name)
    sim_keys = {f.name for f in fields(SimConfig)}
    est_keys = {f.name for f in fields(EstimatorNodeConfig)}
    wn = float(params["omega_n"])
    # A short run: 40 periods (the presets start on their steady state), noise sources off:
    # this checks the presets' physics against the exact steady state (test_presets.py runs
    # them with their noise through DDS).
    sim_kw = {k: v for k, v in params.items() if k in sim_keys and k not in NOISE_FIELDS}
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
        p = load_preset(name)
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

    c = load_preset("consumer_mems")
    assert 1e-9 <= float(c["mass"]) <= 1e-8  # a few µg
    assert 10e3 <= float(c["omega_n"]) / (2 * math.pi) <= 30e3
    assert 1e3 <= float(c["omega_n"]) / float(c["eps"]) <= 1e4
    assert 0.1 <= arw("consumer_mems") <= 0.5
    t = load_preset("tactical_high_q")
    assert float(t["omega_n"]) / float(t["eps"]) == pytest.approx(1e6)
    assert float(t["omega_n"]) / (2 * math.pi) == pytest.approx(2e3)
    assert arw("tactical_high_q") == pytest.approx(0.01, rel=0.1)
    m = load_preset("paper_model")
    assert float(m["omega_n"]) ** 2 == pytest.approx(10.45)
    assert float(m["eps"]) == 2.0 and float(m["drive_amplitude"]) == 1.0


def test_rate_option_stands_in_for_the_presets_omega_z() -> None:
    params = {k: v for k, v in load_preset("consumer_mems").items() if k != "omega_z"}
    exp, _, _ = build(params, sources=("thermal",), periods=100, rate=0.25)
    assert exp.rate == 0.25
    with pytest.raises(ValueError, match="missing parameter 'omega_z'"):
        build(params, sources=("thermal",), periods=100)


def test_a_refused_given_value_names_its_parameter() -> None:
    params = load_preset("consumer_mems")
    with pytest.raises(OverrideError, match=r"^samples_per_period: must be in") as err:
        build(params, sources=("thermal",), periods=100, samples_per_period=4)
    assert err.value.parameter == "samples_per_period"
    # the preset's own value is refused with the same message, as a plain ValueError
    with pytest.raises(ValueError, match=r"^samples_per_period: must be in") as own:
        build({**params, "samples_per_period": 4}, sources=("thermal",), periods=100)
    assert not isinstance(own.value, OverrideError)
