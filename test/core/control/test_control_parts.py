"""The controller's parts: demodulation, gains, configuration checks, saturation status."""

from __future__ import annotations

import math

import numpy as np
import pytest
from _devices import DT, OMEGA_N, config, isotropic

from vibrogyro_ros.core.control import ControlConfig, run_closed_loop
from vibrogyro_ros.core.control.demod import carrier, demodulate
from vibrogyro_ros.core.control.gains import (
    amplitude_gains,
    closed_loop_poles_pi,
    pll_gains,
)


@pytest.mark.parametrize("n", [7, 32, 45])
def test_demodulation_is_exact_for_a_sinusoid_at_the_carrier_over_any_length(n: int) -> None:
    w = 1.013 * OMEGA_N
    theta = carrier(0.3, w, DT, n)
    zx, zy = 0.7 - 0.2j, -0.1 + 0.4j
    t_phase = np.exp(1j * theta)
    states = np.stack(
        ((zx * t_phase).real, (zy * t_phase).real,
         (1j * w * zx * t_phase).real, (1j * w * zy * t_phase).real), axis=1,
    )  # fmt: skip
    gx, gy = demodulate(states, theta, w)
    assert abs(gx - zx) < 1e-14 and abs(gy - zy) < 1e-14


def test_the_gains_put_the_averaged_poles_where_they_are_designed() -> None:
    eps, bw = OMEGA_N / 1e3, 1257.0
    poles = closed_loop_poles_pi(amplitude_gains(bandwidth=bw, eps=eps, omega=OMEGA_N),
                                 eps=eps, omega=OMEGA_N)  # fmt: skip
    assert all(abs(p + bw) < 1e-3 * bw for p in poles)
    g = pll_gains(bw)
    roots = np.roots([1.0, g.kp, g.ki, g.kii])
    assert np.all(roots.real < 0.0)
    assert np.allclose(roots, -bw, rtol=1e-3)


@pytest.mark.parametrize(
    ("field", "value"),
    [("mode", "rate"), ("amplitude", -1.0), ("omega_center", 0.0), ("eps", float("nan")),
     ("samples_per_update", 0), ("bandwidth", -1.0), ("max_force", float("inf"))],
)  # fmt: skip
def test_a_bad_control_setting_is_refused_naming_its_field(field: str, value: object) -> None:
    kwargs: dict[str, object] = {
        "mode": "ftr", "amplitude": 1e-6, "omega_center": OMEGA_N, "eps": 62.8,
    }  # fmt: skip
    kwargs[field] = value
    with pytest.raises(ValueError, match=f"^{field}:"):
        ControlConfig(**kwargs)  # type: ignore[arg-type]


def test_a_loop_that_cannot_reach_its_set_point_says_so() -> None:
    """A force limit below the steady drive: the AGC saturates, and every update says so."""
    q = 1e3
    cfg = config("drive", q, max_force=0.5 * (OMEGA_N / q) * OMEGA_N * 1e-6)
    run = run_closed_loop(isotropic(q), cfg, dt=DT, n_updates=300)
    assert run.loop["saturated"][-100:].min() == 1.0
    assert run.loop["amplitude"][-1] < 0.6e-6
    ok = run_closed_loop(isotropic(q), config("drive", q), dt=DT, n_updates=300)
    assert ok.loop["saturated"][-100:].max() == 0.0


def test_the_update_interval_is_configurable() -> None:
    """Two updates a period lock as one does; four periods an update too (slower loops)."""
    q = 1e3
    for spu, n_up in ((16, 400), (128, 150)):
        run = run_closed_loop(isotropic(q), config("drive", q, samples_per_update=spu),
                              dt=DT, n_updates=n_up)  # fmt: skip
        assert run.loop["amplitude"][-1] == pytest.approx(1e-6, rel=1e-5)
        assert run.state.shape == (spu * n_up, 4)
    assert math.isfinite(run.loop["omega"][-1])


@pytest.mark.parametrize("mode", ["drive", "ftr", "whole_angle"])
def test_the_harmonic_intervals_agree_with_the_general_path(mode: str) -> None:
    """Both propagations are exact, so they agree to rounding.

    An anisotropic, cross-damped device over 600 periods, the rate constant within the
    intervals and then varying within them (the harmonic run falls back to the general path
    there).
    """
    q = 1e3
    eps = OMEGA_N / q
    p = isotropic(q, k_xx=OMEGA_N**2 * 1.001, k_yy=OMEGA_N**2 * 0.999,
                  k_xy=1e-4 * OMEGA_N**2, c_yy=1.1 * eps, c_xy=0.01 * eps)  # fmt: skip
    t_switch = 400 * 32 * DT

    def rate(t: np.ndarray) -> np.ndarray:
        return np.where(t <= t_switch, 10.0, 10.0 + 5.0 * np.sin(200.0 * (t - t_switch)))

    kw = {"dt": DT, "n_updates": 600, "omega_z": rate, "state0": (1e-6, 0.0, 0.0, 0.0)}
    a = run_closed_loop(p, config(mode, q), **kw)  # type: ignore[arg-type]
    b = run_closed_loop(p, config(mode, q), method="general", **kw)  # type: ignore[arg-type]
    assert np.max(np.abs(a.state[:, :2] - b.state[:, :2])) <= 1e-10 * 1e-6
    assert np.max(np.abs(a.force - b.force)) <= 1e-9 * np.max(np.abs(b.force))
    assert np.allclose(a.phi, b.phi, rtol=0.0, atol=1e-12)
