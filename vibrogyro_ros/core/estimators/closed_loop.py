"""The closed-loop modes' estimator: rate and angle from the controller's loop states.

The controller runs in the device (:mod:`vibrogyro_ros.core.closed_loop_sim`); what the
estimator gets is its ``loop_state`` rows, one per control update at ``t_k`` (the end of
the interval ``[t_k − T, t_k]`` the row measured, ``T`` the control interval):

``ftr``
    the rate is the one the in-phase rebalance force held over the interval carries,
    ``Ωz = −Im(U_x Ȳ)/(2ω|Y|²)`` (the ``rate`` column: Coriolis ``2 Ωz A ω`` per unit mass,
    :mod:`~vibrogyro_ros.core.control.rebalance`), stamped at the interval's middle
    ``t_k − T/2``; the angle is its integral (rectangle rule over each interval, from 0).
``whole_angle``
    the pattern angle θ of (8) of the controlled pattern is measured over each interval's
    samples (its centre ``c_k = t_k − (N − 1) dt / 2``); the case has turned by
    ``φ = θ0 − θ`` (the pattern stays put in inertial space: θ̇ = −Ωz for an ideal
    resonator); the rate is the derivative of that angle, ``(θ_{k−1} − θ_k)/T``, and both
    go out at the middle ``(c_{k−1} + c_k)/2`` of the two centres, where the difference
    is centred (the angle there is the mean of the two).

Covariances are the estimator's own, from the scatter of the loop states: σ² of a series
from its differences over the last :data:`WINDOW` updates (third differences of the FTR
rate :data:`BIAS_WINDOW` updates apart, ``var = 20 σ²``: the loop filters the thermal rate
error, correlated over several updates (ρ1 ≈ 0.87 at the default bandwidth), so lag-1
differences saw 1/16 of it; third differences of the whole-angle θ, ``20 σ²``; a varying
rate adds its higher derivatives, which errs on the large side). The FTR rate adds what the
rebalance force left of the Coriolis force, ``(Ẋ' + (ε/2) X')/A``, bounded by the residual
``r = |X|/|Y|``: ``(ε r/2)² + (Δr/T)²``, the largest over the last :data:`BIAS_WINDOW`
updates, its change counted only beyond 3σ of the residual's own noise (under thermal
noise the residual is the noise the scatter already holds: counted twice, the variance was
16× too large). The FTR angle accumulates the rate error's long-run variance (that of its
sums over BIAS_WINDOW updates, per update) times ``T²`` per update (a random walk of a
correlated error) and the residual's bound times ``T`` (linearly: it is correlated from
update to update). The whole-angle rate has the larger of its own scatter (second
differences, ``4 σ²``: under thermal noise θ is a random walk averaged over each interval,
whose increments, the rates, have ρ1 = 1/4, so ``6 − 8ρ1``) and ``2 σ_θ²/T²`` (white θ); the
angle ``σ_θ²/2`` plus that random walk, ``(3/2) σ_r² T²`` per update from the start (an
increment of the interval averages has variance ``(2/3) D T``), plus a systematic part: the
demodulated θ refers to its interval's samples only to within a sample, ``(Ωz dt)²`` on
the angle and ``(Ω̇z dt)²`` on the rate, and the damping's ``ε dt/2`` on the scale of the
rate and of the angle turned. Where θ's scatter is white noise (the pick-offs read θ with
white noise: no walk), third differences :data:`BIAS_WINDOW` updates apart tell it from
the walk (:func:`_split_theta`): it weighs ``2 w²/T²`` in the rate, not ``5 w²/T²``, and
adds nothing up in the angle. (``vibrogyro bench consistency``, the consumer_mems and
tactical_high_q closed-loop presets: mean e²/σ² 0.88 FTR rate, 1.09 and 0.77 whole-angle
rate and angle; the FTR angle and paper_model's (Q ≈ 1.6) are covered but over-cautious.)
These bounds are measured, not derived: at Q ≈ 314, 100 Hz, the whole-angle errors are a
scale-factor error of −1.1e-4 and a timing offset of 9e-5 s (0.3 dt), which they cover.

A loop that is not locked (a force clamped, the amplitude off its set point by more than
``lock_tolerance`` relative, the residual sense motion or the minor axis beyond it, or the
rate beyond the loop's range) yields estimates with NaN variances, which the Imu carries as
the unmeasured covariance (:func:`vibrogyro_ros.conversions.imu_fields`), and
:meth:`ClosedLoopEstimator.status` says so; an FTR angle integrated through an unlocked
interval keeps that interval's rate uncertainty, ``(rate range · T)²`` for one without a
drive amplitude at its set point.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from vibrogyro_ros.core.closed_loop_sim import COLUMN, LOOP_FIELDS
from vibrogyro_ros.core.estimators.results import Estimates, Flag

#: Updates over which the scatter of a loop state is taken.
WINDOW = 64
#: Updates over which the FTR residual's bound is the largest one.
BIAS_WINDOW = 16


@dataclass(frozen=True, kw_only=True)
class ClosedLoopEstimatorConfig:
    """What the estimator needs of the device's electronics (the sim's control parameters)."""

    mode: str  # "ftr" or "whole_angle"
    dt: float
    samples_per_update: int
    amplitude: float  # set point (m)
    rate_range: float  # the loop's rate range (rad/s)
    eps: float = 0.0  # the model's damping (1/s)
    theta0: float = 0.0
    lock_tolerance: float = 1e-2
    settling_time: float = 0.0

    def __post_init__(self) -> None:
        if self.mode not in ("ftr", "whole_angle"):
            raise ValueError(f"mode: must be ftr or whole_angle, got {self.mode!r}")

    @property
    def interval(self) -> float:
        """The control interval T (s)."""
        return self.samples_per_update * self.dt


class _Scatter:
    """σ² of a series from its differences of ``order`` over the last :data:`WINDOW` values.

    For white scatter ``var(Δⁿ r) = C(2n, n) σ²`` (6 for n = 2, 20 for n = 3); a smooth
    trend of degree below ``n`` drops out.
    """

    def __init__(self, order: int, factor: float | None = None, lag: int = 1) -> None:
        self.lag = lag
        self.values: deque[float] = deque(maxlen=order * lag + 1)
        self.diffs: deque[float] = deque(maxlen=WINDOW)
        self.factor = float(math.comb(2 * order, order)) if factor is None else factor

    def add(self, v: float) -> float:
        """Take a value; σ² so far (NaN until two differences exist)."""
        self.values.append(v)
        if len(self.values) == self.values.maxlen:
            spaced = np.asarray(self.values)[:: self.lag]  # (every lag-th value)
            d = np.diff(spaced, n=spaced.size - 1)
            self.diffs.append(float(d[0]) ** 2)
        if len(self.diffs) < 2:
            return math.nan
        return math.fsum(self.diffs) / (self.factor * len(self.diffs))


def _split_theta(adjacent: float, lagged: float) -> tuple[float, float]:
    """θ's scatter split into white noise w² and a walk's D T, from Δ³ 1 and L updates apart.

    With ``σ² = var(Δ³θ)/20`` at each lag, white θ noise (the pick-offs) gives ``w²`` at
    both, a random walk averaged over the intervals (``D T`` an update: thermal noise)
    ``D T (6L − 10/3)/20``: so ``D T = 20 (σ_L² − σ_1²)/(6(L − 1))`` and
    ``w² = σ_1² − (2/15) D T``. ``w²`` counts where it is most of σ_1² (under a walk alone
    its estimate scatters about 0 by a third of σ_1²); ``(0, inf)`` until known.
    """
    if not (math.isfinite(adjacent) and math.isfinite(lagged)):
        return 0.0, math.inf
    walk = max(0.0, 20.0 * (lagged - adjacent) / (6.0 * (BIAS_WINDOW - 1)))
    white = adjacent - 2.0 / 15.0 * walk
    return (white if white > 0.8 * adjacent else 0.0), walk


class ClosedLoopEstimator:
    """Rate, angle and lock from successive ``loop_state`` rows (see the module)."""

    def __init__(self, config: ClosedLoopEstimatorConfig) -> None:
        self.config = config
        self.updates = 0
        self.unlocked_updates = 0
        self.saturated_updates = 0
        self.locked = False
        self.reason = "no update yet"
        self.amplitude_error = math.nan
        self.last_t = 0.0
        self._angle = 0.0  # FTR: integrated angle at the last update's end
        self._angle_var = 0.0  # FTR: the angle's random-walk variance so far
        self._angle_bias = 0.0  # FTR: the bound of its correlated error so far
        self._prev: tuple[float, float] | None = None  # whole angle: (centre, θ) before
        # the FTR rate: second differences (its trend is linear over a few updates); the
        # whole-angle θ: third (θ follows the integral of a linear rate)
        # (FTR: the loop filters the thermal rate error, correlated over several updates
        # (ρ1 ≈ 0.87 at the default bandwidth): third differences BIAS_WINDOW updates apart,
        # where it is not, and where a smooth rate's cubic term is still small)
        ftr = config.mode == "ftr"
        self._scatter = _Scatter(3, lag=BIAS_WINDOW) if ftr else _Scatter(3)
        # FTR: the long-run variance of the rate error (what its integral, the angle, adds
        # per update): from the sums over BIAS_WINDOW updates, var(sum) / BIAS_WINDOW
        self._sums: deque[float] = deque(maxlen=BIAS_WINDOW)
        self._sum_scatter = _Scatter(3, lag=BIAS_WINDOW)
        # FTR: the residual's own scatter (white: its change is noise below 3 sigma)
        self._res_scatter = _Scatter(2)
        # whole angle: the rate's own scatter (θ may be a random walk, not white: its
        # increments, the rates, are what the thermal noise makes white)
        # increments of a random walk averaged over each interval are correlated, ρ1 = 1/4,
        # so their second differences have E = (6 − 8ρ1) σ² = 4 σ², not 6 σ²
        self._rate_scatter = _Scatter(2, factor=4.0)
        # whole angle: θ's third differences BIAS_WINDOW updates apart, beside the adjacent
        # ones, split its scatter into white θ noise (pick-offs) and random walk (thermal)
        self._lag_scatter = _Scatter(3, lag=BIAS_WINDOW)
        self._early_steps: float | None = 0.0  # walk steps taken before the split was known
        self._angle_walk = 0.0  # whole angle: the random walk of θ's error so far
        self._residual: float | None = None  # FTR: |X|/|Y| of the update before
        self._last_rate: float | None = None  # whole angle: the rate estimated before
        self._biases: deque[float] = deque(maxlen=BIAS_WINDOW)  # FTR: the residual's bounds

    def lock(self, row: np.ndarray) -> tuple[bool, str]:
        """Whether the row's loops are locked, and why not."""
        c = self.config
        tol = c.lock_tolerance
        if row[COLUMN["saturated"]] != 0.0:
            return False, "a loop force is clamped (saturated)"
        err = float(row[COLUMN["amplitude"]]) / c.amplitude - 1.0
        if not abs(err) <= tol:
            return False, f"amplitude off its set point by {err:.3g} (relative)"
        minor = float(row[COLUMN["minor"]])
        if c.mode == "whole_angle":
            minor = minor / float(row[COLUMN["amplitude"]])
        if not abs(minor) <= tol:
            what = "residual sense motion |X|/|Y|" if c.mode == "ftr" else "minor axis q/a"
            return False, f"{what} {abs(minor):.3g} above lock_tolerance"
        rate = float(row[COLUMN["rate"]])
        if not abs(rate) <= c.rate_range:
            return False, f"rate {rate:.6g} rad/s beyond the loop's range {c.rate_range:.6g}"
        return True, "locked"

    def update(self, rows: np.ndarray) -> Estimates:
        """The estimates of the rows (``(K, len(LOOP_FIELDS))``, in update order)."""
        if rows.ndim != 2 or rows.shape[1] != len(LOOP_FIELDS):
            raise ValueError(f"rows: expected shape (K, {len(LOOP_FIELDS)}), got {rows.shape}")
        c = self.config
        T = c.interval
        out_t: list[float] = []
        out_rate: list[float] = []
        out_angle: list[float] = []
        out_rv: list[float] = []
        out_av: list[float] = []
        out_flags: list[int] = []
        for row in rows:
            t = float(row[COLUMN["t"]])
            locked, reason = self.lock(row)
            self.updates += 1
            self.unlocked_updates += not locked
            self.saturated_updates += int(row[COLUMN["saturated"]] != 0.0)
            self.locked, self.reason, self.last_t = locked, reason, t
            self.amplitude_error = float(row[COLUMN["amplitude"]]) / c.amplitude - 1.0
            if c.mode == "ftr":
                rate = float(row[COLUMN["rate"]])
                var = self._scatter.add(rate)
                stamp = t - 0.5 * T
                angle = self._angle + 0.5 * rate * T
                # what the force did not rebalance: (Ẋ' + (ε/2) X')/A (rebalance.py), bounded
                # by the residual's magnitude and its change
                res = float(row[COLUMN["minor"]])
                # (before the first update: no sense motion known, 0)
                prev_res = 0.0 if self._residual is None else self._residual
                self._residual = res
                scatter = var if math.isfinite(var) else 0.0
                # (the largest over the last few updates: where X' passes near 0, |X| has a
                # kink and its own change understates Ẋ')
                # (its change counts where it stands out of the residual's noise: under
                # thermal noise the residual is the noise the rate's scatter already holds)
                rv = self._res_scatter.add(res)
                dr2 = ((res - prev_res) / T) ** 2
                noise = 2.0 * rv / (T * T) if math.isfinite(rv) else 0.0
                dr2 = dr2 - noise if dr2 > 9.0 * noise else 0.0
                self._biases.append(math.sqrt((0.5 * c.eps * res) ** 2 + dr2))
                bias = max(self._biases)
                rate_var = scatter + bias * bias if locked else math.nan
                # The angle integrates every interval's rate error: the scatter adds up as a
                # random walk, the unrebalanced part (correlated from one interval to the
                # next) linearly; an interval without its drive amplitude at the set point
                # may be off by the whole range.
                self._sums.append(rate)
                lr = math.nan
                if len(self._sums) == BIAS_WINDOW:
                    lr = self._sum_scatter.add(math.fsum(self._sums)) / BIAS_WINDOW
                scatter = lr if math.isfinite(lr) else scatter
                if abs(self.amplitude_error) > c.lock_tolerance:
                    scatter, bias = 0.0, c.rate_range
                half = math.nan
                if locked:
                    half = self._angle_var + 0.25 * scatter * T * T
                    half += (self._angle_bias + 0.5 * bias * T) ** 2
                angle_var = half
                self._angle += rate * T
                self._angle_var += scatter * T * T
                self._angle_bias += bias * T
            else:
                theta = float(row[COLUMN["angle"]])
                centre = t - 0.5 * (c.samples_per_update - 1) * c.dt
                var = self._scatter.add(theta)
                prev, self._prev = self._prev, (centre, theta)
                if prev is None:
                    continue
                stamp = 0.5 * (prev[0] + centre)
                rate = (prev[1] - theta) / T
                angle = c.theta0 - 0.5 * (prev[1] + theta)
                # the systematic part (see the module): within a sample of its stamp, and the
                # damping's ε dt/2 on the rate's scale
                dt = c.dt
                accel = 0.0 if self._last_rate is None else (rate - self._last_rate) / T
                self._last_rate = rate
                scatter = var if math.isfinite(var) else 0.0
                sys_rate = (accel * dt) ** 2 + (0.5 * c.eps * dt * rate) ** 2
                rv = self._rate_scatter.add(rate)
                rv = rv if math.isfinite(rv) else 0.0
                # white θ noise w² (the pick-offs) weighs 5 w²/T² in rv, 2 w²/T² in the rate
                white, walk = _split_theta(scatter, self._lag_scatter.add(theta))
                rate_scatter = max(rv - 3.0 * white / (T * T), 2.0 * scatter / (T * T))
                rate_var = rate_scatter + sys_rate if locked else math.nan
                sys_angle = (rate * dt) ** 2 + (0.5 * c.eps * dt * angle) ** 2
                # θ's thermal error is a random walk from the start (the pattern wanders with
                # the rate error's integral): the rates' white error adds up, D = (3/2) σ_r² T
                # per unit time for a walk averaged over each interval (var of an increment of
                # the averages: (2/3) D T), once per update, the first one for the update before
                steps = 2.0 if self._angle_walk == 0.0 else 1.0
                # (the walk's part only: white θ noise does not add up; rv's is the sharper
                # estimate where the walk is all of it)
                # where white θ noise is all but the whole scatter (σ_L² < 2 σ_1²; a walk
                # alone gives 35 σ_1²), the walk's own estimate, the steps before it included
                only_white = white > 0.0 and walk < 0.25 * scatter
                if only_white and self._early_steps is not None:
                    self._angle_walk = min(self._angle_walk, self._early_steps * walk)
                if self._early_steps is not None:
                    self._early_steps = None if math.isfinite(walk) else self._early_steps + steps
                incr = 1.5 * rate_scatter * T * T
                self._angle_walk += steps * (min(incr, walk) if only_white else incr)
                angle_var = 0.5 * scatter + sys_angle + self._angle_walk if locked else math.nan
            flags = 0 if locked else int(Flag.OUT_OF_RANGE)
            if stamp < c.settling_time:
                flags |= int(Flag.UNSETTLED)
            out_t.append(stamp)
            out_rate.append(rate)
            out_angle.append(angle)
            out_rv.append(rate_var)
            out_av.append(angle_var)
            out_flags.append(flags)
        return Estimates(
            t=np.asarray(out_t, dtype=np.float64),
            rate=np.asarray(out_rate, dtype=np.float64),
            angle=np.asarray(out_angle, dtype=np.float64),
            rate_var=np.asarray(out_rv, dtype=np.float64),
            angle_var=np.asarray(out_av, dtype=np.float64),
            flags=np.asarray(out_flags, dtype=np.uint8),
        )

    def status(self) -> tuple[bool, str, dict[str, float | int | str]]:
        """``(locked, message, values)`` of the loop, for ``estimator_status``."""
        return (
            self.locked,
            self.reason,
            {
                "locked": int(self.locked),
                "updates": self.updates,
                "unlocked_updates": self.unlocked_updates,
                "saturated_updates": self.saturated_updates,
                "amplitude_error": self.amplitude_error,
                "last_update_t": self.last_t,
            },
        )
