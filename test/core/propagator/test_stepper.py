"""The stepper: path selection, block splitting, the case angle, validation of its inputs."""

from __future__ import annotations

import math

import numpy as np
import pytest

from vibrogyro_ros.core.params import Drive, ResonatorParams
from vibrogyro_ros.core.propagator import PATHS, Propagator, simulate


def test_block_splitting_does_not_change_the_result():
    wn = 2 * math.pi
    for p in (
        ResonatorParams.isotropic(omega_n=wn),
        ResonatorParams.isotropic(omega_n=wn, eps=0.1),
        ResonatorParams(k_xx=wn**2, k_yy=wn**2 * 1.05, c_xx=0.1, c_yy=0.05),
    ):
        dt = 1 / 40
        t = np.arange(1, 2001) * dt
        w = 0.2 * np.sin(1.3 * t)
        whole = Propagator(p, dt=dt, state0=(1, 0, 0, 2)).step(w).state
        prop = Propagator(p, dt=dt, state0=(1, 0, 0, 2))
        parts = [prop.step(w[a:b]).state for a, b in ((0, 1), (1, 700), (700, 701), (701, 2000))]
        assert np.max(np.abs(np.vstack(parts) - whole)) < 1e-11


def test_case_angle_is_exact_integral_of_linear_profile():
    p = ResonatorParams.isotropic(omega_n=2 * math.pi)
    prop = Propagator(p, dt=0.01, omega_z0=0.0)
    blk = prop.step(np.linspace(0.01, 1.0, 100))  # Ωz = t on [0, 1]
    assert blk.phi[-1] == pytest.approx(0.5, abs=1e-14)


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"dt": float("nan")}, "dt"),
        ({"dt": 0.2}, "dt"),  # 5 samples per period
        ({"dt": 0.01, "state0": (0, 0, float("inf"), 0)}, "state0"),
        ({"dt": 0.01, "state0": (0, 0, 0)}, "state0"),
        ({"dt": 0.01, "omega_z0": 7.0}, "omega_z0"),
        ({"dt": 0.01, "t0": float("nan")}, "t0"),
    ],
)
def test_bad_construction_names_the_field(kwargs, field):
    p = ResonatorParams.isotropic(omega_n=2 * math.pi)
    with pytest.raises(ValueError, match=f"^{field}:"):
        Propagator(p, **kwargs)


@pytest.mark.parametrize("bad", [float("nan"), float("inf"), 6.3, -100.0])
def test_bad_rate_samples_rejected_and_state_untouched(bad):
    p = ResonatorParams.isotropic(omega_n=2 * math.pi)
    prop = Propagator(p, dt=0.01, state0=(1, 0, 0, 0))
    before = (prop.t, prop.state.copy(), prop.omega_z)
    with pytest.raises(ValueError, match="^omega_z:"):
        prop.step([0.1, bad, 0.2])
    assert prop.t == before[0] and prop.omega_z == before[2]
    assert np.array_equal(prop.state, before[1])


def test_simulate_rejects_non_increasing_grid():
    p = ResonatorParams.isotropic(omega_n=2 * math.pi)
    with pytest.raises(ValueError, match="^t:"):
        simulate(p, t=[0.0, 0.01, 0.01, 0.02], omega_z=[0, 0, 0, 0], state0=(1, 0, 0, 0))


def test_drive_error_is_validated():
    wn = 2 * math.pi
    p = ResonatorParams.isotropic(omega_n=wn, eps=0.1)
    prop = Propagator(p, dt=1 / 32, drive=Drive.forced_y(omega=wn, f=1.0))
    with pytest.raises(ValueError, match="^drive_error:"):
        prop.step(np.zeros(4), drive_error=np.zeros(3))
    with pytest.raises(ValueError, match="^drive_error:"):
        prop.step(np.zeros(2), drive_error=[0.0, np.nan])
    with pytest.raises(ValueError, match="^drive_error:"):
        Propagator(p, dt=1 / 32).step(np.zeros(2), drive_error=np.zeros(2))
    with pytest.raises(ValueError, match="^drive_error:"):
        prop.step(np.zeros(5), drive_error=np.zeros(2), drive_error_hold=2)  # needs 3
    for bad in (0, -3, 1.5, True):
        with pytest.raises(ValueError, match="^drive_error_hold:"):
            prop.step(np.zeros(4), drive_error=np.zeros(4), drive_error_hold=bad)
    for bad in (-1, 2, 5, 0.5, True):
        with pytest.raises(ValueError, match="^drive_error_offset:"):
            prop.step(
                np.zeros(4), drive_error=np.zeros(3), drive_error_hold=2, drive_error_offset=bad
            )
    with pytest.raises(ValueError, match="^drive_error:"):  # offset 1 + 4 samples: 3 holds
        prop.step(np.zeros(4), drive_error=np.zeros(2), drive_error_hold=2, drive_error_offset=1)
    assert prop.n_samples == 0


def test_each_path_is_the_class_of_its_name_in_the_table():
    wn = 2 * math.pi
    cases = {
        "inertial": (ResonatorParams.isotropic(omega_n=wn), None),
        "complex": (ResonatorParams.isotropic(omega_n=wn, eps=0.1), None),
        "general": (ResonatorParams.isotropic(omega_n=wn), Drive.forced_y(omega=wn, f=1.0)),
    }
    for name, (p, drive) in cases.items():
        prop = Propagator(p, dt=1 / 32, drive=drive)
        assert prop.path == name == PATHS[name].name
        assert type(prop.solver) is PATHS[name]
    # A zero drive is no drive: the undamped isotropic resonator keeps its exact path.
    zero = Drive.forced_y(omega=wn, f=0.0)
    assert Propagator(ResonatorParams.isotropic(omega_n=wn), dt=1 / 32, drive=zero).path == (
        "inertial"
    )
