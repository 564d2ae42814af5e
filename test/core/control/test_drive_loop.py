"""Drive loop (PLL + AGC): lock from rest, amplitude, phase through a temperature ramp.

The truth is the DOP853 re-integration of the same closed loop (rtol 1e-12,
``_closed_loop_reference``), and the targets are measured on true states by the test's
own measures (amplitude of y, a least-squares phase of y against the force), never by the
controller's demodulation.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from _closed_loop_reference import (
    amplitude_y,
    force_phase_error,
    reference_closed_loop,
)
from _devices import AMPLITUDE, DT, OMEGA_N, PERIOD, SPP, config, isotropic

from vibrogyro_ros.core.control import run_closed_loop
from vibrogyro_ros.core.noise.models import TemperatureModel


def _phase_errors(run, states, k0: int, k1: int) -> np.ndarray:
    errs = []
    for k in range(k0, k1):
        h = run.held[k]
        carrier = h.theta0 + h.omega * DT * np.arange(1, SPP + 1)
        errs.append(force_phase_error(states[k * SPP : (k + 1) * SPP], carrier, h.uy, h.omega))
    return np.abs(np.asarray(errs))


@pytest.fixture(scope="module")
def from_rest():
    """250 periods from rest, 0.2 % off the PLL's centre: the code and the reference."""
    p = isotropic(1e3, k_xx=(1.002 * OMEGA_N) ** 2, k_yy=(1.002 * OMEGA_N) ** 2)
    cfg = config("drive", 1e3)
    run = run_closed_loop(p, cfg, dt=DT, n_updates=250)
    ref, rows = reference_closed_loop(p, cfg, dt=DT, n_updates=250, omega_z=0.0)
    return p, run, ref, rows


def test_the_closed_loop_propagation_matches_dop853(from_rest) -> None:
    _, run, ref, rows = from_rest
    assert np.max(np.abs(run.state[:, :2] - ref[:, :2])) <= 1e-8 * AMPLITUDE
    assert np.max(np.abs(run.state[:, 2:] - ref[:, 2:])) <= 1e-8 * AMPLITUDE * OMEGA_N
    # the loop itself saw the same pick-offs: its states agree to the same order
    assert np.allclose(run.loop["omega"], rows[:, 0], rtol=1e-12, atol=0.0)


def test_the_drive_loop_locks_from_rest_within_200_periods(from_rest) -> None:
    p, run, ref, _ = from_rest
    settled = slice(200 * SPP, None)
    amp = amplitude_y(ref[settled], p.omega_n) / AMPLITUDE - 1.0
    assert np.max(np.abs(amp)) <= 1e-5
    assert np.max(_phase_errors(run, ref, 200, 250)) < 1e-4
    # and it was not locked at the start (the test can fail)
    assert np.max(np.abs(amplitude_y(ref[: 20 * SPP], p.omega_n) / AMPLITUDE - 1.0)) > 0.1
    # the PLL found the resonance 0.2 % away
    assert run.loop["omega"][-1] == pytest.approx(1.002 * OMEGA_N, rel=1e-9)


def test_the_phase_stays_locked_while_omega_n_ramps_by_one_percent() -> None:
    """A temperature ramp (−30 ppm/K, ε +0.1 %/K) moving ωn by −1 % over 1800 periods.

    Beside it, the open-loop forced mode's scale factor over the same ramp, from the
    closed form (4) at the fixed drive frequency: at least 100× the FTR loop's.
    """
    base = isotropic(1e3)
    temp = TemperatureModel(omega_n_coefficient=-30e-6, eps_coefficient=1e-3)
    n_up, t_start = 2000, 200 * PERIOD
    t_end = n_up * PERIOD
    kelvin = 0.01 / 30e-6

    def params_of(t: float):
        frac = min(max(t - t_start, 0.0) / (t_end - t_start), 1.0)
        return temp.params_at(base, temperature=300.0 + kelvin * frac)

    wz = 10.0
    run = run_closed_loop(params_of, config("ftr", 1e3), dt=DT, n_updates=n_up, omega_z=wz)
    assert params_of(t_end).omega_n == pytest.approx(0.99 * OMEGA_N, rel=1e-12)
    errs = _phase_errors(run, run.state, 300, n_up)
    assert np.max(errs) < 1e-4
    sf_closed = float(np.max(np.abs(run.loop["rate"][300:] / wz - 1.0)))
    # Open loop: x/y amplitude ratio at the fixed ω = ωn(T0) against its value there, (4).
    w = OMEGA_N
    ratios = []
    for k in range(300, n_up):
        pk = params_of(k * PERIOD)
        eps = pk.c_xx
        ratios.append(2 * wz * w / math.hypot(w * w + wz * wz - pk.k_xx, eps * w))
    nominal = 2 * wz / base.c_xx
    sf_open = float(np.max(np.abs(np.asarray(ratios) / nominal - 1.0)))
    assert sf_closed <= 1e-5
    assert sf_open >= 100.0 * sf_closed


@pytest.mark.parametrize("preset", ["consumer_mems", "paper_model", "tactical_high_q"])
def test_the_drive_loop_locks_on_every_preset_device(preset: str) -> None:
    """The gains designed from the averaged dynamics are stable on each preset device."""
    from vibrogyro_ros.core.control import ControlConfig
    from vibrogyro_ros.core.noise.presets import load_preset
    from vibrogyro_ros.core.params import ResonatorParams

    pr = load_preset(preset)
    wn, eps = float(pr["omega_n"]), float(pr["eps"])
    p = ResonatorParams.isotropic(omega_n=wn * 1.001, eps=eps)
    dt = 2 * math.pi / wn / SPP
    cfg = ControlConfig(mode="ftr", amplitude=1.0, omega_center=wn, eps=eps)
    run = run_closed_loop(p, cfg, dt=dt, n_updates=800, omega_z=0.01 * eps)
    amp = amplitude_y(run.state[-SPP:], math.sqrt(p.k_yy - (0.01 * eps) ** 2)) - 1.0
    assert np.max(np.abs(amp)) <= 1e-6
    assert run.loop["rate"][-1] == pytest.approx(0.01 * eps, rel=1e-6)
    assert run.loop["saturated"][-100:].max() == 0.0
