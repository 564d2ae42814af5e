"""``vibrogyro analyze`` leaves out the start-up the run actually has (issue 17, finding 6).

The settling time comes from the recorded configuration: the forced transient's from the run's
initial state (its mismatch with the exact steady state, computed here independently of the
estimator from eq. (1)'s periodic solution), so a run started on its exact steady state
(the ``tactical_high_q`` preset) needs none, where the old default left out 2266 s of a 20 s
recording.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from vibrogyro_ros.analysis import default_settle
from vibrogyro_ros.core.paramfile import load_yaml

CONFIG = Path(__file__).resolve().parents[1] / "vibrogyro_ros" / "config"


def _preset(name: str) -> dict:
    return load_yaml((CONFIG / name).read_text(encoding="utf-8"))


def _steady(wn: float, eps: float, f: float, wz: float) -> np.ndarray:
    """Periodic solution of eq. (1) under Fy/m = f sin(ωn t), by its 2×2 complex system."""
    w = wn
    m = np.array(
        [[wn * wn - wz * wz - w * w + 1j * w * eps, -2j * w * wz],
         [2j * w * wz, wn * wn - wz * wz - w * w + 1j * w * eps]]
    )  # fmt: skip
    z = np.linalg.solve(m, np.array([0.0, -1j * f]))
    return np.array([z[0].real, z[1].real, (1j * w * z[0]).real, (1j * w * z[1]).real])


def test_a_run_started_on_its_steady_state_needs_no_settling() -> None:
    cfg = _preset("presets/tactical_high_q.yaml")
    p = cfg["/**"]["ros__parameters"]
    s = _steady(p["omega_n"], p["eps"], p["drive_amplitude"], p["omega_z"])
    assert np.allclose(p["initial_state"], s, rtol=1e-9, atol=0.0)  # (the preset's claim)
    assert default_settle(cfg) == 0.0


def test_a_run_from_rest_leaves_out_its_start_up() -> None:
    cfg = _preset("forced.yaml")
    # (1 + u) e^{−u} = 1e-5, u = εt/2: u = 14.237, ε = 20
    assert default_settle(cfg) == pytest.approx(2.0 * 14.2366 / 20.0, rel=1e-4)
    # a start halfway to the steady state settles sooner, by ln 2 in u
    p = dict(cfg["/**"]["ros__parameters"], rate_source="parameter", omega_z=1.5)
    s = _steady(p["omega_n"], p["eps"], p["drive_amplitude"], 1.5)
    half = {"/**": {"ros__parameters": dict(p, initial_state=[float(v) for v in 0.5 * s])}}
    u = 14.0
    for _ in range(60):
        u = math.log(0.5e5 * (1.0 + u))
    assert default_settle(half) == pytest.approx(2.0 * u / 20.0, rel=1e-9)
