"""Errors of the estimates against the truth: the one computation of ``run`` and ``analyze``.

``vibrogyro run`` (:mod:`vibrogyro_ros.runner`) compares what its subscriber received,
``vibrogyro analyze`` (:mod:`vibrogyro_ros.analysis`) what a recording holds; both go
through this module, so one run gives the same figures in both reports:

* :func:`reading` — an Imu's ``(t, Ωz, yaw)``, NaN where REP 145 marks "no estimate";
* :class:`TruthPairer` — each estimate paired with the truth linearly interpolated at its
  stamp (the truth's angle unwrapped), streaming in bounded memory; estimates outside the
  truth's time span and truth samples with a non-finite value are left out and counted;
* :func:`quaternion_yaw` — the angle about z of an Imu's orientation, read alike from a
  message and from a recording;
* :func:`wrap_angle` — angle differences into [−π, π);
* :class:`ErrorStats` — streaming count / mean / RMS / max |·| of an error signal;
* :class:`ErrorTotals` — the rate and angle errors from a start time on: their statistics,
  the estimates without a finite rate or angle left out and counted.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from vibrogyro_ros.core.arrays import BoolArray, FloatArray

#: ``(t s, Ωz rad/s, yaw rad)`` of one Imu, estimate or truth.
Reading = tuple[float, float, float]

_TWO_PI = 2.0 * math.pi
#: REP 145: element 0 of a covariance set to −1 means "this quantity is not provided".
NOT_PROVIDED = -1.0


def reading(
    stamp_ns: int, rate: float, yaw: float, *, rate_cov0: float, yaw_cov0: float
) -> Reading:
    """``(t, Ωz, yaw)`` of an Imu, NaN where REP 145 says "no estimate" (covariance[0] = −1)."""
    return (
        stamp_ns * 1e-9,
        rate if rate_cov0 != NOT_PROVIDED else math.nan,
        yaw if yaw_cov0 != NOT_PROVIDED else math.nan,
    )


def quaternion_yaw(x: float, y: float, z: float, w: float) -> float:
    """Rotation angle about z of a quaternion ``(x, y, z, w)`` (rad, in (−π, π])."""
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def wrap_angle(a: FloatArray) -> FloatArray:
    """Angles (differences) into [−π, π); a non-finite one stays NaN, without a warning."""
    with np.errstate(invalid="ignore"):
        return np.asarray((a + math.pi) % _TWO_PI - math.pi, dtype=np.float64)


class ErrorStats:
    """Streaming count / mean / RMS / max |·| of an error signal (finite values only)."""

    def __init__(self) -> None:
        self.n = 0
        self.s = 0.0
        self.ss = 0.0
        self.mx = 0.0

    def add(self, e: FloatArray) -> None:
        """Take more errors."""
        if e.size:
            self.n += e.size
            top = float(np.max(np.abs(e)))
            if top > self.mx:
                # sums kept relative to the largest |e| seen, so that errors of 1e200 (a
                # damaged recording) neither overflow nor turn the RMS into inf
                self.s *= self.mx / top
                self.ss *= (self.mx / top) ** 2
                self.mx = top
            if self.mx > 0.0:
                u = e / self.mx
                self.s += float(u.sum())
                self.ss += float(np.dot(u, u))

    def as_dict(self) -> dict[str, float | int | None]:
        """``n``, ``rms``, ``max_abs``, ``mean`` (None without a sample)."""
        if self.n == 0:
            return {"n": 0, "rms": None, "max_abs": None, "mean": None}
        return {
            "n": self.n,
            "rms": self.mx * math.sqrt(self.ss / self.n),
            "max_abs": self.mx,
            "mean": self.mx * (self.s / self.n),
        }


@dataclass(frozen=True)
class Pairs:
    """Estimates paired with the truth at their stamps.

    ``rows`` columns: ``t, est_rate, true_rate, est_yaw, true_yaw`` (``true_yaw``
    unwrapped); the errors are estimate − truth, the angle's wrapped into [−π, π).
    """

    rows: FloatArray

    @property
    def t(self) -> FloatArray:
        """Stamps (s)."""
        return self.rows[:, 0]

    @property
    def rate_error(self) -> FloatArray:
        """Estimated − true rate (rad/s)."""
        return self.rows[:, 1] - self.rows[:, 2]

    @property
    def angle_error(self) -> FloatArray:
        """Estimated − true angle, modulo 2π into [−π, π) (rad)."""
        return wrap_angle(self.rows[:, 3] - self.rows[:, 4])


class TruthPairer:
    """Pairs estimates with the truth interpolated at their stamps, in bounded memory.

    Truth samples go in with :meth:`add_truth`, estimates into :attr:`pending`;
    :meth:`drain` pairs the pending estimates the truth already covers (all of them with
    ``final``) and drops the truth no waiting estimate needs.
    """

    BLOCK = 4096  # pending estimates that make a non-final drain worth it

    def __init__(self) -> None:
        self.truth = np.empty((0, 3))  # rows t, rate, yaw unwrapped (sorted by t)
        self._truth_buf: list[Reading] = []
        self._last_yaw: float | None = None
        self._turns = 0.0
        self.pending: list[Reading] = []
        self.unmatched = 0  # estimates outside the truth's time span
        self.nonfinite_truth = 0  # truth samples left out
        self.rate_max_abs = 0.0  # largest |true rate| taken
        self.first_t: float | None = None  # stamp of the first truth sample taken

    def add_truth(self, row: Reading) -> bool:
        """Take one truth sample; False (and not taken) if any of its values is not finite.

        A damaged truth sample is no truth: interpolating through it would turn its
        neighbours' estimates into errors of NaN, counted as missing estimates.
        """
        t, rate, yaw = row
        if not (math.isfinite(t) and math.isfinite(rate) and math.isfinite(yaw)):
            self.nonfinite_truth += 1
            return False
        if self._last_yaw is not None:
            self._turns -= _TWO_PI * round((yaw - self._last_yaw) / _TWO_PI)
        self._last_yaw = yaw
        if self.first_t is None:
            self.first_t = t
        self._truth_buf.append((t, rate, yaw + self._turns))
        self.rate_max_abs = max(self.rate_max_abs, abs(rate))
        return True

    def _truth_array(self) -> FloatArray:
        if self._truth_buf:
            new = np.asarray(self._truth_buf, dtype=np.float64)
            self._truth_buf = []
            tr = np.concatenate([self.truth, new])
            if tr.shape[0] > 1 and np.any(np.diff(tr[:, 0]) < 0):
                tr = tr[np.argsort(tr[:, 0], kind="stable")]
            self.truth = tr
        return self.truth

    def drain(self, *, final: bool) -> Pairs | None:
        """Pair what can be paired (None if nothing)."""
        if not self.pending or (not final and len(self.pending) < self.BLOCK):
            return None
        est = np.asarray(self.pending, dtype=np.float64).reshape(-1, 3)
        tr = self._truth_array()
        if tr.shape[0] == 0:
            if final:
                self.unmatched += est.shape[0]
                self.pending = []
            return None
        last = tr[-1, 0]
        ready = est[:, 0] <= last if not final else np.ones(est.shape[0], dtype=bool)
        use = est[ready]
        rest = est[~ready]
        self.pending = [(r[0], r[1], r[2]) for r in rest.tolist()]
        inside = (use[:, 0] >= tr[0, 0]) & (use[:, 0] <= last)
        self.unmatched += int(np.count_nonzero(~inside))
        use = use[inside]
        # Keep truth from just before the oldest estimate still waiting.
        keep_from = float(rest[:, 0].min()) if rest.shape[0] else last
        i = max(int(np.searchsorted(tr[:, 0], keep_from)) - 1, 0)
        self.truth = tr[i:]
        if use.shape[0] == 0:
            return None
        t = use[:, 0]
        true_rate = np.interp(t, tr[:, 0], tr[:, 1])
        true_yaw = np.interp(t, tr[:, 0], tr[:, 2])
        return Pairs(np.column_stack([t, use[:, 1], true_rate, use[:, 2], true_yaw]))


class ErrorTotals:
    """The rate and angle errors of the pairs from a start time on.

    An estimate without a finite rate (angle) error, REP 145's "no estimate" or a damaged
    value, is left out of the rate (angle) statistics and counted in
    :attr:`no_rate_estimate` (:attr:`no_angle_estimate`); one stamped before the start time
    in :attr:`before_settle`. :attr:`true_rate` holds the
    true rate at the counted stamps.
    """

    def __init__(self) -> None:
        self.rate = ErrorStats()
        self.angle = ErrorStats()
        self.true_rate = ErrorStats()
        self.no_rate_estimate = 0
        self.no_angle_estimate = 0
        self.before_settle = 0  # estimates stamped before the start time, left out

    def add(self, pairs: Pairs, *, from_t: float) -> BoolArray:
        """Count the pairs stamped at or after ``from_t`` (s); returns that mask."""
        after = pairs.t >= from_t
        rate_err, angle_err = pairs.rate_error, pairs.angle_error
        re = rate_err[after & np.isfinite(rate_err)]
        ae = angle_err[after & np.isfinite(angle_err)]
        settled = int(np.count_nonzero(after))
        self.before_settle += int(after.size) - settled
        self.no_rate_estimate += settled - re.size
        self.no_angle_estimate += settled - ae.size
        self.rate.add(re)
        self.angle.add(ae)
        true_rate = pairs.rows[:, 2]
        self.true_rate.add(true_rate[after & np.isfinite(true_rate)])
        return np.asarray(after, dtype=np.bool_)

    @property
    def paired(self) -> int:
        """Estimates counted with a finite rate error."""
        return self.rate.n


@dataclass(frozen=True)
class Comparison:
    """:func:`compare`'s result: the totals, the window's start and the pairing's counts."""

    totals: ErrorTotals
    from_t: float
    unmatched: int
    nonfinite_truth: int
    truth_rate_max_abs: float


def compare(estimates: Iterable[Reading], truth: Iterable[Reading], *, settle: float) -> Comparison:
    """Errors of all ``estimates`` against all ``truth`` samples (arrival order).

    The statistics count the estimates stamped ``settle`` s or more after the first finite
    truth sample, the window ``vibrogyro analyze`` uses for a recording of the same run.
    """
    pairer = TruthPairer()
    for row in truth:
        pairer.add_truth(row)
    pairer.pending = list(estimates)
    totals = ErrorTotals()
    from_t = (pairer.first_t if pairer.first_t is not None else 0.0) + settle
    pairs = pairer.drain(final=True)
    if pairs is not None:
        totals.add(pairs, from_t=from_t)
    return Comparison(
        totals=totals,
        from_t=from_t,
        unmatched=pairer.unmatched,
        nonfinite_truth=pairer.nonfinite_truth,
        truth_rate_max_abs=pairer.rate_max_abs,
    )
