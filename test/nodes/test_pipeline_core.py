"""The pure stream logic behind sim_node and estimator_node (no DDS)."""

from __future__ import annotations

import math
import re
from dataclasses import replace

import numpy as np
import pytest
from vibrogyro_ros.core.pipeline import (
    CLOCK_HEARTBEAT_S,
    EstimatorCore,
    EstimatorNodeConfig,
    FlowControl,
    SimConfig,
    SimCore,
    _sim_noise_parameters,
    heartbeat_due,
    identify_schedule,
    output_indices,
    sim_config_from_parameters,
    stream_bench,
)

from vibrogyro_ros.core.noise import PickoffNoise, bench_sources


def _drain(core: SimCore) -> list:  # type: ignore[type-arg]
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
    # than the nominal one: a knot between the two was accepted, then the next block raised
    # out of the node (sim_node exited 2). It is refused on arrival now.
    cfg = SimConfig(duration=0.2, temperature=301.0, temperature_coeff_omega_n=-0.5)
    assert cfg.true_params.omega_min < 440.0 < cfg.params.omega_min
    core = SimCore(config=cfg)
    reason = core.push_knot(0.0, 440.0)
    assert reason is not None and "lowest natural frequency" in reason
    assert core.push_knot(0.0, 1.0) is None and core.push_knot(1.0, 1.0) is None
    assert core.next_block() is not None


def test_a_parameter_change_that_the_held_rates_forbid_is_refused_before_it_applies() -> None:
    # Setting temperature at runtime with knots at 440 rad/s held: SimConfig alone accepted
    # it (omega_z = 0), and the post-set reconfigure raised out of the node.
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
    # a first knot after t = 0 (wall-clock stamps, a clock started elsewhere) left the
    # samples before it uncoverable: the run waited forever without a word
    reason = core.push_knot(1.7e9, 0.1)
    assert reason is not None and "after the simulation's start" in reason
    assert core.push_knot(0.0, 0.1) is None
    # a sentinel stamp (2**31 - 1) was interpolated towards, locking out every later knot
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


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"mode": "spin"}, "mode"),
        ({"mode": "forced", "eps": 0.0}, "eps"),
        ({"samples_per_period": 4}, "samples_per_period"),
        ({"samples_per_period": float("nan")}, "samples_per_period"),
        ({"batch_samples": 2.5}, "batch_samples"),
        ({"omega_z": 1e4}, "omega_z"),
        ({"h": 1e9}, "h"),
        ({"initial_state": (1.0, 2.0, 3.0)}, "initial_state"),
        ({"initial_state": (1e31, 0.0, 0.0, 0.0)}, "initial_state"),
        ({"mode": "forced", "eps": 1.0, "drive_amplitude": -1e31}, "drive_amplitude"),
        ({"rate_source": "imu"}, "rate_source"),
    ],
)
def test_sim_config_validates(kwargs: dict, field: str) -> None:  # type: ignore[type-arg]
    with pytest.raises(ValueError, match=rf"^{field}:"):
        SimConfig(**kwargs)


@pytest.mark.parametrize(
    ("kwargs", "needle"),
    [
        # values as a YAML file or a recording can hold them: these raised TypeErrors or
        # float()'s unnamed "could not convert string to float"
        ({"mass": None}, "mass: must be a number, got None"),
        ({"eps": "fast"}, "eps: must be a number, got 'fast'"),
        ({"omega_n": True}, "omega_n: must be a number, got True"),
        ({"samples_per_period": 32.0}, "samples_per_period: must be an integer, got 32.0"),
        ({"thermal_noise": 1}, "thermal_noise: must be true or false, got 1"),
        ({"mode": 3}, "mode: must be a string, got 3"),
        ({"initial_state": 5}, "initial_state: must be a list of numbers, got 5"),
        ({"initial_state": [1, "a", 0, 0]}, "initial_state: must be a list of numbers"),
        ({"identify_omegas": None}, "identify_omegas: must be a list of numbers, got None"),
    ],
)
def test_parameters_of_the_wrong_type_are_refused_by_name(
    kwargs: dict,  # type: ignore[type-arg]
    needle: str,
) -> None:
    with pytest.raises(ValueError, match=f"^{re.escape(needle)}"):
        sim_config_from_parameters(kwargs)
    # the estimator's configuration, by the same check
    est_kw = {k: v for k, v in kwargs.items() if k in EstimatorNodeConfig.__dataclass_fields__}
    if est_kw:
        with pytest.raises(ValueError, match=f"^{re.escape(needle)}"):
            EstimatorNodeConfig(**est_kw)


