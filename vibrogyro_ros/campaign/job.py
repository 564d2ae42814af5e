"""One campaign run as a pure-core job, in chunks whose state carries over.

The job is what the nodes do, without DDS: :class:`~vibrogyro_ros.core.sim_stream.SimCore`
integrates block after block (fed the profile's knots as profile_node publishes them, their
times as their stamps carry them), each block goes as rows ``t, x, y, vx, vy, fx, fy`` into
:class:`~vibrogyro_ros.core.estimator_stream.EstimatorCore`, and the estimates published
as Imu (both rate and angle finite) are paired with the truth at the decimated samples
sim_node publishes on ``imu_truth`` by :mod:`vibrogyro_ros.core.error_stats`, the
computation of ``vibrogyro run`` and ``vibrogyro analyze``. The rate errors after the
settling time feed the Allan deviation and its IEEE 952 terms (:mod:`vibrogyro_ros.core.allan`),
kept in bounded memory as ``analyze`` keeps them.

:func:`start` builds a :class:`RunState`, :func:`advance` runs it up to a sample count (one
Dask task each), :func:`finish` turns it into the row. A state pickles: the propagator's
state, the random streams and the running sums travel from task to task, so a run split
into chunks gives the row of the same run in one piece (tested).
"""

from __future__ import annotations

import copy
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from vibrogyro_ros.analysis import BoundedSeries
from vibrogyro_ros.campaign.plan import InvalidRun, RunSetup
from vibrogyro_ros.core import limits as lim
from vibrogyro_ros.core.allan import noise_terms, overlapping_adev
from vibrogyro_ros.core.arrays import FloatArray
from vibrogyro_ros.core.error_stats import ErrorTotals, Pairs, TruthPairer
from vibrogyro_ros.core.estimator_stream import EstimatorCore, EstimatorStep
from vibrogyro_ros.core.identification import PaperResult
from vibrogyro_ros.core.profile import KnotStream
from vibrogyro_ros.core.sim_stream import SimBlock, SimCore, output_indices

#: Rate-error samples kept for the Allan deviation (``vibrogyro analyze``'s default cap).
ALLAN_POINTS = 1 << 18
#: The row's columns that differ between two computations of the same run: its wall and
#: CPU seconds (a CPU time well below the wall time: the run shared its core).
TIMING_COLUMNS = ("compute_time", "cpu_time")


class JobError(RuntimeError):
    """The core refused to go on (its reason); the row records it."""


