"""SimConfig and EstimatorNodeConfig: validation by parameter name, defaults, noise names."""

from __future__ import annotations

import math
import re
from dataclasses import fields, replace

import pytest

from vibrogyro_ros.core.config import (
    EstimatorNodeConfig,
    SimConfig,
    sim_config_from_parameters,
    sim_noise_parameters,
)
from vibrogyro_ros.core.noise import PickoffNoise, bench_sources


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"mode": "spin"}, "mode"),
        ({"mode": "forced", "eps": 0.0}, "eps"),
        ({"samples_per_period": 4}, "samples_per_period"),
        ({"samples_per_period": float("nan")}, "samples_per_period"),
        ({"batch_samples": 2.5}, "batch_samples"),
        ({"omega_z": 1e4}, "omega_z"),
        ({"h": 1e9}, "h"),
        ({"initial_state": (1.0, 2.0, 3.0)}, "initial_state"),
        ({"initial_state": (1e31, 0.0, 0.0, 0.0)}, "initial_state"),
        ({"mode": "forced", "eps": 1.0, "drive_amplitude": -1e31}, "drive_amplitude"),
        ({"rate_source": "imu"}, "rate_source"),
    ],
)
def test_sim_config_validates(kwargs: dict, field: str) -> None:  # type: ignore[type-arg]
    with pytest.raises(ValueError, match=rf"^{field}:"):
        SimConfig(**kwargs)


@pytest.mark.parametrize(
    ("kwargs", "needle"),
    [
        # values as a YAML file or a recording can hold them: refused by name, not by a
        # TypeError or float()'s unnamed "could not convert string to float"
        ({"mass": None}, "mass: must be a number, got None"),
        ({"eps": "fast"}, "eps: must be a number, got 'fast'"),
        ({"omega_n": True}, "omega_n: must be a number, got True"),
        ({"samples_per_period": 32.0}, "samples_per_period: must be an integer, got 32.0"),
        ({"thermal_noise": 1}, "thermal_noise: must be true or false, got 1"),
        ({"mode": 3}, "mode: must be a string, got 3"),
        ({"initial_state": 5}, "initial_state: must be a list of numbers, got 5"),
        ({"initial_state": [1, "a", 0, 0]}, "initial_state: must be a list of numbers"),
        ({"identify_omegas": None}, "identify_omegas: must be a list of numbers, got None"),
    ],
)
def test_parameters_of_the_wrong_type_are_refused_by_name(
    kwargs: dict,  # type: ignore[type-arg]
    needle: str,
) -> None:
    with pytest.raises(ValueError, match=f"^{re.escape(needle)}"):
        sim_config_from_parameters(kwargs)
    # the estimator's configuration, by the same check
    est_kw = {k: v for k, v in kwargs.items() if k in EstimatorNodeConfig.__dataclass_fields__}
    if est_kw:
        with pytest.raises(ValueError, match=f"^{re.escape(needle)}"):
            EstimatorNodeConfig(**est_kw)


def testsim_noise_parameters_invert_simconfig_noise() -> None:
    # The stream bench's sources are the one-call bench's: SimConfig reads them back equal.
    sources = bench_sources(omega_n=2.0 * math.pi * 10e3)
    cfg = SimConfig(mode="forced", eps=1.0, **sim_noise_parameters(sources))
    assert cfg.noise == sources
    with pytest.raises(ValueError, match="^pickoff:"):
        sim_noise_parameters(replace(sources, pickoff=PickoffNoise(y_position_density=1.0)))
    with pytest.raises(ValueError, match="^temperature_ramp:"):
        sim_noise_parameters(replace(sources, temperature_ramp=1.0))


def test_the_estimator_s_sim_config_is_built_once_and_matches() -> None:
    cfg = EstimatorNodeConfig(mode="forced", eps=20.0, drive_amplitude=1.0, omega_n=700.0)
    sim = cfg.sim_config
    assert sim is cfg.sim_config  # cached, not rebuilt per batch
    assert sim.mode == "forced" and sim.omega_n == 700.0 and sim.eps == 20.0
    assert cfg.dt == sim.dt == SimConfig(mode="forced", eps=20.0, omega_n=700.0).dt
    names = {f.name for f in fields(SimConfig)}
    assert {f.name for f in fields(EstimatorNodeConfig)} - names == {
        "decimation",
        "omega_z0",
        "poly_degree",
        "angle_average",
        "rate_fusion",
        "lock_tolerance",
    }
