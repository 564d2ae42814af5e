"""Whole-angle mode: the pattern held, the angle, the drift of damping anisotropy.

Amplitude and quadrature held and the angle of an ideal resonator measured; the drift of
damping anisotropy against the averaged theory (digest §7).

The truth is the pattern of the true states by eqs. (31)/(32) and (8) with inertial
velocities (``pattern_truth``), the propagation checked against the DOP853 re-integration.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from _closed_loop_reference import pattern_truth, reference_closed_loop
from _devices import AMPLITUDE, DT, OMEGA_N, PERIOD, SPP, config, isotropic

from vibrogyro_ros.core.control import run_closed_loop

START = (AMPLITUDE, 0.0, 0.0, 0.0)


def _per_interval(values: np.ndarray) -> np.ndarray:
    return values.reshape(-1, SPP).mean(axis=1)


def test_whole_angle_holds_the_pattern_and_measures_the_angle_of_an_ideal_resonator() -> None:
    q, wz = 1e3, 100.0
    p = isotropic(q)
    cfg = config("whole_angle", q)
    n_up = 900  # 1.4 turns of the case
    run = run_closed_loop(p, cfg, dt=DT, n_updates=n_up, omega_z=wz, state0=START)
    ref, _ = reference_closed_loop(p, cfg, dt=DT, n_updates=150, omega_z=wz, state0=START)
    n = ref.shape[0]
    assert np.max(np.abs(run.state[:n, :2] - ref[:, :2])) <= 1e-8 * AMPLITUDE
    a, b, _ = pattern_truth(run.state, OMEGA_N, wz)
    settled = slice(100 * SPP, None)
    assert np.max(np.abs(np.hypot(a, b)[settled] / AMPLITUDE - 1.0)) <= 1e-4
    assert np.max(b[settled] / a[settled]) <= 1e-4
    # angle: the case turned by −(θ − θ0); θ refers to the mean of its interval's samples
    t_m = run.t_update - 0.5 * (SPP - 1) * DT
    err = -run.loop["angle"] - wz * t_m
    turns = wz * (t_m[-1] - t_m[100]) / (2.0 * math.pi)
    assert turns > 1.0
    assert abs(err[-1] - err[100]) / turns <= 1e-6
    assert np.max(np.abs(run.loop["rate"][100:] / wz - 1.0)) <= 1e-6


@pytest.mark.parametrize("beta_deg", [0.0, 45.0, 90.0, 135.0])
def test_the_angle_is_right_wherever_the_oscillation_phase_falls_on_the_update_grid(
    beta_deg: float,
) -> None:
    """The ideal case started at a temporal phase β: 1e-6 rad a turn at every β.

    The force's axis is held over an interval while the pattern turns through it; with no
    correction for the twice-frequency part of that, the scale factor was off by
    sin(2β)/(4Q): 1.6e-3 rad a turn at β = 45° (whole_angle.WholeAngleLoop.force).
    """
    q, wz = 1e3, 100.0
    beta = math.radians(beta_deg)
    start = (AMPLITUDE * math.cos(beta), 0.0, -AMPLITUDE * OMEGA_N * math.sin(beta), 0.0)
    run = run_closed_loop(
        isotropic(q), config("whole_angle", q), dt=DT, n_updates=900, omega_z=wz, state0=start
    )
    t_m = run.t_update - 0.5 * (SPP - 1) * DT
    err = -run.loop["angle"] - wz * t_m
    turns = wz * (t_m[-1] - t_m[100]) / (2.0 * math.pi)
    assert abs(err[-1] - err[100]) / turns <= 1e-6
    assert np.max(np.abs(run.loop["rate"][200:] / wz - 1.0)) <= 1e-6


def test_damping_anisotropy_drift_matches_the_averaged_theory_over_theta() -> None:
    """θ̇ = −Ωz + ¼(ε_1 − ε_2) sin 2(θ − θ_ε): Q = 300, a 10 % damping split at θ_ε = 0.4."""
    q, wz, theta_e = 300.0, 40.0, 0.4
    eps = OMEGA_N / q
    de = 0.1 * eps
    c2, s2 = math.cos(2 * theta_e), math.sin(2 * theta_e)
    p = isotropic(q, c_xx=eps + 0.5 * de * c2, c_yy=eps - 0.5 * de * c2, c_xy=0.5 * de * s2)
    n_up = int(math.pi / wz / PERIOD) + 200  # θ sweeps more than π
    run = run_closed_loop(p, config("whole_angle", q), dt=DT, n_updates=n_up, omega_z=wz,
                          state0=START)  # fmt: skip
    _, _, theta = pattern_truth(run.state, OMEGA_N, wz)
    th = _per_interval(theta)
    t = _per_interval(run.t)
    drift = np.gradient(th, t) + wz
    theory = 0.25 * de * np.sin(2.0 * (th - theta_e))
    settled = slice(100, -2)
    assert th[100] - th[-3] > math.pi  # the whole range of θ was swept
    assert np.max(np.abs(drift[settled] - theory[settled])) <= 0.05 * 0.25 * de
    # the drift is really there: 10 % of the rate, which the loop's own rate shows too
    assert np.max(np.abs(theory)) > 0.1 * wz
    rate_theory = wz - 0.25 * de * np.sin(2.0 * (run.loop["angle"] - theta_e))
    assert np.max(np.abs(run.loop["rate"][settled] - rate_theory[settled])) <= 0.05 * 0.25 * de


def test_quadrature_control_keeps_a_split_locked_pattern_precessing() -> None:
    """A split the free pattern locks to is no lock under whole-angle control.

    A 20 rad/s frequency split locks the free pattern at Ωz = 5 rad/s < Δω/2 (digest §7);
    under whole-angle control it precesses at Ωz.
    """
    from vibrogyro_ros.core.propagator import Propagator

    q, wz, split, th0 = 1e3, 5.0, 20.0, 0.3
    d = split / OMEGA_N
    p = isotropic(q, k_xx=OMEGA_N**2 * (1 + d), k_yy=OMEGA_N**2 * (1 - d))
    start = (AMPLITUDE * math.cos(th0), AMPLITUDE * math.sin(th0), 0.0, 0.0)
    n_up = 3000
    free = Propagator(isotropic(q, k_xx=p.k_xx, k_yy=p.k_yy, c_xx=0.0, c_yy=0.0), dt=DT,
                      state0=start, omega_z0=wz).step(np.full(n_up * SPP, wz))  # fmt: skip
    _, _, theta_free = pattern_truth(free.state, OMEGA_N, wz)
    assert np.ptp(theta_free) < 1.0  # locked: it swings, it does not turn
    cfg = config("whole_angle", q, theta0=th0)
    run = run_closed_loop(p, cfg, dt=DT, n_updates=n_up, omega_z=wz, state0=start)
    _, _, theta = pattern_truth(run.state, OMEGA_N, wz)
    turned = theta[500 * SPP] - theta[-1]
    assert turned == pytest.approx(wz * (run.t[-1] - run.t[500 * SPP]), rel=1e-3)


def test_after_trim_the_split_device_drifts_at_least_100_times_less() -> None:
    """A 20 rad/s split (and k_xy) under whole-angle control, then trimmed by ``trim``.

    The device is made stiff by the tuning's margin, so that after its negative springs its
    ωn is the nominal one (an interval of a whole number of periods, see docs/control.md).
    The drift is the slope of the angle output's error against the case's true angle.
    """
    from vibrogyro_ros.core.identification.campaign import plan_campaign
    from vibrogyro_ros.core.identification.trim import trim

    q, wz, th0 = 1e3, 5.0, 0.3
    h, kxy = 10.0 * OMEGA_N, 3.0 * OMEGA_N  # ≈ a 20.9 rad/s split
    mean = OMEGA_N**2 + h + kxy
    p = isotropic(q, k_xx=mean + h, k_yy=mean - h, k_xy=kxy)
    e_id = OMEGA_N / 50.0
    forcing = {"eps": e_id, "f": e_id * OMEGA_N * 1e-6, "periods": 600,
               "omegas": [OMEGA_N * 0.96, OMEGA_N * 1.04]}  # fmt: skip

    def plan(r):
        return plan_campaign(k_xx=r.k_xx, k_yy=r.k_yy, k_xy=r.k_xy, **forcing)

    tuned = trim(plan(p), replan=plan).tuning.apply(p)
    assert abs(tuned.omega_n / OMEGA_N - 1.0) < 1e-9

    def drift(device) -> float:
        run = run_closed_loop(device, config("whole_angle", q, theta0=th0), dt=DT,
                              n_updates=10000, omega_z=wz,
                              state0=(AMPLITUDE * math.cos(th0), AMPLITUDE * math.sin(th0), 0, 0),
                              keep_samples=False)  # fmt: skip
        t_m = run.t_update - 0.5 * (SPP - 1) * DT
        err = -(run.loop["angle"] - th0) - wz * t_m
        return abs(float(np.polyfit(t_m[1000:], err[1000:], 1)[0]))

    before, after = drift(p), drift(tuned)
    assert before > 1e-5  # rad/s: the split's drift under control
    assert after * 100.0 <= before
