"""With thermal noise, the closed loops' angle random walk is the thermal limit.

The limit is the closed form ``N = √(k_B T/(m A² ω Q))`` of
:func:`vibrogyro_ros.core.limits.thermal_arw`; the ARW is read from the overlapping Allan
deviation of the loop's rate (computed here) at τ = 10 ms, above the loop's time constant
(1/ω_L ≈ 0.8 ms) and below the record's tenth. The loop changes the bandwidth, not the ARW.
The harmonic intervals draw the thermal force as the general path does (tested to rounding
with the same draws).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from _devices import AMPLITUDE, DT, OMEGA_N, PERIOD, config, isotropic

from vibrogyro_ros.core.control import run_closed_loop
from vibrogyro_ros.core.limits import thermal_arw
from vibrogyro_ros.core.params import ThermalNoise

Q = 1e3
THERMAL = ThermalNoise(temperature=300.0, mass=2e-9)


def _oadev(y: np.ndarray, m: int) -> float:
    c = np.cumsum(np.concatenate(([0.0], y)))
    avg = (c[m:] - c[:-m]) / m
    d = avg[m:] - avg[:-m]
    return math.sqrt(0.5 * float(np.mean(d * d)))


def test_the_harmonic_intervals_draw_the_thermal_noise_as_the_general_path() -> None:
    p = isotropic(Q, k_xx=OMEGA_N**2 * 1.001, k_xy=1e-4 * OMEGA_N**2, c_xy=0.01 * OMEGA_N / Q)
    kw = {"dt": DT, "n_updates": 150, "omega_z": 10.0, "thermal": THERMAL}
    a = run_closed_loop(p, config("ftr", Q), rng=np.random.default_rng(3), **kw)  # type: ignore[arg-type]
    b = run_closed_loop(p, config("ftr", Q), rng=np.random.default_rng(3), method="general", **kw)  # type: ignore[arg-type]
    assert np.max(np.abs(a.state[:, :2] - b.state[:, :2])) <= 1e-10 * AMPLITUDE
    assert np.std(a.loop["rate"][100:]) > 1e-4  # the noise is there


@pytest.mark.parametrize(
    ("mode", "state0"), [("ftr", (0.0,) * 4), ("whole_angle", (AMPLITUDE, 0, 0, 0))]
)
def test_closed_loop_arw_is_within_10_percent_of_the_thermal_limit(mode: str, state0) -> None:
    """2.8 s of rate at 10 kHz (30 000 updates, ~3 s of CI per mode)."""
    run = run_closed_loop(isotropic(Q), config(mode, Q), dt=DT, n_updates=30000, omega_z=10.0,
                          thermal=THERMAL, rng=np.random.default_rng(7), state0=state0,
                          keep_samples=False)  # fmt: skip
    limit = thermal_arw(temperature=300.0, mass=2e-9, amplitude=AMPLITUDE, omega=OMEGA_N, quality=Q)
    m = 100
    arw = _oadev(run.loop["rate"][2000:], m) * math.sqrt(m * PERIOD)
    assert arw == pytest.approx(limit, rel=0.10)
