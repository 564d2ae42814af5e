"""The parameter table: the committed docs/parameters.md, defaults, ranges, one row a node."""

from __future__ import annotations

import math
from dataclasses import fields
from pathlib import Path

import pytest

from vibrogyro_ros.core import parameters as pt
from vibrogyro_ros.core.config import EstimatorNodeConfig, SimConfig

ROOT = Path(__file__).resolve().parents[2]

#: Today's defaults, written out: a change of the table shows here.
SIM_DEFAULTS = {
    "mode": "rate",
    "omega_n": 2.0 * math.pi * 100.0,
    "h": 0.0,
    "k_xy": 0.0,
    "eps": 0.0,
    "samples_per_period": 32,
    "batch_samples": 320,
    "initial_state": (1e-6, 0.0, 0.0, 0.0),
    "rate_source": "profile",
    "omega_z": 0.0,
    "drive_amplitude": 0.0,
    "drive_omega": 0.0,
    "drive_phase": 0.0,
    "identify_omegas": (3.0, 4.0),
    "identify_periods": 0.0,
    "duration": 0.0,
    "temperature": 300.0,
    "mass": 1e-9,
    "thermal_noise": False,
    "noise_seed": 0,
    "pickoff_position_density": 0.0,
    "pickoff_velocity_density": 0.0,
    "adc_position_lsb": 0.0,
    "adc_velocity_lsb": 0.0,
    "adc_position_full_scale": 0.0,
    "adc_velocity_full_scale": 0.0,
    "pickoff_delay": 0,
    "drive_amplitude_noise": 0.0,
    "drive_phase_noise": 0.0,
    "drive_noise_hold": 256,
    "reference_temperature": 300.0,
    "temperature_coeff_omega_n": 0.0,
    "temperature_coeff_eps": 0.0,
    "control_amplitude": 1e-6,
    "control_samples_per_update": 32,
    "control_bandwidth": 0.0,
    "control_max_force": 0.0,
    "control_rate_range": 0.0,
    "control_theta0": 0.0,
}
_CONTROL = tuple(k for k in SIM_DEFAULTS if k.startswith("control_"))
_SHARED = ("mode", "omega_n", "h", "k_xy", "eps", "samples_per_period", "drive_omega")
ESTIMATOR_DEFAULTS = {
    **{k: SIM_DEFAULTS[k] for k in _SHARED},
    "decimation": 32,
    "omega_z0": 0.0,
    "poly_degree": 2,
    "angle_average": False,
    "rate_fusion": False,
    **{k: SIM_DEFAULTS[k] for k in ("drive_amplitude", "identify_omegas", "identify_periods")},
    **{k: SIM_DEFAULTS[k] for k in _CONTROL},
    "lock_tolerance": 1e-2,
    **{k: SIM_DEFAULTS[k] for k in ("initial_state", "rate_source", "omega_z", "drive_phase")},
    # the thermal level of the forced mode's covariances (issue 17)
    **{k: SIM_DEFAULTS[k] for k in ("temperature", "mass", "thermal_noise")},
    **{k: SIM_DEFAULTS[k] for k in ("pickoff_position_density", "pickoff_velocity_density")},
}


@pytest.mark.parametrize(
    ("cls", "want"), [(SimConfig, SIM_DEFAULTS), (EstimatorNodeConfig, ESTIMATOR_DEFAULTS)]
)
def test_configuration_defaults_are_the_table_s_and_today_s(
    cls: type, want: dict[str, object]
) -> None:
    node = "sim_node" if cls is SimConfig else "estimator_node"
    table = pt.defaults(node)
    got = {f.name: f.default for f in fields(cls)}
    assert got == want
    for name, value in got.items():
        assert table[name] == value and type(table[name]) is type(value), name


def test_one_row_a_name_on_each_node_and_defaults_in_range() -> None:
    for node in pt.NODES:
        names = [p.name for p in pt.node_parameters(node)]
        assert len(names) == len(set(names)), node
    for p in pt.TABLE:
        assert p.nodes and set(p.nodes) <= set(pt.NODES), p.name
        assert p.description and p.text.startswith(p.description), p.name
        d = p.default
        numeric = isinstance(d, int | float) and not isinstance(d, bool)
        if numeric or p.type_name == "double[]":
            assert p.lo is not None and p.hi is not None, p.name  # every number is bounded
            for v in d if isinstance(d, tuple) else (d,):
                assert p.lo <= v <= p.hi, p.name
        else:
            assert p.lo is None and p.hi is None, p.name


def test_the_configurations_check_the_table_s_ranges_by_name() -> None:
    lo, hi = pt.value_range("sim_node", "omega_n")
    assert (lo, hi) == (1e-3, 1e7)
    with pytest.raises(ValueError, match=r"^omega_n: must be in \[0.001, 1e\+07\], got 1e\+200"):
        SimConfig(omega_n=1e200)
    with pytest.raises(ValueError, match=r"^poly_degree: must be in \[0, 4\], got 5"):
        EstimatorNodeConfig(poly_degree=5)
    with pytest.raises(KeyError):
        pt.value_range("sim_node", "frame_id")  # unbounded
    with pytest.raises(ValueError, match="^node:"):
        pt.node_parameters("imu_node")


def test_names_with_a_meaning_per_node_have_a_row_per_node() -> None:
    assert pt.parameter("sim_node", "wait_for_subscribers").default == 0
    assert pt.parameter("profile_node", "wait_for_subscribers").default == 1
    texts = {pt.parameter(n, "frame_id").description for n in pt.NODES[:3]}
    assert len(texts) == 3
    assert (
        f"at most {pt.MAX_HELD_BATCHES} batches"
        in pt.parameter("estimator_node", "wait_for_imu_subscribers").description
    )