def test_estimator_core_gap_reinitializes_and_counts() -> None:
    cfg = SimConfig(
        rate_source="parameter", omega_z=0.5, duration=0.5, initial_state=(1e-6, 0, 0, 3e-4)
    )
    blocks = _drain(SimCore(config=cfg))
    est = EstimatorCore(config=EstimatorNodeConfig(omega_z0=0.5))
    rows = [np.column_stack((b.t, b.state, b.force)) for b in blocks]
    rates = []
    for i, r in enumerate(rows):
        if i == 2:
            continue  # lost
        step = est.feed(r)
        assert (step.gap is not None) == (i == 3)
        rates.append(step.estimates.rate)
    assert est.gaps == 1 and est.missing_samples == len(rows[2])
    all_rates = np.concatenate(rates)
    assert np.all(np.abs(all_rates - 0.5) < 1e-9)
    with pytest.raises(ValueError, match="^rows"):
        est.feed(np.full((3, 7), np.nan))


def test_estimator_core_rejects_bad_times_without_a_trace() -> None:
    # Negative times, times beyond ROS's int32 seconds, and a batch whose times do not step
    # by dt: refused before any counter or the stream position moves, so the next good
    # batch continues the stream (no false gap, the same estimates as without them).
    cfg = SimConfig(
        rate_source="parameter", omega_z=0.5, duration=0.5, initial_state=(1e-6, 0, 0, 3e-4)
    )
    rows = [np.column_stack((b.t, b.state, b.force)) for b in _drain(SimCore(config=cfg))]
    clean = EstimatorCore(config=EstimatorNodeConfig(omega_z0=0.5))
    want = [clean.feed(r).estimates.rate for r in rows]
    est = EstimatorCore(config=EstimatorNodeConfig(omega_z0=0.5))
    got = []
    for i, r in enumerate(rows):
        if i == 2:
            before = est.counters()
            shifted = r.copy()
            shifted[:, 0] -= 10.0  # negative times
            huge = r.copy()
            huge[:, 0] += 3e9  # beyond 2^31 s
            shuffled = r[[1, 0, *range(2, len(r))]]  # out of order
            off_grid = r.copy()
            off_grid[:, 0] += 0.3 * cfg.dt  # between the samples: it was taken as a gap
            for bad, needle in (
                (shifted, r"\[0,"),
                (huge, r"\[0,"),
                (shuffled, "step by dt"),
                (off_grid, "lie on the sample grid"),
            ):
                with pytest.raises(ValueError, match=f"^rows: times .*{needle}"):
                    est.feed(bad)
                assert est.counters() == before
            # absurd state values (the estimators' NaN by overflow), refused alike
            loud = r.copy()
            loud[:, 1:5] *= 1e40
            with pytest.raises(ValueError, match=r"^rows: \|values\| must be <= 1e\+30"):
                est.feed(loud)
            assert est.counters() == before
        step = est.feed(r)
        assert step.gap is None
        got.append(step.estimates.rate)
    assert est.gaps == 0 and est.batches == len(rows)
    for a, b in zip(got, want, strict=True):
        assert np.array_equal(a, b)


def test_a_wild_last_estimate_does_not_wedge_the_estimator() -> None:
    # A restart (after a lost batch, or any parameter change) carried the last rate into
    # omega_z0; an estimate beyond ω_min (noisy eq. (22) data reaches it) made every later
    # batch "rejected" for good, and the rejected batch had moved the counters.
    cfg = SimConfig(
        rate_source="parameter", omega_z=0.5, duration=0.5, initial_state=(1e-6, 0, 0, 3e-4)
    )
    rows = [np.column_stack((b.t, b.state, b.force)) for b in _drain(SimCore(config=cfg))]
    node_cfg = EstimatorNodeConfig(omega_z0=0.5)
    omega_min = node_cfg.sim_view().params.omega_min
    for lose_one in (True, False):
        est = EstimatorCore(config=node_cfg)
        est.feed(rows[0])
        est._last_rate = 2.0 * omega_min  # what a wild estimate leaves behind
        if lose_one:
            before = est.counters()
            step = est.feed(rows[2])  # a gap: restart
            assert step.gap is not None
            assert est.counters()["batches"] == before["batches"] + 1
        else:
            est.reconfigure(node_cfg)  # any accepted parameter update restarts too
            step = est.feed(rows[1])
        # the configured omega_z0 stands in for the carried rate: estimates again
        assert step.estimates.rate.size > 0
        assert np.all(np.abs(step.estimates.rate - 0.5) < 1e-6)


def test_an_angle_that_is_not_finite_does_not_wedge_the_estimator_either() -> None:
    # The forced angle integrates every output, so one dead interval leaves it NaN; a
    # restart from it (phi0 not finite) was refused, and so was every batch after.
    cfg = SimConfig(
        rate_source="parameter", omega_z=0.5, duration=0.5, initial_state=(1e-6, 0, 0, 3e-4)
    )
    rows = [np.column_stack((b.t, b.state, b.force)) for b in _drain(SimCore(config=cfg))]
    est = EstimatorCore(config=EstimatorNodeConfig(omega_z0=0.5))
    est.feed(rows[0])
    est._last_angle = math.nan
    step = est.feed(rows[2])  # a gap: restart
    assert step.gap is not None and step.estimates.rate.size > 0
    assert np.all(np.isfinite(step.estimates.angle))


