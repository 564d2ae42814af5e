"""The closed-loop stream gives the same run however the samples are cut into blocks."""

from __future__ import annotations

import numpy as np
import pytest
from _devices import AMPLITUDE, DT, OMEGA_N, SPP, config, isotropic

from vibrogyro_ros.core.control import LOOP_STATES, ClosedLoopStream, run_closed_loop
from vibrogyro_ros.core.params import ThermalNoise


@pytest.mark.parametrize("mode", ["ftr", "whole_angle"])
@pytest.mark.parametrize("thermal", [False, True])
def test_blocks_of_any_size_give_the_interval_by_interval_run(mode: str, thermal: bool) -> None:
    q = 1e3
    p = isotropic(q, k_xx=OMEGA_N**2 * 1.001, k_xy=1e-4 * OMEGA_N**2)
    n_up = 60
    noise = ThermalNoise(temperature=300.0, mass=2e-9) if thermal else None
    start = (AMPLITUDE, 0.0, 0.0, 0.0)
    ref = run_closed_loop(p, config(mode, q), dt=DT, n_updates=n_up, omega_z=10.0,
                          state0=start, thermal=noise, rng=np.random.default_rng(5))  # fmt: skip
    stream = ClosedLoopStream(config(mode, q), dt=DT, state0=start, omega_z0=10.0,
                              thermal=noise, rng=np.random.default_rng(5))  # fmt: skip
    sizes = [45, 7, 100, 1, 320, 13]
    states, rows, t_up = [], [], []
    done = 0
    k = 0
    while done < n_up * SPP:
        m = min(sizes[k % len(sizes)], n_up * SPP - done)
        blk = stream.step(p, np.full(m, 10.0))
        states.append(blk.state)
        rows.append(blk.rows)
        t_up.append(blk.t_update)
        done += m
        k += 1
    got = np.vstack(states)
    table = np.vstack(rows)
    assert table.shape == (n_up, len(LOOP_STATES))
    assert np.max(np.abs(got[:, :2] - ref.state[:, :2])) <= 1e-11 * AMPLITUDE
    assert np.allclose(np.concatenate(t_up), ref.t_update, rtol=0.0, atol=1e-12)
    for i, name in enumerate(LOOP_STATES):
        scale = max(1.0, float(np.max(np.abs(ref.loop[name]))))
        assert np.max(np.abs(table[:, i] - ref.loop[name])) <= 1e-9 * scale, name
