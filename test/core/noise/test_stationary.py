"""Stationary starts (core/noise/stationary.py) against equipartition and the propagator.

Equipartition, the thermal covariance against a long simulation, the periodic solution checked
by propagating it.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from vibrogyro_ros.core.noise import (
    forced_steady_state,
    thermal_covariance,
)
from vibrogyro_ros.core.params import BOLTZMANN, Drive, ResonatorParams, ThermalNoise
from vibrogyro_ros.core.propagator import Propagator

WN = 2.0 * math.pi


def test_thermal_covariance_is_equipartition_at_rest() -> None:
    p = ResonatorParams.isotropic(omega_n=3.0, eps=0.4)
    th = ThermalNoise(temperature=290.0, mass=1e-20)
    cov = thermal_covariance(p, omega_z=0.0, thermal=th)
    kt_m = BOLTZMANN * 290.0 / 1e-20
    assert np.allclose(np.diag(cov), [kt_m / 9.0, kt_m / 9.0, kt_m, kt_m], rtol=1e-10)
    assert np.allclose(cov - np.diag(np.diag(cov)), 0.0, atol=1e-12 * kt_m)


def test_stationary_starts_refuse_what_has_no_stationary_state() -> None:
    # above the lowest natural frequency (the "covariance" had negative variances), NaN,
    # and no damping (no dissipation: no thermal equilibrium to start from)
    th = ThermalNoise(temperature=300.0, mass=1e-9)
    p = ResonatorParams.isotropic(omega_n=WN, eps=0.5)
    for w in (1.5 * WN, math.nan):
        with pytest.raises(ValueError, match="^omega_z:"):
            thermal_covariance(p, omega_z=w, thermal=th)
        with pytest.raises(ValueError, match="^omega_z:"):
            forced_steady_state(p, drive=Drive.forced_y(omega=WN, f=1.0), omega_z=w)
    with pytest.raises(ValueError, match="^params:"):
        thermal_covariance(ResonatorParams.isotropic(omega_n=WN), omega_z=0.0, thermal=th)


def test_thermal_covariance_matches_a_long_simulation_when_rotating() -> None:
    # With Ωz ≠ 0 and anisotropic damping, the Lyapunov solution against the time average of
    # the propagator's thermal motion (lead's code; an independent path).
    p = ResonatorParams(k_xx=40.0, k_yy=36.0, c_xx=0.6, c_yy=0.3, c_xy=0.1)
    th = ThermalNoise(temperature=300.0, mass=1e-20)
    cov = thermal_covariance(p, omega_z=1.5, thermal=th)
    prop = Propagator(p, dt=0.05, omega_z0=1.5, thermal=th, rng=np.random.default_rng(11))
    s = prop.step(np.full(400_000, 1.5)).state[2000:]
    emp = np.cov(s.T)
    scale = np.sqrt(np.outer(np.diag(cov), np.diag(cov)))
    assert np.max(np.abs(emp - cov) / scale) < 0.05


def test_forced_steady_state_is_periodic_under_the_propagator() -> None:
    p = ResonatorParams(k_xx=41.0, k_yy=39.0, k_xy=0.5, c_xx=0.3, c_yy=0.2)
    drive = Drive(omega=6.2, amp_x=0.3, phase_x=0.2, amp_y=1.0, phase_y=-0.4)
    s0 = forced_steady_state(p, drive=drive, omega_z=0.7)
    prop = Propagator(p, dt=0.01, state0=s0, omega_z0=0.7, drive=drive)
    blk = prop.step(np.full(5000, 0.7))
    for k in (0, 1234, 4999):
        ref = forced_steady_state(p, drive=drive, omega_z=0.7, t=float(blk.t[k]))
        assert np.allclose(blk.state[k], ref, rtol=0.0, atol=1e-10 * float(np.max(np.abs(s0))))
