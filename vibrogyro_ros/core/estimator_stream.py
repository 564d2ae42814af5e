"""estimator_node's stream, free of rclpy: batches in, estimates and identification out.

:class:`EstimatorCore` checks each batch of ``mass_state_batch`` rows (layout, finiteness,
the sample grid), detects gaps, restarts the estimator after one from its last estimates,
and in ``identify`` mode measures the state at each test's end
(:meth:`~vibrogyro_ros.core.config.SimConfig.schedule`) and solves for the stiffness.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from vibrogyro_ros.contract import CLOSED_LOOP_MODES
from vibrogyro_ros.core.arrays import FloatArray
from vibrogyro_ros.core.config import EstimatorNodeConfig
from vibrogyro_ros.core.estimators import (
    NOT_PROVIDED,
    ClosedLoopEstimator,
    Estimates,
    Flag,
    ForcedEstimatorConfig,
    ForcedOscillationEstimator,
    FreeOscillationEstimator,
)
from vibrogyro_ros.core.identification import (
    CandidateSet,
    PaperResult,
    candidates_from_state,
    common_triple,
    explain_unsettled,
)
from vibrogyro_ros.core.params import check_bounded, check_time_steps

#: Latest sample time a stream may carry (s): ROS time stamps hold int32 seconds.
MAX_TIME = float(2**31 - 1)


@dataclass(frozen=True)
class Gap:
    """A discontinuity of the batch stream: what was expected and what came."""

    expected_t: float
    got_t: float
    missing_samples: int

    def describe(self) -> str:
        """One-line explanation for the log."""
        if self.missing_samples > 0:
            return (
                f"gap in mass_state_batch: expected t={self.expected_t!r}, got t={self.got_t!r} "
                f"({self.missing_samples} samples missing); estimator re-initialized"
            )
        return (
            f"mass_state_batch went back in time (expected t={self.expected_t!r}, got "
            f"t={self.got_t!r}); estimator re-initialized"
        )


@dataclass(frozen=True)
class IdentifyOutput:
    """Identification results released by one batch: candidates of tests, maybe the solution."""

    tests: tuple[CandidateSet, ...]
    result: PaperResult | None


@dataclass(frozen=True)
class EstimatorStep:
    """What one batch produced."""

    estimates: Estimates
    gap: Gap | None
    identify: IdentifyOutput | None


@dataclass(kw_only=True)
class EstimatorCore:
    """estimator_node's stream: batches in, estimates / identification out, gaps detected.

    A gap (first time of a batch not equal to the previous last time + dt) re-initializes the
    estimator from the batch that follows it, starting from the last estimated rate and angle
    (the best knowledge left; the estimates are flagged in the log, never silently wrong).
    A stream that starts later than t = 0 counts as a gap too (``h0`` needs Ωz(0)).
    """

    config: EstimatorNodeConfig
    samples: int = 0
    batches: int = 0
    gaps: int = 0
    missing_samples: int = 0
    _est: FreeOscillationEstimator | ForcedOscillationEstimator | None = None
    _last_t: float | None = None
    _last_rate: float = 0.0
    _last_angle: float = 0.0
    _tests_done: int = 0
    _pending_restart: bool = False
    _measured: list[CandidateSet] = field(default_factory=list)
    _loop: ClosedLoopEstimator | None = None  # closed-loop modes: from loop_state rows
    #: Outputs whose rate (angle) the estimator could not provide (REP 145's −1), and why.
    rate_not_provided: int = 0
    angle_not_provided: int = 0
    unsettled: int = 0
    decayed: int = 0
    _last_flags: int = 0

    @property
    def last_t(self) -> float:
        """Time of the last sample received (0 before any)."""
        return 0.0 if self._last_t is None else self._last_t

    def counters(self) -> dict[str, float | int | str]:
        """Stream counters for ``estimator_status``."""
        return {
            "samples": self.samples,
            "batches": self.batches,
            "gaps": self.gaps,
            "missing_samples": self.missing_samples,
            "last_t": self.last_t,
            "rate_not_provided": self.rate_not_provided,
            "angle_not_provided": self.angle_not_provided,
            "unsettled": self.unsettled,
            "decayed": self.decayed,
        }

    def health(self) -> tuple[int, str]:
        """``(level, message)`` of ``estimator_status``: 0 OK, 1 WARN (diagnostic_msgs levels).

        WARN while the last output could not be provided, naming why and what helps: the
        forced mode not yet settled (until its settling time), or a free-mode amplitude
        decayed below what eq. (22) can use (the resonator must be re-excited).
        """
        mode = self.config.mode
        if self._last_flags & Flag.DECAYED:
            return 1, (
                f"{mode}: amplitude decayed: eq. (22)'s rate sigma exceeds max_rate_sigma; "
                f"rate and angle not provided ({self.decayed} outputs); re-excite the resonator"
            )
        if self._last_flags & Flag.UNSETTLED:
            t_s = self.config.sim_config.settling_time
            return 1, (
                f"{mode}: not settled: rate and angle not provided until t = {t_s:.6g} s "
                f"({self.unsettled} outputs so far)"
            )
        return 0, mode

    def reconfigure(self, config: EstimatorNodeConfig) -> None:
        """Use a new configuration from the next batch on (restarting from the last estimates)."""
        if config.mode != self.config.mode or config.dt != self.config.dt:
            raise ValueError("mode: mode and time grid cannot change while running")
        self.config = config
        if self._loop is not None:  # (only lock_tolerance may change: the rest is read-only)
            self._loop.config = config.closed_loop_config()
        if self._est is not None:
            self._est = None
            # continue from the last estimates, as after a gap but without one
            self._pending_restart = True

    def _restarted(self, t0: float) -> FreeOscillationEstimator | ForcedOscillationEstimator:
        """The estimator that takes over at ``t0``: at the start, after a gap or a change.

        After a gap the rate and angle carry on from the last estimates (extrapolated). A
        carried rate the resonator cannot have (at or beyond its lowest natural frequency:
        a wild estimate of noisy data) is no knowledge; the configured ``omega_z0`` takes
        its place, and an angle that is not finite restarts from 0, so that one bad
        estimate cannot refuse every later batch.
        """
        if self._last_t is None:
            w0 = self.config.omega_z0
        else:
            w0 = self._last_rate
            if not abs(w0) < self.config.sim_config.params.omega_min:
                w0 = self.config.omega_z0
        elapsed = 0.0 if self._last_t is None else t0 - self._last_t
        ph0 = self._last_angle + w0 * elapsed
        if not math.isfinite(ph0):
            # (the forced angle integrates every output: one dead interval makes it NaN)
            ph0 = 0.0
        cfg = self.config.estimator_config(omega_z0=w0, phi0=ph0, t0=t0)
        if isinstance(cfg, ForcedEstimatorConfig):
            return ForcedOscillationEstimator(cfg)
        return FreeOscillationEstimator(cfg)

    def _check_gap(self, t0: float, tol: float) -> Gap | None:
        """The gap before a batch starting at ``t0``, if any (ValueError if off the grid).

        A batch must start a whole number of steps after the last sample received (within
        ``tol``, the batch's own step tolerance): one shifted off that grid is refused, not
        taken as a gap (the estimator would restart between the samples). Relative to the
        last sample, not to k·dt: a dt a few ulp off the simulator's drifts off k·dt over a
        long run.
        """
        dt = self.config.dt
        if self._last_t is not None:
            span = t0 - self._last_t
            if not abs(span - round(span / dt) * dt) <= tol:
                raise ValueError(
                    f"rows: times must lie on the sample grid, a whole number of dt = {dt!r} s "
                    f"after the last sample; got {t0!r} s"
                )
        expected = 0.0 if self._last_t is None else self._last_t + dt
        if abs(t0 - expected) <= 1e-6 * dt + 1e-12 * abs(expected):
            return None
        return Gap(expected_t=expected, got_t=t0, missing_samples=round((t0 - expected) / dt))

    def feed(self, rows: FloatArray) -> EstimatorStep:
        """Process one batch of rows ``t, x, y, vx, vy, fx, fy`` (shape ``(N, 7)``)."""
        if rows.ndim != 2 or rows.shape[1] != 7:
            raise ValueError(f"rows: expected shape (N, 7), got {rows.shape}")
        if rows.shape[0] == 0:
            return EstimatorStep(Estimates.empty(), None, None)
        if not np.all(np.isfinite(rows[:, 0])):
            raise ValueError("rows: batch contains NaN or inf")
        # the estimators' own input bounds, before anything changes (as the times)
        check_bounded("rows", rows[:, 1:])
        t = rows[:, 0]
        # before anything changes: a rejected batch leaves no trace
        gap = self._check_gap(float(t[0]), self._check_times(t))
        restart = None
        closed = self.config.mode in CLOSED_LOOP_MODES
        if (
            self.config.mode != "identify"
            and not closed
            and (self._est is None or gap is not None or self._pending_restart)
        ):
            restart = self._restarted(float(t[0]))  # built first: it may refuse the batch
        if gap is not None:
            self.gaps += 1
            self.missing_samples += max(gap.missing_samples, 0)
        self.batches += 1
        self.samples += rows.shape[0]
        if self.config.mode == "identify":
            out = self._identify(rows, restart=gap is not None)
            self._last_t = float(t[-1])
            return EstimatorStep(Estimates.empty(), gap, out)
        if closed:
            # the batches are counted and checked; the estimates come from feed_loop
            self._last_t = float(t[-1])
            return EstimatorStep(Estimates.empty(), gap, None)
        if restart is not None:
            self._pending_restart = False
            self._est = restart
        assert self._est is not None
        self._last_t = float(t[-1])
        est = self._est.update(t, rows[:, 1:5], rows[:, 5:7])
        self._count(est)
        if len(est):
            ok = np.isfinite(est.rate)
            if np.any(ok):
                self._last_rate = float(est.rate[np.flatnonzero(ok)[-1]])
            ok = np.isfinite(est.angle)  # (a NaN angle is no knowledge either)
            if np.any(ok):
                self._last_angle = float(est.angle[np.flatnonzero(ok)[-1]])
        return EstimatorStep(est, gap, None)

    def feed_loop(self, rows: FloatArray) -> EstimatorStep:
        """Closed-loop modes: the estimates of ``loop_state`` rows (in update order).

        ValueError for a mode without a controller, or rows that go back in time.
        """
        if self.config.mode not in CLOSED_LOOP_MODES:
            raise ValueError(f"loop_state: mode {self.config.mode} has no controller")
        if self._loop is None:
            self._loop = ClosedLoopEstimator(self.config.closed_loop_config())
        t = rows[:, 0]
        if rows.shape[0] and not (
            np.all(np.diff(t) > 0.0) and (self._loop.updates == 0 or t[0] > self._loop.last_t)
        ):
            raise ValueError("loop_state: update times must increase")
        return EstimatorStep(self._loop.update(rows), None, None)

    def loop_status(self) -> tuple[bool, str, dict[str, float | int | str]] | None:
        """Closed-loop modes: ``(locked, message, values)`` of the loop (None before a row)."""
        return None if self._loop is None else self._loop.status()

    def _count(self, est: Estimates) -> None:
        """Count the outputs not provided, and why (for :meth:`health`)."""
        if not len(est):
            return
        self.rate_not_provided += int(np.count_nonzero(est.rate_var == NOT_PROVIDED))
        self.angle_not_provided += int(np.count_nonzero(est.angle_var == NOT_PROVIDED))
        self.unsettled += int(np.count_nonzero(est.flags & Flag.UNSETTLED))
        self.decayed += int(np.count_nonzero(est.flags & Flag.DECAYED))
        self._last_flags = int(est.flags[-1])

    def _check_times(self, t: FloatArray) -> float:
        """The batch's times: within [0, MAX_TIME], stepping by dt in order; their tolerance."""
        if float(t[0]) < 0.0 or float(t[-1]) > MAX_TIME:
            raise ValueError(
                f"rows: times must lie in [0, {MAX_TIME:.0f}] s, got {float(t[0])!r} .. "
                f"{float(t[-1])!r}"
            )
        # the estimators' own grid check, so what passes here passes there
        return check_time_steps("rows", t, self.config.dt)

    def _identify(self, rows: FloatArray, *, restart: bool) -> IdentifyOutput | None:
        cfg = self.config
        sim = cfg.sim_config
        tests = sim.schedule()
        if restart:
            # a lost batch may hold a measurement instant: identification starts over
            self._tests_done = 0
            self._measured.clear()
        k = np.rint(rows[:, 0] / sim.dt).astype(np.int64)
        released: list[CandidateSet] = []
        while self._tests_done < len(tests):
            test = tests[self._tests_done]
            k_end = round(test.t_end(sim.dt) / sim.dt)
            hit = np.flatnonzero(k == k_end)
            if hit.size == 0:
                break
            cand = candidates_from_state(
                state=rows[int(hit[0]), 1:5], omega=test.omega, eps=cfg.eps, f=cfg.drive_amplitude
            )
            self._measured.append(cand)
            released.append(cand)
            self._tests_done += 1
        if not released:
            return None
        result = None
        if self._tests_done == len(tests):
            # a failure of tests too short to have settled says so, and what to set
            result = explain_unsettled(
                common_triple(self._measured),
                eps=cfg.eps,
                omegas=[t.omega for t in tests],
                periods=sim.test_periods,
                option="identify_periods",
            )
        return IdentifyOutput(tests=tuple(released), result=result)
