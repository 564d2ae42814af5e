"""The closed-loop parameter files of the three preset devices lock under thermal noise.

config/presets/DEVICE_ftr.yaml and DEVICE_whole_angle.yaml load and validate.

Each runs in the core (no DDS) for its settling time 25/ω_L plus 300 control updates at
most. Truth: the preset's own constant rate Ωz (a parameter). Checks: locked at the end,
no unlocked update after settling, the mean rate within 5 σ of Ωz by the estimator's own
variance, and that variance not below the estimates' actual scatter by more than 1.5×
(measured: FTR σ reads 3.5-5× high, whole angle 1.16× low under thermal noise).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
import yaml

from vibrogyro_ros.core.config import EstimatorNodeConfig, sim_config_from_parameters
from vibrogyro_ros.core.estimator_stream import EstimatorCore
from vibrogyro_ros.core.estimators import Estimates
from vibrogyro_ros.core.sim_stream import SimCore

PRESETS = Path(__file__).resolve().parents[2] / "vibrogyro_ros" / "config" / "presets"
DEVICES = ("paper_model", "consumer_mems", "tactical_high_q")


@pytest.mark.parametrize("mode", ["ftr", "whole_angle"])
@pytest.mark.parametrize("device", DEVICES)
def test_closed_loop_preset_locks_and_measures_its_rate(device: str, mode: str) -> None:
    path = PRESETS / f"{device}_{mode}.yaml"
    values = yaml.safe_load(path.read_text())["/**"]["ros__parameters"]
    cfg = sim_config_from_parameters(values)
    assert cfg.mode == mode and cfg.thermal_noise and not cfg.measures
    interval = cfg.control_samples_per_update * cfg.dt
    cfg = dataclasses.replace(cfg, duration=min(cfg.duration, cfg.settling_time + 300 * interval))
    names = set(EstimatorNodeConfig.__dataclass_fields__)
    est = EstimatorCore(
        config=EstimatorNodeConfig(
            **{k: tuple(v) if isinstance(v, list) else v for k, v in values.items() if k in names}
        )
    )
    sim = SimCore(config=cfg)
    out = []
    while (b := sim.next_block()) is not None:
        assert b.loop is not None
        out.append(est.feed_loop(b.loop).estimates)
    e = Estimates.concat(out)
    ok = e.t >= cfg.settling_time
    n = int(ok.sum())
    assert n >= 50
    status = est.loop_status()
    assert status is not None and status[0], status
    assert not np.any(np.isnan(e.rate_var[ok]))  # no unlocked estimate after settling
    sd = float(np.sqrt(np.mean(e.rate_var[ok])))
    assert abs(float(np.mean(e.rate[ok])) - cfg.omega_z) <= 5.0 * sd / np.sqrt(n)
    assert float(np.std(e.rate[ok])) <= 1.5 * sd