def stamp_time(t: FloatArray) -> FloatArray:
    """Times as a ROS stamp carries them: rounded to ns, read back as ``sec + 1e-9 nsec``."""
    ns = np.rint(np.asarray(t, dtype=np.float64) * 1e9).astype(np.int64)
    return np.asarray((ns // 10**9).astype(np.float64) + 1e-9 * (ns % 10**9), dtype=np.float64)


def reading_time(t: FloatArray) -> FloatArray:
    """An Imu's time as the error statistics read it: its stamp in ns times 1e-9."""
    return np.asarray(np.rint(np.asarray(t, dtype=np.float64) * 1e9) * 1e-9, dtype=np.float64)


def imu_yaw(angle: FloatArray) -> FloatArray:
    """The angle about z read back from its Imu quaternion ``(0, 0, sin a/2, cos a/2)``."""
    z, w = np.sin(0.5 * angle), np.cos(0.5 * angle)
    return np.asarray(np.arctan2(2.0 * w * z, 1.0 - 2.0 * z * z), dtype=np.float64)


@dataclass
class RunState:
    """A run in progress: the cores and the running figures (picklable)."""

    setup: RunSetup
    sim: SimCore
    est: EstimatorCore
    knots: KnotStream | None
    pairer: TruthPairer = field(default_factory=TruthPairer)
    totals: ErrorTotals = field(default_factory=ErrorTotals)
    allan_input: BoundedSeries = field(default_factory=lambda: BoundedSeries(2, ALLAN_POINTS))
    imu: int = 0
    truth: int = 0
    identification: PaperResult | None = None
    compute_time: float = 0.0
    cpu_time: float = 0.0
    chunks_done: int = 0
    error: str | None = None


def start(setup: RunSetup) -> RunState:
    """A fresh run state (nothing integrated yet)."""
    knots = (
        KnotStream(profile=setup.profile, spacing=setup.knot_spacing)
        if setup.profile is not None
        else None
    )
    return RunState(
        setup=setup,
        sim=SimCore(config=setup.sim),
        est=EstimatorCore(config=setup.estimator),
        knots=knots,
    )


def _push_knots(st: RunState) -> None:
    """Give the sim the knots that cover its next block, as profile_node would have."""
    if st.knots is None:
        return
    cfg = st.setup.sim
    horizon = (st.sim.samples + cfg.batch_samples) * cfg.dt
    times, values = st.knots.advance(horizon)
    for t, v in zip(stamp_time(times).tolist(), values.tolist(), strict=True):
        reason = st.sim.push_knot(t, v)
        if reason is not None:
            raise JobError(f"angular_rate_profile sample rejected: {reason}")


def _consume(st: RunState, pairs: Pairs | None) -> None:
    if pairs is None:
        return
    assert st.pairer.first_t is not None
    after = st.totals.add(pairs, from_t=st.pairer.first_t + st.setup.settle)
    err = pairs.rate_error
    ok = after & np.isfinite(err)
    st.allan_input.extend(np.column_stack([pairs.t[ok], err[ok]]))


def _take(st: RunState, blk: SimBlock, step: EstimatorStep) -> None:
    """The block's truth and the step's Imu estimates into the pairing (run's rules)."""
    k0 = st.sim.samples - blk.t.size
    idx = output_indices(k0=k0, n=blk.t.size, decimation=st.setup.decimation)
    tt = reading_time(blk.t[idx])
    wz = blk.omega[idx, 2]
    yaw = imu_yaw(blk.phi[idx])
    for row in zip(tt.tolist(), wz.tolist(), yaw.tolist(), strict=True):
        st.pairer.add_truth(row)
    st.truth += idx.size
    est = step.estimates
    if len(est):
        # an estimate is published (an Imu) only when its rate and angle are finite
        pub = np.isfinite(est.rate) & np.isfinite(est.angle)
        rows = zip(
            reading_time(est.t[pub]).tolist(),
            est.rate[pub].tolist(),
            imu_yaw(est.angle[pub]).tolist(),
            strict=True,
        )
        st.pairer.pending.extend(rows)
        st.imu += int(np.count_nonzero(pub))
        if len(st.pairer.pending) >= st.pairer.BLOCK:
            _consume(st, st.pairer.drain(final=False))
    if step.identify is not None and step.identify.result is not None:
        st.identification = step.identify.result


#: What :func:`advance` may show each block and its estimator step to (an MCAP writer).
Observer = Callable[[SimBlock, EstimatorStep, RunState], None]


def advance(st: RunState, until: int, observe: Observer | None = None) -> RunState:
    """Integrate and estimate until ``until`` samples are simulated (or the run's end)."""
    t0, c0 = time.perf_counter(), time.process_time()
    try:
        while st.error is None and not st.sim.done and st.sim.samples < until:
            _push_knots(st)
            blk = st.sim.next_block()
            if blk is None:
                raise JobError(f"simulation stalled at t={st.sim.t!r}")
            rows = np.column_stack((blk.t, blk.state, blk.force))
            step = st.est.feed(rows)
            if blk.loop is not None:  # closed loop: the estimates come from the loop states
                step = st.est.feed_loop(blk.loop)
            _take(st, blk, step)
            if observe is not None:
                observe(blk, step, st)
    except (ValueError, JobError) as exc:
        st.error = str(exc)
    st.compute_time += time.perf_counter() - t0
    st.cpu_time += time.process_time() - c0
    st.chunks_done += 1
    return st


def run_chunk(st: RunState | RunSetup, k: int) -> RunState:
    """Chunk ``k`` of a run (a Dask task): chunk 0 takes the setup, the others the state.

    The input state is copied, never changed: a worker may still hold it as the previous
    chunk's result, which a retried task must find as it was.
    """
    state = start(st) if isinstance(st, RunSetup) else copy.deepcopy(st)
    return advance(state, (k + 1) * state.setup.chunk_samples)


def finish_task(st: RunState) -> dict[str, Any]:
    """:func:`finish` as a Dask task: on a copy of the state (see :func:`run_chunk`)."""
    return finish(copy.deepcopy(st))


def _base_row(setup: RunSetup | InvalidRun) -> dict[str, Any]:
    row: dict[str, Any] = {
        "run": setup.index,
        "device": setup.device,
        "grid_point": setup.point,
        "noise_seed": setup.noise_seed,
    }
    row.update({f"p_{k}": v for k, v in setup.values})
    return row


def invalid_row(bad: InvalidRun) -> dict[str, Any]:
    """The row of a run whose parameters were refused."""
    return {**_base_row(bad), "status": "invalid", "error": bad.error}


def _term(row: dict[str, Any], name: str, term: Any) -> None:
    for key in ("value", "lo", "hi", "tau_min"):
        row[f"{name}{'' if key == 'value' else '_' + key}"] = (
            None if term is None else float(getattr(term, key))
        )


def _allan(st: RunState, row: dict[str, Any], mean_rate: float | None) -> None:
    """The Allan curve's terms, and the device's limits beside them (forced mode)."""
    a = st.allan_input.array()
    res = None
    if a.shape[0] >= 16:
        dt = np.diff(a[:, 0])
        tau0 = float(np.median(dt))
        if tau0 > 0:
            res = overlapping_adev(a[:, 1], tau0=tau0)
    terms = noise_terms(res) if res is not None else None
    for name in ("arw", "bias_instability", "rrw"):
        _term(row, name, None if terms is None else getattr(terms, name))
    row["allan_tau"] = None if res is None or not st.setup.allan_curve else res.tau.tolist()
    row["allan_adev"] = None if res is None or not st.setup.allan_curve else res.adev.tolist()
    row["allan_lo"] = None if res is None or not st.setup.allan_curve else res.lo.tolist()
    row["allan_hi"] = None if res is None or not st.setup.allan_curve else res.hi.tolist()
    sim = st.setup.sim
    limits = None
    exp = sim.forced_experiment(rate=mean_rate) if mean_rate is not None else None
    if exp is not None:
        limits = exp.limits(sim.noise)
    for key in ("thermal_arw", "crb_arw", "total_arw"):
        row[f"limit_{key}"] = None if limits is None else float(limits[key])
    row["arw_ratio"] = None
    if res is not None and limits is not None and exp is not None and limits["total_arw"] > 0:
        cmp = lim.compare_with_limits(
            res, arw=None if terms is None else terms.arw, limits=limits, eps=exp.eps
        )
        row["arw_ratio"] = cmp.arw_ratio


def _identification(st: RunState, row: dict[str, Any]) -> None:
    res = st.identification
    true = st.setup.sim.true_params
    truth = {
        "h": 0.5 * (true.k_xx - true.k_yy),
        "omega_n_sq": 0.5 * (true.k_xx + true.k_yy),
        "k_xy": true.k_xy,
    }
    row["id_status"] = None if res is None else res.status
    for k, v in truth.items():
        est = None if res is None or res.solution is None else float(getattr(res.solution, k))
        row[f"id_{k}"] = est
        row[f"id_{k}_true"] = float(v)
        row[f"id_{k}_error"] = None if est is None else est - float(v)


def finish(st: RunState) -> dict[str, Any]:
    """The run's row (see ``docs/campaigns.md`` for the columns)."""
    t0, c0 = time.perf_counter(), time.process_time()
    row = _base_row(st.setup)
    if st.error is None and not st.sim.done:
        st.error = f"run ended at t={st.sim.t!r} before its end"
    if st.pairer.first_t is not None:
        _consume(st, st.pairer.drain(final=True))
    tot = st.totals
    rate, angle = tot.rate.as_dict(), tot.angle.as_dict()
    row.update(
        status="ok" if st.error is None else "failed",
        error=st.error,
        samples=st.sim.samples,
        imu=st.imu,
        truth=st.truth,
        matched=tot.paired,
        unmatched=st.pairer.unmatched,
        no_rate_estimate=tot.no_rate_estimate,
        no_angle_estimate=tot.no_angle_estimate,
        settle=st.setup.settle,
        rate_error_rms=rate["rms"],
        rate_error_max=rate["max_abs"],
        rate_error_mean=rate["mean"],
        angle_error_rms=angle["rms"],
        angle_error_max=angle["max_abs"],
        angle_error_mean=angle["mean"],
        rate_true_mean=tot.true_rate.as_dict()["mean"],
    )
    mean_rate = row["rate_true_mean"]
    _allan(st, row, None if mean_rate is None else float(mean_rate))
    if st.setup.sim.mode == "identify":
        _identification(st, row)
    row["chunks"] = st.chunks_done
    row["compute_time"] = st.compute_time + (time.perf_counter() - t0)
    row["cpu_time"] = st.cpu_time + (time.process_time() - c0)
    return row


def run_whole(setup: RunSetup | InvalidRun, observe: Observer | None = None) -> dict[str, Any]:
    """A run chunk after chunk in this process (the MCAP writer's, and the tests' reference)."""
    if isinstance(setup, InvalidRun):
        return invalid_row(setup)
    st = start(setup)
    for k in range(setup.chunks):
        st = advance(st, (k + 1) * setup.chunk_samples, observe)
    return finish(st)
