"""The FTR linear range at low Q: 10 √(εωn) is ωn/3 at Q = 1e3, and what limits it there.

With x held at zero the rate is read exactly whatever the rate (the force that holds x is
``F_x = −2Ωz ẏ − Ω̇z y``, with no centrifugal term: it multiplies x); the drive mode
softens to ``√(ωn² − Ωz²)`` (the centrifugal Ωz² y), which the PLL follows. What limits
the range is the sampled loop: Coriolis exchanges the slow amplitudes X and Y at the rate
Ωz, ``Ẋ = ΩzY + …``, ``Ẏ = −ΩzX + …``, while the rebalance force and the decoupling force
``2Ω̂ẋ`` act on amplitudes measured over the last interval and held over the next (a delay
of about 1.5 intervals): the loop must be fast against Ωz per update. At one update a period
10 √(εωn) is ΩzT = 2 rad and the pair loses lock (nor does another bandwidth, or the
decoupling turned by the delay or left out, hold it: docs/control.md). Two updates a period
(ΩzT = 1 rad) hold it, to 1e-5 of the rate.
"""

from __future__ import annotations

import math

import numpy as np
from _devices import DT, OMEGA_N, PERIOD, config, isotropic

from vibrogyro_ros.core.control import run_closed_loop

Q = 1e3
TOP = 10.0 * math.sqrt(OMEGA_N / Q * OMEGA_N)  # 19 869 rad/s = 0.316 ωn


def _ramp(t: np.ndarray) -> np.ndarray:
    """0 for 300 periods, then up to TOP over 200 periods (as a device meets it), then held."""
    return TOP * np.clip((t - 300 * PERIOD) / (200 * PERIOD), 0.0, 1.0)


def test_two_updates_a_period_hold_ten_times_the_open_loop_range_at_q_1e3() -> None:
    run = run_closed_loop(
        isotropic(Q), config("ftr", Q, samples_per_update=16), dt=DT, n_updates=2200,
        omega_z=_ramp,
    )  # fmt: skip
    loop = run.loop
    assert loop["saturated"].max() == 0.0
    assert np.max(np.abs(loop["rate"][-100:] / TOP - 1.0)) <= 1e-5
    # the drive follows the mode softened by the centrifugal term: √(ωn² − Ωz²)
    soft = math.sqrt(OMEGA_N**2 - TOP**2)
    assert np.max(np.abs(loop["omega"][-100:] / soft - 1.0)) <= 1e-6
    assert soft / OMEGA_N < 0.95  # (5 % below the centre: a real shift)


def test_one_update_a_period_loses_lock_at_q_1e3_and_says_so() -> None:
    """ΩzT = 2 rad at one update a period: lock lost, reported as saturated, not silently."""
    run = run_closed_loop(isotropic(Q), config("ftr", Q), dt=DT, n_updates=1100, omega_z=_ramp)
    sat = run.loop["saturated"]
    assert sat[:300].max() == 0.0 and sat[500:].max() == 1.0
    # at half that rate (5 √(εωn), ΩzT = 1 rad) the same loop settles
    top = 0.5 * TOP
    run = run_closed_loop(
        isotropic(Q), config("ftr", Q), dt=DT, n_updates=2900,
        omega_z=lambda t: top * np.clip((t - 300 * PERIOD) / (2000 * PERIOD), 0.0, 1.0),
    )  # fmt: skip
    assert run.loop["saturated"].max() == 0.0
    assert np.max(np.abs(run.loop["rate"][-50:] / top - 1.0)) <= 1e-5