def test_a_stream_whose_dt_differs_by_rounding_is_not_refused_as_off_grid() -> None:
    # The off-grid check against k·dt refused every batch after 11 s of a run whose
    # estimator had omega_n written to 10 digits; it is relative to the last sample now.
    cfg = SimConfig(
        rate_source="parameter",
        omega_z=0.5,
        duration=20.0,
        initial_state=(1e-6, 0, 0, 3e-4),
        batch_samples=3200,
    )
    rows = [np.column_stack((b.t, b.state, b.force)) for b in _drain(SimCore(config=cfg))]
    est = EstimatorCore(config=EstimatorNodeConfig(omega_z0=0.5, omega_n=628.31853))
    for r in rows:
        est.feed(r)
    assert est.batches == len(rows) and est.gaps == 0


def test_flow_control_waits_for_readers_then_paces_and_leads() -> None:
    # before the first block: the readers; after it: pace and lead, each 0 = no limit
    f = FlowControl(wait_for_subscribers=1, wait_for_monitors=2, max_real_time_factor=10.0,
                    max_lead=0.5)  # fmt: skip
    kw = {"sim_t": 0.0, "wall_elapsed": None, "consumer_t": None}
    assert not f.may_publish(**kw, batch_readers=0, monitor_readers=5)
    assert not f.may_publish(**kw, batch_readers=1, monitor_readers=1)
    assert f.may_publish(**kw, batch_readers=1, monitor_readers=2)
    g = FlowControl(wait_for_state_subscribers=1)
    assert not g.may_publish(**kw, batch_readers=0, monitor_readers=0)
    assert g.may_publish(**kw, batch_readers=0, monitor_readers=0, state_readers=1)
    run = {"batch_readers": 0, "monitor_readers": 0}  # readers no longer matter
    # 10x real time: 3 s of simulation after 0.3 s of wall time, not after 0.29 s
    assert f.may_publish(sim_t=3.0, wall_elapsed=0.3, consumer_t=2.6, **run)
    assert not f.may_publish(sim_t=3.0, wall_elapsed=0.29, consumer_t=2.6, **run)
    # at most 0.5 s ahead of the consumer (none reported yet: taken as 0)
    assert not f.may_publish(sim_t=3.0, wall_elapsed=1.0, consumer_t=2.4, **run)
    assert not f.may_publish(sim_t=0.6, wall_elapsed=1.0, consumer_t=None, **run)
    assert f.may_publish(sim_t=0.5, wall_elapsed=1.0, consumer_t=None, **run)
    free = FlowControl()
    assert free.may_publish(sim_t=1e6, wall_elapsed=1e-3, consumer_t=None, **run)
    assert heartbeat_due(last_sent=10.0, now=10.0 + CLOCK_HEARTBEAT_S)
    assert not heartbeat_due(last_sent=10.0, now=10.0 + 0.9 * CLOCK_HEARTBEAT_S)
    for field, bad in (("wait_for_subscribers", -1), ("max_lead", math.inf),
                       ("max_real_time_factor", -1.0), ("wait_for_monitors", -2)):  # fmt: skip
        with pytest.raises(ValueError, match=f"^{field}:"):
            FlowControl(**{field: bad})


def test_stream_bench_runs_both_configurations() -> None:
    out = stream_bench(n_samples=2000, repeats=1, batch_samples=500)
    assert out["stream_noise_free_samples_per_cpu_s"] > 0
    assert out["stream_all_noise_samples_per_cpu_s"] > 0
    assert out["ratio_stream"] == pytest.approx(
        out["stream_all_noise_samples_per_cpu_s"] / out["stream_noise_free_samples_per_cpu_s"]
    )
    assert out["stream_batch_samples"] == 500.0
    with pytest.raises(ValueError, match="^n_samples:"):
        stream_bench(n_samples=0)


def test_sim_noise_parameters_invert_simconfig_noise() -> None:
    # The stream bench's sources are the one-call bench's: SimConfig reads them back equal.
    sources = bench_sources(omega_n=2.0 * math.pi * 10e3)
    cfg = SimConfig(mode="forced", eps=1.0, **_sim_noise_parameters(sources))
    assert cfg.noise == sources
    with pytest.raises(ValueError, match="^pickoff:"):
        _sim_noise_parameters(replace(sources, pickoff=PickoffNoise(y_position_density=1.0)))
    with pytest.raises(ValueError, match="^temperature_ramp:"):
        _sim_noise_parameters(replace(sources, temperature_ramp=1.0))
