"""SimCore, sim_node's simulator stream: blocks, knots, reconfiguration, outputs (no DDS)."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from vibrogyro_ros.core.config import SimConfig, identify_schedule
from vibrogyro_ros.core.sim_stream import SimBlock, SimCore, output_indices


def _drain(core: SimCore) -> list[SimBlock]:
    out = []
    while (b := core.next_block()) is not None:
        out.append(b)
    return out


def test_blocks_join_without_gaps_and_stop_at_duration() -> None:
    cfg = SimConfig(rate_source="parameter", omega_z=0.7, duration=0.1, batch_samples=100)
    blocks = _drain(SimCore(config=cfg))
    t = np.concatenate([b.t for b in blocks])
    assert t[0] == 0.0 and t[-1] == pytest.approx(0.1)
    assert np.allclose(np.diff(t), cfg.dt, rtol=0, atol=1e-15)
    assert len(t) == round(0.1 / cfg.dt) + 1
    assert all(len(b.t) == 100 for b in blocks[:-1])
    # initial state published first, exactly
    assert blocks[0].state[0].tolist() == list(cfg.initial_state)
    assert np.all(blocks[0].omega[:, 2] == 0.7)


def test_blocks_wait_for_covering_knots_and_are_independent_of_their_arrival() -> None:
    cfg = SimConfig(duration=0.2, batch_samples=64)
    knots = [(k * 0.01, 0.3 * math.sin(k * 0.1)) for k in range(25)]
    early = SimCore(config=cfg)
    for t, w in knots:
        assert early.push_knot(t, w) is None
    ref = _drain(early)
    late = SimCore(config=cfg)
    got = []
    for t, w in knots:  # one knot at a time: blocks come out only when covered
        late.push_knot(t, w)
        while (b := late.next_block()) is not None:
            assert b.t[-1] <= t
            got.append(b)
    assert len(got) == len(ref)
    for a, b in zip(got, ref, strict=True):
        assert np.array_equal(a.state, b.state) and np.array_equal(a.t, b.t)


def test_knots_the_true_resonator_cannot_take_are_refused_not_fatal() -> None:
    # With the temperature model on, the propagator runs a resonator whose ω_min is lower
    # than the nominal one: a knot between the two is refused on arrival, and the stream
    # goes on.
    cfg = SimConfig(duration=0.2, temperature=301.0, temperature_coeff_omega_n=-0.5)
    assert cfg.true_params.omega_min < 440.0 < cfg.params.omega_min
    core = SimCore(config=cfg)
    reason = core.push_knot(0.0, 440.0)
    assert reason is not None and "lowest natural frequency" in reason
    assert core.push_knot(0.0, 1.0) is None and core.push_knot(1.0, 1.0) is None
    assert core.next_block() is not None


def test_a_parameter_change_that_the_held_rates_forbid_is_refused_before_it_applies() -> None:
    # Setting temperature at runtime with knots at 440 rad/s held: SimConfig alone accepts
    # it (omega_z = 0); check_reconfigure refuses it before it applies.
    cfg = SimConfig(duration=0.2, temperature_coeff_omega_n=-0.5)
    core = SimCore(config=cfg)
    for t in (0.0, 1.0):
        assert core.push_knot(t, 440.0) is None
    first = core.next_block()
    assert first is not None
    hot = replace(cfg, temperature=301.0)
    with pytest.raises(ValueError, match=r"^temperature: would bring the lowest natural"):
        core.check_reconfigure(hot)
    with pytest.raises(ValueError, match=r"^temperature"):
        core.reconfigure(hot)
    assert core.config is cfg  # unchanged, and the stream goes on
    nxt = core.next_block()
    assert nxt is not None and nxt.t[0] == pytest.approx(first.t[-1] + cfg.dt)
    core.reconfigure(replace(cfg, temperature=300.5))  # ω_min 471 rad/s: allowed
    assert core.push_knot(2.0, 460.0) is None and core.push_knot(3.0, 480.0) is not None


def test_knots_that_would_stall_or_run_away_are_refused() -> None:
    core = SimCore(config=SimConfig(duration=0.2))
    # a first knot after t = 0 (wall-clock stamps, a clock started elsewhere) would leave
    # the samples before it uncoverable: the run would wait forever without a word
    reason = core.push_knot(1.7e9, 0.1)
    assert reason is not None and "after the simulation's start" in reason
    assert core.push_knot(0.0, 0.1) is None
    # a sentinel stamp (2**31 - 1) would be interpolated towards, locking out later knots
    reason = core.push_knot(2.0**31 - 1.0, 0.1)
    assert reason is not None and "more than" in reason
    assert core.push_knot(0.5, 0.1) is None


def test_identify_schedule_and_forcing_restart() -> None:
    tests = identify_schedule(omegas=(3.0, 4.0), periods=30.0, dt=0.01)
    assert tests[0].t_start == 0.0
    assert tests[0].n_samples == math.ceil(30 * 2 * math.pi / 3.0 / 0.01)
    assert tests[1].t_start == pytest.approx(tests[0].n_samples * 0.01)
    cfg = SimConfig(
        mode="identify",
        omega_n=math.sqrt(10.45),
        h=0.5,
        k_xy=0.5,
        eps=2.0,
        drive_amplitude=1.0,
        samples_per_period=16,
        batch_samples=500,
        initial_state=(0.0, 0.0, 0.0, 0.0),
    )
    blocks = _drain(SimCore(config=cfg))
    t = np.concatenate([b.t for b in blocks])
    f = np.concatenate([b.force for b in blocks])
    k1 = round(cfg.tests[1].t_start / cfg.dt)
    # no block straddles the switch; the drive restarts at phase 0: f sin ω(t - t1)
    assert any(b.t[-1] == t[k1] for b in blocks)
    assert f[k1 + 1, 0] == pytest.approx(math.sin(4.0 * cfg.dt), rel=1e-9)


def test_output_indices_pick_the_estimator_reference_samples() -> None:
    idx = output_indices(k0=0, n=100, decimation=32)
    assert idx.tolist() == [16, 48, 80]
    # the same samples whatever the block boundaries
    got = [k0 + i for k0 in range(0, 100, 7) for i in output_indices(k0=k0, n=7, decimation=32)]
    assert got == [16, 48, 80]
