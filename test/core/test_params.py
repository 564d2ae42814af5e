"""Validation of the resonator parameters: each error names its field."""

from __future__ import annotations

import pytest

from vibrogyro_ros.core.params import ResonatorParams


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"k_xx": -1.0, "k_yy": 1.0}, "k_xx"),
        ({"k_xx": 1.0, "k_yy": 1.0, "k_xy": 1.0}, "k_xy"),
        ({"k_xx": 1.0, "k_yy": 1.0, "c_xx": -0.1}, "c_xx"),
        ({"k_xx": 1.0, "k_yy": 1.0, "c_xx": 0.1, "c_yy": 0.1, "c_xy": 0.2}, "c_xy"),
        ({"k_xx": float("nan"), "k_yy": 1.0}, "k_xx"),
        ({"k_xx": 1.0, "k_yy": 1.0, "omega_x": float("inf")}, "omega_x"),
        # the definiteness tests at magnitudes whose products overflow (an OverflowError)
        ({"k_xx": 1e200, "k_yy": 1e200, "k_xy": 1e200}, "k_xy"),
        ({"k_xx": 1.0, "k_yy": 1.0, "c_xx": 1e200, "c_yy": 1e200, "c_xy": 2e200}, "c_xy"),
    ],
)
def test_bad_parameters_name_the_field(kwargs, field):
    with pytest.raises(ValueError, match=f"^{field}:"):
        ResonatorParams(**kwargs)
