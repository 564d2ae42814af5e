"""EstimatorCore, estimator_node's stream: gaps, refused batches, restarts (no DDS)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from vibrogyro_ros.core.config import EstimatorNodeConfig, SimConfig
from vibrogyro_ros.core.estimator_stream import EstimatorCore
from vibrogyro_ros.core.sim_stream import SimCore


def _batches(cfg: SimConfig) -> list[np.ndarray]:
    """The simulator's blocks as ``mass_state_batch`` rows ``t, x, y, vx, vy, fx, fy``."""
    core = SimCore(config=cfg)
    rows = []
    while (b := core.next_block()) is not None:
        rows.append(np.column_stack((b.t, b.state, b.force)))
    return rows


def test_estimator_core_gap_reinitializes_and_counts() -> None:
    cfg = SimConfig(
        rate_source="parameter", omega_z=0.5, duration=0.5, initial_state=(1e-6, 0, 0, 3e-4)
    )
    est = EstimatorCore(config=EstimatorNodeConfig(omega_z0=0.5))
    rows = _batches(cfg)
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
    rows = _batches(cfg)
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
            off_grid[:, 0] += 0.3 * cfg.dt  # between the samples: not a gap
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
    # A restart (after a lost batch, or any parameter change) carries the last rate into
    # omega_z0; an estimate beyond ω_min (noisy eq. (22) data reaches it) must neither get
    # every later batch rejected nor move the counters of a rejected one.
    cfg = SimConfig(
        rate_source="parameter", omega_z=0.5, duration=0.5, initial_state=(1e-6, 0, 0, 3e-4)
    )
    rows = _batches(cfg)
    node_cfg = EstimatorNodeConfig(omega_z0=0.5)
    omega_min = node_cfg.sim_config.params.omega_min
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
    # restart from it (phi0 not finite) restarts from 0 rather than refuse every batch.
    cfg = SimConfig(
        rate_source="parameter", omega_z=0.5, duration=0.5, initial_state=(1e-6, 0, 0, 3e-4)
    )
    rows = _batches(cfg)
    est = EstimatorCore(config=EstimatorNodeConfig(omega_z0=0.5))
    est.feed(rows[0])
    est._last_angle = math.nan
    step = est.feed(rows[2])  # a gap: restart
    assert step.gap is not None and step.estimates.rate.size > 0
    assert np.all(np.isfinite(step.estimates.angle))


def test_a_stream_whose_dt_differs_by_rounding_is_not_refused_as_off_grid() -> None:
    # The grid check is relative to the last sample, not to k·dt: an estimator with
    # omega_n written to 10 digits drifts off k·dt after about 11 s of this run.
    cfg = SimConfig(
        rate_source="parameter",
        omega_z=0.5,
        duration=20.0,
        initial_state=(1e-6, 0, 0, 3e-4),
        batch_samples=3200,
    )
    rows = _batches(cfg)
    est = EstimatorCore(config=EstimatorNodeConfig(omega_z0=0.5, omega_n=628.31853))
    for r in rows:
        est.feed(r)
    assert est.batches == len(rows) and est.gaps == 0
