"""The campaign spec's validator: every refusal names its field; the runs it describes."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from vibrogyro_ros.campaign.plan import Planner
from vibrogyro_ros.campaign.spec import MODE_TABLE, load_spec, parse_spec


@pytest.mark.parametrize(
    ("spec", "field"),
    [
        ({"mode": "spin"}, "mode:"),
        ({"mode": "rate", "colour": 1}, "colour:"),
        ({"mode": "rate", "devices": 0}, "devices:"),
        ({"mode": "rate", "devices": 2.5}, "devices:"),
        ({"mode": "rate", "duration": -1.0}, "duration:"),
        ({"mode": "rate", "chunk": 0}, "chunk:"),
        ({"mode": "rate", "seed": -3}, "seed:"),
        ({"mode": "rate", "settle": -1.0}, "settle:"),
        ({"mode": "rate", "set": {"nope": 1}}, "set.nope:"),
        ({"mode": "rate", "set": {"mode": "angle"}}, "set.mode:"),
        ({"mode": "rate", "vary": {"nope": {"grid": [1.0]}}}, "vary.nope:"),
        ({"mode": "rate", "vary": {"frame_id": {"grid": [1.0]}}}, "vary.frame_id:"),
        ({"mode": "rate", "vary": {"eps": {"grid": []}}}, "vary.eps.grid:"),
        ({"mode": "rate", "vary": {"eps": {"grid": [1.0, "x"]}}}, "vary.eps.grid[1]:"),
        ({"mode": "rate", "vary": {"eps": {"dist": "cauchy"}}}, "vary.eps.dist:"),
        ({"mode": "rate", "vary": {"eps": {"dist": "normal"}}}, "vary.eps.std:"),
        ({"mode": "rate", "vary": {"eps": {"dist": "normal", "std": -1.0}}}, "vary.eps.std:"),
        (
            {"mode": "rate", "vary": {"eps": {"dist": "normal", "std": 1, "low": 0}}},
            "vary.eps.low:",
        ),
        (
            {"mode": "rate", "vary": {"eps": {"dist": "uniform", "low": 2.0, "high": 1.0}}},
            "vary.eps.high:",
        ),
        ({"mode": "rate", "vary": {"eps": {"dist": "lognormal"}}}, "vary.eps.sigma:"),
        ({"mode": "rate", "vary": {"eps": {"grid": [1.0], "target": "x"}}}, "vary.eps.target:"),
        ({"mode": "rate", "vary": {"eps": {"grid": [1.0]}}, "set": {"eps": 1.0}}, "vary.eps:"),
        ({"mode": "rate", "keep": {"mcap": [5]}}, "keep.mcap[0]:"),
        ({"mode": "rate", "keep": {"plots": True}}, "keep.plots:"),
        ({"mode": "rate", "keep": {"allan_curve": "yes"}}, "keep.allan_curve:"),
    ],
)
def test_a_bad_spec_is_refused_naming_its_field(spec: dict, field: str) -> None:
    with pytest.raises(ValueError) as err:
        parse_spec(spec)
    assert str(err.value).startswith(field), str(err.value)


def test_the_mode_table_holds_the_four_open_loop_modes() -> None:
    assert set(MODE_TABLE) >= {"rate", "angle", "forced", "identify"}


def test_runs_are_the_grid_product_times_the_devices(tmp_path: Path) -> None:
    f = tmp_path / "s.yaml"
    f.write_text(
        "mode: forced\ndevices: 3\nvary:\n  eps: {grid: [10.0, 20.0]}\n"
        "  drive_amplitude: {grid: [1.0, 2.0, 3.0]}\n"
    )
    spec = load_spec(f)
    assert spec.runs == 18
    # the last axis varies fastest; device d of each grid point is run point * 3 + d
    assert spec.grid_values(0) == {"eps": 10.0, "drive_amplitude": 1.0}
    assert spec.grid_values(4) == {"eps": 20.0, "drive_amplitude": 2.0}


def test_a_missing_file_and_bad_yaml_name_the_spec(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="^spec:"):
        load_spec(tmp_path / "none.yaml")
    (tmp_path / "bad.yaml").write_text("mode: [")
    with pytest.raises(ValueError, match="^spec:"):
        load_spec(tmp_path / "bad.yaml")


def test_draws_follow_their_distribution_and_the_device_not_the_order() -> None:
    spec = parse_spec(
        {
            "mode": "forced",
            "devices": 2000,
            "seed": 5,
            "vary": {
                "eps": {"dist": "normal", "rel_std": 0.1},  # around the mode's 20 1/s
                "drive_amplitude": {"dist": "uniform", "low": 1.0, "high": 3.0},
            },
        }
    )
    p = Planner(spec)
    vals = np.array([[v for _, v in p.values(i)] for i in range(spec.runs)])
    n = spec.runs
    # closed forms: normal(20, 2) and uniform(1, 3), at 5 standard errors
    assert abs(vals[:, 0].mean() - 20.0) < 5 * 2.0 / np.sqrt(n)
    assert abs(vals[:, 0].std() - 2.0) < 5 * 2.0 / np.sqrt(2 * n)
    assert abs(vals[:, 1].mean() - 2.0) < 5 * (2.0 / np.sqrt(12)) / np.sqrt(n)
    assert vals[:, 1].min() >= 1.0 and vals[:, 1].max() <= 3.0
    # a run's values do not depend on which runs were drawn before it
    assert Planner(spec).values(1234) == p.values(1234)
    # nor on the order of vary, nor on another quantity varied beside
    flipped = parse_spec(
        {
            "mode": "forced",
            "devices": 2000,
            "seed": 5,
            "vary": {
                "mass": {"dist": "normal", "rel_std": 0.1},
                "drive_amplitude": {"dist": "uniform", "low": 1.0, "high": 3.0},
                "eps": {"dist": "normal", "rel_std": 0.1},
            },
        }
    )
    a, b = dict(p.values(77)), dict(Planner(flipped).values(77))
    assert (a["eps"], a["drive_amplitude"]) == (b["eps"], b["drive_amplitude"])


def test_a_device_keeps_its_draws_at_every_grid_point_and_runs_their_own_noise() -> None:
    spec = parse_spec(
        {
            "mode": "forced",
            "devices": 4,
            "vary": {
                "temperature": {"grid": [290.0, 310.0], "target": "sim"},
                "eps": {"dist": "normal", "rel_std": 0.1, "target": "sim"},
            },
        }
    )
    p = Planner(spec)
    a, b = p.setup(1), p.setup(5)  # device 1 at both temperatures
    assert dict(a.values)["eps"] == dict(b.values)["eps"]
    assert a.sim.temperature == 290.0 and b.sim.temperature == 310.0
    assert a.sim.eps == dict(a.values)["eps"]
    # target sim: the estimator keeps the nominal damping
    assert a.estimator.eps == 20.0
    seeds = {p.setup(i).noise_seed for i in range(spec.runs)}
    assert len(seeds) == spec.runs


def test_an_unknown_base_is_refused_naming_it() -> None:
    with pytest.raises(ValueError, match="^base:"):
        Planner(parse_spec({"mode": "forced", "base": "no_such_device"}))


def test_drawn_parameters_the_nodes_refuse_make_an_invalid_run() -> None:
    spec = parse_spec({"mode": "forced", "vary": {"eps": {"grid": [-5.0, 20.0]}}})
    p = Planner(spec)
    bad = p.setup(0)
    assert getattr(bad, "error", "").startswith("eps:")
    assert not hasattr(p.setup(1), "error")
