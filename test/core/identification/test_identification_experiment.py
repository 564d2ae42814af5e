"""Tests of the simulated identification test run, :mod:`...identification.experiment`.

Expected values: a closed-form steady state and scipy DOP853 on the equations of motion.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from _identification_cases import EPS, PERIODS, F, paper_state, steady_amplitudes, steady_state_at
from scipy.integrate import solve_ivp

from vibrogyro_ros.core import identification as ident
from vibrogyro_ros.core.params import Drive, ResonatorParams


def test_paper_run_is_the_forced_solution_to_rounding():
    # Zero start: after 30 periods the free part has decayed by e^{-eps t/2} = e^{-20 pi}.
    omega = 3.0
    X = steady_amplitudes(k_xx=10.95, k_yy=9.95, k_xy=0.5, eps=EPS, f=F, omega=omega)
    ref = steady_state_at(X, omega, PERIODS * 2 * math.pi / omega)
    got = paper_state(0.5, omega)
    assert np.max(np.abs(got - ref)) < 1e-12


def test_simulator_matches_dop853():
    params = ResonatorParams(k_xx=10.95, k_yy=9.95, k_xy=0.5, c_xx=2.0, c_yy=2.0)
    omega = 3.0
    run = ident.simulate_forced(
        params,
        drive=Drive.identification(omega=omega, f=F),
        periods=10,
        samples_per_period=16,
        state0=(0.1, -0.2, 0.3, 0.05),
    )

    def rhs(t, s):
        x, y, vx, vy = s
        fd = F * math.sin(omega * t)
        return [
            vx,
            vy,
            -10.95 * x - 0.5 * y - 2.0 * vx + fd,
            -0.5 * x - 9.95 * y - 2.0 * vy + fd,
        ]

    sol = solve_ivp(
        rhs, (0.0, run.t[-1]), run.state[0], method="DOP853", t_eval=run.t, rtol=1e-12, atol=1e-14
    )
    assert sol.success
    assert np.max(np.abs(sol.y.T - run.state)) < 1e-10


def test_simulator_with_cross_damping_and_drive_phase_matches_dop853():
    params = ResonatorParams(k_xx=5.0, k_yy=7.0, k_xy=-0.8, c_xx=0.3, c_yy=0.5, c_xy=0.1)
    drive = Drive(omega=2.2, amp_x=0.7, phase_x=0.4, amp_y=-0.3, phase_y=-1.1)
    run = ident.simulate_forced(params, drive=drive, periods=6, samples_per_period=12)
    K = np.array([[5.0, -0.8], [-0.8, 7.0]])
    C = np.array([[0.3, 0.1], [0.1, 0.5]])

    def rhs(t, s):
        q, v = s[:2], s[2:]
        force = [0.7 * math.sin(2.2 * t + 0.4), -0.3 * math.sin(2.2 * t - 1.1)]
        return np.concatenate((v, -K @ q - C @ v + force))

    sol = solve_ivp(
        rhs, (0.0, run.t[-1]), np.zeros(4), method="DOP853", t_eval=run.t, rtol=1e-12, atol=1e-14
    )
    assert np.max(np.abs(sol.y.T - run.state)) < 1e-10


def test_simulator_rejects_bad_arguments():
    params = ResonatorParams.identification(h=0.5, omega_n_sq=10.45, k_xy=0.5, eps=2.0)
    drive = Drive.identification(omega=3.0, f=1.0)
    with pytest.raises(ValueError, match=r"^periods"):
        ident.simulate_forced(params, drive=drive, periods=0)
    with pytest.raises(ValueError, match=r"^periods"):
        ident.simulate_forced(params, drive=drive, periods=2.5)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match=r"^samples_per_period"):
        ident.simulate_forced(params, drive=drive, periods=3, samples_per_period=2)
    # the fastest resonance, sqrt(10.45 + hypot(0.5, 0.5)) = 3.3402 rad/s, needs 8 samples per its
    # period: at a drive of 1 rad/s that is ceil(8 * 3.3402 / 1) = 27 per drive period
    slow = Drive.identification(omega=1.0, f=1.0)
    assert ident.min_samples_per_period(params, omega=1.0) == 27
    # a drive so slow that no integer grid holds it (the ceil of an infinite need)
    with pytest.raises(ValueError, match=r"^omega: 1e-300 rad/s is too slow"):
        ident.min_samples_per_period(params, omega=1e-300)
    with pytest.raises(ValueError, match=r"^samples_per_period: must be a whole number >= 27"):
        ident.simulate_forced(params, drive=slow, periods=3, samples_per_period=26)
    assert ident.simulate_forced(params, drive=slow, periods=3, samples_per_period=27).t.size == 82
    with pytest.raises(ValueError, match=r"^params"):
        ident.simulate_forced(
            ResonatorParams(k_xx=10.0, k_yy=10.0, omega_x=0.1), drive=drive, periods=3
        )
    with pytest.raises(ValueError, match=r"^state0"):
        ident.simulate_forced(params, drive=drive, periods=3, state0=(0.0, math.nan, 0, 0))
