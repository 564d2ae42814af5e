"""The closed-loop modes' estimator: rate and angle from the controller's loop states.

The controller runs in the device (:mod:`vibrogyro_ros.core.closed_loop_sim`); what the
estimator gets is its ``loop_state`` rows, one per control update at ``t_k`` (the end of
the interval ``[t_k − T, t_k]`` the row measured, ``T`` the control interval):

``ftr``
    the rate is the one the in-phase rebalance force held over the interval carries,
    ``Ωz = −Im(U_x Ȳ)/(2ω|Y|²)`` (the ``rate`` column: Coriolis ``2 Ωz A ω`` per unit mass,
    :mod:`~vibrogyro_ros.core.control.rebalance`), stamped at the interval's middle
    ``t_k − T/2``; the angle is its integral (rectangle rule over each interval, from 0)
    plus the loop's lag given back, ``τ Ω̂_next`` (below).
``whole_angle``
    the pattern angle θ of (8) of the controlled pattern is measured over each interval's
    samples (its centre ``c_k = t_k − (N − 1) dt / 2``); the case has turned by
    ``φ = θ0 − θ`` (the pattern stays put in inertial space: θ̇ = −Ωz for an ideal
    resonator); the rate is the derivative of that angle, ``(θ_{k−1} − θ_k)/T``, and both
    go out at the middle ``(c_{k−1} + c_k)/2`` of the two centres, where the difference
    is centred (the angle there is the mean of the two).

Covariances, FTR. Summing the averaged x plant ``Ẋ' = −(ε/2) X' + u + Ωz A + d`` (``u`` the
rebalance force over ``2ω``, ``d`` the thermal force) over each interval gives exactly
``T (Ωz − Ω̂_k) A = ΔX' + (ε/2) ∫X' − ∫d``; summed over the run, the angle ``Σ Ω̂ T`` is off
by ``X'(t)/A + (ε/2) ∫X' dt/A`` and the thermal force's integral. The PI's integrator holds
``∫X'``: with the force for the next interval ``v = kp e + ki ∫e`` (``e = −X̄'``, the row's
``rebalance``) it is ``(ε/2)∫X'/A = τ Ω̂_next − (ε/2)(kp/ki) X̄'/A``, ``τ = ε/(2ω_L²)``: the
angle lags by ``τ Ωz`` (11 s × Ωz on paper_model), which the estimate adds back (noise-free,
the angle error after lock is then 2e-14 rad on consumer_mems, 6e-5 on paper_model, against
0.22 rad before). What is left, ``X'(1 − (ε/2) kp/ki)/A``, is bounded by the residual
``r = |X|/|Y|`` (``k (r + |Δr|/2)``, ``k = 1 + |(ε/2) kp/ki|``) or, the smaller, by the
loop's ``|Ω̇z|/ω_L²`` (below). The thermal integral is a random walk at the thermal ARW:
the loop's DC gain is 1, so its long-run variance is ``N² = k_B T/(m A² ω Q)``
(``thermal_rate_density``, from estimator_node's ``temperature``, ``mass`` and
``thermal_noise``), ``N² t`` on the angle; without the thermal level, the rate error's
long-run variance measured (the third differences of its sums over :attr:`lag` updates).
So the angle's variance is ``N² t + (T²/4) var_rate + bound²`` (no bound adding up
linearly: that made the angle 20-30× over-cautious).

With the pick-offs' level as well (``pickoff_density`` σ_d², from estimator_node's
``pickoff_position_density`` and ``pickoff_velocity_density``) the loop holds the *measured*
X at zero, so the true X is off by the demodulated noise ``m`` (``s² = σ_d²/(T A²)`` an
update) and the force that holds it there is read as rate: ``r s²/T²`` more on the rate
(:func:`~vibrogyro_ros.core.estimators.loop_noise.ftr_pickoff_gains`, the same discrete
loop); the integrator gives back the measured lag, not the true one, so the angle walks at
``N² + N_po²``, ``N_po = (ε/2) σ_d/A``, and carries the stationary ``a s²`` of the loop's
response in place of the pick-offs' ``(T²/4) r s²/T²``. (The ADC's ``lsb²/12`` a sample is
left out: 1e-4 of the pick-off noise on consumer_mems.)

The FTR rate's noise is the thermal force through the discrete loop,
``N² g/T`` (:func:`~vibrogyro_ros.core.estimators.loop_noise.ftr_rate_noise_gain`: the
interval's exact response and the PI, a Lyapunov equation; 0.198 of ``N²/T`` at the default
bandwidth), or without the thermal level the rate's scatter: third differences :attr:`lag`
updates apart (``⌈2/(ω_L T)⌉``, 16 at the default bandwidth, past the loop's correlation;
``var = 20 σ²``) over the last ``4 lag``. Its tracking error is ``(ΔX'/T + (ε/2) X̄')/A``
(the identity per interval), bounded by the residual, ``(ε r/2)² + (Δr/T)²`` (the largest
over ``lag`` updates, its change counted only beyond 3σ of the residual's own noise), or,
the smaller, by the closed loop's ``Ω̂ = (ω_L² + (2ω_L − ε/2) s)/(s + ω_L)² Ωz``: for a rate
slow against ω_L the error is ``−(Ω̈z + (ε/2) Ω̇z)/ω_L²``, from the second differences of
the rate's means over ``lag`` updates (counted beyond 3σ of their noise, the largest over
``2 lag`` updates). Under thermal noise the residual is that noise (on paper_model,
ε/2 = 1/s, its bound was 20× the rate's variance), and the derivatives' bound is the one
that holds; through the lock acquisition the residual's.

Whole angle: the rate has the larger of its own scatter (second differences, ``4 σ²``:
under thermal noise θ is a random walk averaged over each interval, whose increments, the
rates, have ρ1 = 1/4, so ``6 − 8ρ1``) and ``2 σ_θ²/T²`` (white θ), plus ``(Ω̇z dt)²`` (θ
refers to its interval's samples only to within a sample) and a floor from the rounding of
θ's difference; before its scatter exists it is not measured. The angle ``σ_θ²/2`` plus
that random walk, ``(3/2) σ_r² T²`` per update from the start (an increment of the interval
averages has variance ``(2/3) D T``), plus ``(Ωz dt)²`` and the square of the held axis's drag
of the pattern (:meth:`ClosedLoopEstimator._drag_step`: the forces hold the axis predicted
from the last θ and the loop's rate, and the pattern relaxes towards it at ``κ = g/(2ωa)``,
ε/2 at the set point; from a start at rate 0 a lag ``κ T (θ0 − θ̄_1 + lead Ωz)``, 0.096 rad on
paper_model against its angle's 0.091 after lock, below 1e-5 of the angle's variance on
the other presets; an ``ε dt/2`` bound on the scale of the angle turned, 0.23 rad at 200 s,
had stood for it, mean e²/σ² 0.37). Where θ's scatter is white noise (the pick-offs read θ
with white noise: no walk), third differences :data:`BIAS_WINDOW` updates apart tell it from
the walk (:func:`_split_theta`): it weighs ``2 w²/T²`` in the rate, not ``5 w²/T²``, and
adds nothing up in the angle; with both the thermal and the pick-offs' levels the walk is
theirs, ``(N² + N_po²) t`` (the scatter's split estimate of it, a third of w² an update
either way, made the angle 30× over-cautious). (At Q ≈ 314, 100 Hz, the whole-angle
angle under a sine is 9e-5 s late, the drag's lag ``κ T lead`` = 1e-4 s, plus 4e-5 rad rms;
what looked like a scale-factor error of −1.1e-4 was the truth's: the sim follows the
profile's knots linearly, whose integral is ``(h²/12)(Ω̇z(t) − Ω̇z(0))`` off the closed
form's, 2e-4 rad at h = 0.02 s. At a constant rate the scale error is 3e-8 to 7e-6 for ε
from 2 to 100 1/s, 1e-5 at paper_model's Q ≈ 1.6, where ``ε dt/2`` on the rate, 0.06, made
it 100× over-cautious.)

``vibrogyro bench consistency`` (40 runs): mean e²/σ² FTR rate 0.98, 0.98, 0.92 and angle
1.34, 1.34, 0.91 (consumer_mems, tactical_high_q, paper_model); whole-angle rate 1.11, 1.11,
1.34, angle 1.02, 1.02 and 0.89. With
consumer_mems' pick-off noise and ADC as well (the ``*_pickoff`` scenarios): FTR rate 0.99
and angle 0.89, whole-angle rate 1.04 and angle 1.06 (thermal model only: 1.8e5 and 145;
whole-angle angle 0.035 from the scatter's walk).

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
from vibrogyro_ros.core.control.gains import default_bandwidth
from vibrogyro_ros.core.estimators.loop_noise import ftr_pickoff_gains, ftr_rate_noise_gain
from vibrogyro_ros.core.estimators.results import Estimates, Flag

#: Relative rounding of a double.
EPS = float(np.finfo(np.float64).eps)
#: Updates over which the scatter of a loop state is taken.
WINDOW = 64
#: Updates over which the FTR residual's bound is the largest one, at the default bandwidth
#: (:meth:`ClosedLoopEstimatorConfig.lag`: 2/ω_L, past the loop's correlation of the error).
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
    bandwidth: float = 0.0  # the loops' ω_L (rad/s); 0: the controller's default, 2 % of 2π/T
    # the thermal ARW² N² = k_B T/(m A² ω Q) (rad²/s) the FTR angle walks at; 0: from the data
    thermal_rate_density: float = 0.0
    # the pick-offs' demodulated noise σ_d² = (n_x² + n_v²/ω²)/2 per quadrature (m² s), the
    # loop reads it: the FTR rate and angle and the whole-angle walk count it; 0: none
    pickoff_density: float = 0.0

    def __post_init__(self) -> None:
        if self.mode not in ("ftr", "whole_angle"):
            raise ValueError(f"mode: must be ftr or whole_angle, got {self.mode!r}")

    @property
    def interval(self) -> float:
        """The control interval T (s)."""
        return self.samples_per_update * self.dt

    @property
    def lag(self) -> int:
        """Updates over which the loop-filtered rate error decorrelates: ⌈2/(ω_L T)⌉.

        :data:`BIAS_WINDOW` (16) at the default bandwidth (ω_L T = 0.126); a loop slow
        against the update rate needs more, a fast one fewer.
        """
        return max(1, math.ceil(2.0 / (self.loop_bandwidth * self.interval) - 1e-9))

    @property
    def loop_bandwidth(self) -> float:
        """ω_L (rad/s): the given one or the controller's default for the interval."""
        return self.bandwidth or default_bandwidth(self.interval)


class _Scatter:
    """σ² of a series from its differences of ``order`` over the last :data:`WINDOW` values.

    For white scatter ``var(Δⁿ r) = C(2n, n) σ²`` (6 for n = 2, 20 for n = 3); a smooth
    trend of degree below ``n`` drops out.
    """

    def __init__(
        self, order: int, factor: float | None = None, lag: int = 1, window: int = WINDOW
    ) -> None:
        self.lag = lag
        self.values: deque[float] = deque(maxlen=order * lag + 1)
        self.diffs: deque[float] = deque(maxlen=window)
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
        self._walk = 0.0  # FTR: the angle's random-walk variance to the last update's end
        self._unlocked_bias = 0.0  # FTR: the bound of what unlocked intervals added to it
        self._prev: tuple[float, float] | None = None  # whole angle: (centre, θ) before
        # the FTR rate: the loop filters the thermal rate error, correlated over several
        # updates (ρ1 ≈ 0.87 at the default bandwidth): third differences BIAS_WINDOW updates
        # apart, where it is not, and where a smooth rate's cubic term is still small;
        # the whole-angle θ: third differences (θ follows the integral of a linear rate)
        ftr = config.mode == "ftr"
        # (fixed at the start: the windows below are sized by it)
        self._lag = L = config.lag
        self._scatter = _Scatter(3, lag=L, window=4 * L) if ftr else _Scatter(3)
        # FTR: the long-run variance of the rate error (what its integral, the angle, adds
        # per update): from the sums over BIAS_WINDOW updates, var(sum) / BIAS_WINDOW
        self._sums: deque[float] = deque(maxlen=L)
        self._sum_scatter = _Scatter(3, lag=L, window=4 * L)
        # FTR: the means over BIAS_WINDOW updates, now and one and two windows before
        self._means: deque[float] = deque(maxlen=2 * L + 1)
        # FTR: the loop's tracking error from the rate's derivatives, over the last two
        # windows (inf until three means exist: then the residual's bound alone holds)
        self._track_rate: deque[float] = deque(maxlen=2 * L)
        self._track_angle: deque[float] = deque(maxlen=2 * L)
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
        # whole angle: the pattern's drag by the held axis so far (rad), and the row before's
        # (θ, the loop's rate, the drag coefficient g/(2ωa) of the forces it set)
        self._drag = 0.0
        self._axis_row: tuple[float, float, float] | None = None
        self._first_interval = True  # whole angle: the first interval's drag still to add
        self._biases: deque[float] = deque(maxlen=L)  # FTR: the residual's bounds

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

    def _noise_gain(self, bandwidth: float) -> float:
        """:func:`ftr_rate_noise_gain` of the configuration (cached there); NaN if unstable."""
        c = self.config
        try:
            return ftr_rate_noise_gain(eps=c.eps, bandwidth=bandwidth, interval=c.interval)
        except ValueError:  # (no stationary variance: the scatter says what there is)
            return math.nan

    def _pickoff_arw2(self) -> float:
        """The pick-offs' ARW² ``N_po² = (ε/2)² σ_d²/A²`` (rad²/s; both modes walk at it)."""
        c = self.config
        return (0.5 * c.eps) ** 2 * c.pickoff_density / c.amplitude**2

    def _pickoff(self, bandwidth: float) -> tuple[float, float, float]:
        """The pick-offs' FTR rate variance, stationary angle variance and ARW² (0s if none).

        (:func:`ftr_pickoff_gains` of ``s² = σ_d²/(T A²)``; ``N_po² = (ε/2)² σ_d²/A²``.)
        NaN for the variances if the loop is unstable.
        """
        c = self.config
        if c.pickoff_density <= 0.0:
            return 0.0, 0.0, 0.0
        T = c.interval
        s2 = c.pickoff_density / (T * c.amplitude**2)
        try:
            r, a = ftr_pickoff_gains(eps=c.eps, bandwidth=bandwidth, interval=T)
        except ValueError:
            return math.nan, math.nan, self._pickoff_arw2()
        return r * s2 / (T * T), a * s2, self._pickoff_arw2()

    def _ftr(self, row: np.ndarray, locked: bool) -> tuple[float, float, float, float, float]:
        """FTR: ``(rate, stamp, angle, rate_var, angle_var)`` of one row (see the module)."""
        c = self.config
        T = c.interval
        L = self._lag
        wl = c.loop_bandwidth
        half_eps = 0.5 * c.eps
        rate = float(row[COLUMN["rate"]])
        var = self._scatter.add(rate)
        scatter = var if math.isfinite(var) else 0.0
        # -- the rate's tracking error: what the force did not rebalance over the interval,
        # (ΔX'/T + (ε/2) X̄')/A, bounded by the residual r = |X|/|Y| and its change
        res = float(row[COLUMN["minor"]])
        # (before the first update: no sense motion known, 0)
        prev_res = 0.0 if self._residual is None else self._residual
        self._residual = res
        # (its change counts where it stands out of the residual's noise: under thermal
        # noise the residual is the noise the rate's scatter already holds)
        rv = self._res_scatter.add(res)
        dr2 = ((res - prev_res) / T) ** 2
        noise = 2.0 * rv / (T * T) if math.isfinite(rv) else 0.0
        dr2 = dr2 - noise if dr2 > 9.0 * noise else 0.0
        # (the largest over the last few updates: where X' passes near 0, |X| has a kink)
        self._biases.append(math.sqrt((half_eps * res) ** 2 + dr2))
        # ... and by the loop's closed-loop response, Ω̂ = (ω_L² + (2ω_L − ε/2) s)/(s + ω_L)²
        # Ωz: for a rate slow against ω_L the error is −(Ω̈z + (ε/2) Ω̇z)/ω_L², from the
        # derivatives of the means over windows (counted beyond 3σ of their own noise)
        self._sums.append(rate)
        lr = math.nan  # the rate error's long-run variance, per update
        if len(self._sums) == L:
            total = math.fsum(self._sums)
            lr = self._sum_scatter.add(total) / L
            self._means.append(total / L)
        track_rate = track_angle = math.inf
        if len(self._means) == self._means.maxlen and math.isfinite(lr):
            h = L * T
            # the fit's centre is h + (L − 2) T / 2 before the stamp
            lead = h + 0.5 * (L - 2) * T
            c1 = (-0.5 / h + lead / h**2, -2.0 * lead / h**2, 0.5 / h + lead / h**2)
            c2 = (1.0 / h**2, -2.0 / h**2, 1.0 / h**2)
            m = (self._means[0], self._means[L], self._means[2 * L])
            var_m = lr / L
            # plain float sums, not a BLAS dot: a replay must give these bits on any machine
            rate_coef = tuple((b + half_eps * a) / wl**2 for a, b in zip(c1, c2, strict=True))
            angle_coef = tuple(a / wl**2 for a in c1)
            for coef, out in ((rate_coef, "rate"), (angle_coef, "angle")):
                e = math.fsum(k * x for k, x in zip(coef, m, strict=True))
                v = var_m * math.fsum(k * k for k in coef)
                b = math.sqrt(e * e - v) if e * e > 9.0 * v else 0.0
                if out == "rate":
                    track_rate = b
                else:
                    track_angle = b
        self._track_rate.append(track_rate)
        self._track_angle.append(track_angle)
        # (both bound the same error: the smaller holds; before the means, the residual's)
        bias = min(max(self._biases), max(self._track_rate))
        # the noise: the thermal force's through the loop when its level is known (exact;
        # the scatter of a short run still holds the lock acquisition), else the scatter
        noise_var = scatter
        # (with the pick-offs' level, their share besides: the loop holds the measured X)
        po_rate, po_angle, po_arw2 = self._pickoff(wl)
        modelled = math.isfinite(po_rate)
        if c.thermal_rate_density > 0.0 and math.isfinite(gain := self._noise_gain(wl)):
            noise_var = c.thermal_rate_density * gain / T + (po_rate if modelled else 0.0)
        else:
            modelled = False
        # (a floor: the rounding of a force on the range's scale, never 0)
        floor = (EPS * c.rate_range) ** 2
        rate_var = noise_var + bias * bias + floor if locked else math.nan
        # -- the angle: Σ Ω̂ T is off by X'(t)/A + (ε/2)∫X' dt/A (the same identity summed)
        # and the thermal force's integral. The PI's integrator holds ∫X': with
        # v_next = kp e + ki ∫e (e = −X̄') it is −(v_next + kp X̄')/ki, i.e. (ε/2)∫X'/A =
        # τ Ω̂_next − (ε/2)(kp/ki) X̄'/A, τ = ε/(2ω_L²): the angle lags by τ Ωz, which the
        # estimate adds back; what is left is bounded by the residual, k r.
        amp = float(row[COLUMN["amplitude"]])
        omega = float(row[COLUMN["omega"]])
        nxt = -float(row[COLUMN["rebalance"]]) / (2.0 * omega * amp) if amp > 0.0 else 0.0
        tau = half_eps / wl**2
        k = 1.0 + abs(half_eps * (2.0 * wl - half_eps) / wl**2)
        # (X' at the interval's end: its mean and half its change)
        ang_bias = min(k * (res + 0.5 * abs(res - prev_res)), k * max(self._track_angle))
        # the random walk: the thermal ARW (N² per second) or, without it, the long-run
        # variance of the rate error (the loop's filtering has DC gain 1: the same walk)
        # (plus the pick-offs': the integrator gives back the measured lag, not the true)
        if c.thermal_rate_density > 0.0:
            density = c.thermal_rate_density + po_arw2
        else:
            density = (lr if math.isfinite(lr) else scatter) * T
        self._walk += density * T
        # an interval without its drive amplitude at the set point, or with a force
        # clamped (the integrator no longer holds ∫X'), may be off by the whole range
        sat = row[COLUMN["saturated"]] != 0.0
        if sat or abs(self.amplitude_error) > c.lock_tolerance:
            self._unlocked_bias += c.rate_range * T
        angle = self._angle + 0.5 * rate * T + tau * nxt
        self._angle += rate * T
        angle_var = math.nan
        if locked:
            # (the pick-offs' part: its own stationary variance, not half an interval's)
            own = (rate_var - po_rate, po_angle) if modelled else (rate_var, 0.0)
            angle_var = self._walk + 0.25 * T * T * own[0] + own[1]
            angle_var += (ang_bias + self._unlocked_bias) ** 2
        return rate, float(row[COLUMN["t"]]) - 0.5 * T, angle, rate_var, angle_var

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
                rate, stamp, angle, rate_var, angle_var = self._ftr(row, locked)
            else:
                theta = float(row[COLUMN["angle"]])
                centre = t - 0.5 * (c.samples_per_update - 1) * c.dt
                var = self._scatter.add(theta)
                prev, self._prev = self._prev, (centre, theta)
                drag = self._drag_step(row, theta)
                if prev is None:
                    continue
                stamp = 0.5 * (prev[0] + centre)
                rate = (prev[1] - theta) / T
                angle = c.theta0 - 0.5 * (prev[1] + theta)
                # the systematic part (see the module): within a sample of its stamp, never
                # below the rounding of θ's difference (a floor: never 0)
                dt = c.dt
                accel = 0.0 if self._last_rate is None else (rate - self._last_rate) / T
                self._last_rate = rate
                scatter = var if math.isfinite(var) else 0.0
                rounding = 4.0 * EPS * max(1.0, abs(theta)) / T
                sys_rate = (accel * dt) ** 2 + rounding * rounding
                rv = self._rate_scatter.add(rate)
                # (before the rate's own scatter exists, nothing bounds its error: unmeasured)
                assessed = locked and math.isfinite(rv)
                rv = rv if math.isfinite(rv) else 0.0
                # white θ noise w² (the pick-offs) weighs 5 w²/T² in rv, 2 w²/T² in the rate
                white, walk = _split_theta(scatter, self._lag_scatter.add(theta))
                rate_scatter = max(rv - 3.0 * white / (T * T), 2.0 * scatter / (T * T))
                rate_var = rate_scatter + sys_rate if assessed else math.nan
                # (a floor: θ's rounding, never 0 where nothing turns)
                floor = (4.0 * EPS * max(1.0, abs(theta))) ** 2
                sys_angle = (rate * dt) ** 2 + drag * drag + floor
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
                incr = min(incr, walk) if only_white else incr
                if c.pickoff_density > 0.0 and c.thermal_rate_density > 0.0:
                    # (both levels known: the walk's, thermal and the pick-offs' through the
                    # forces on the measured axis, not the scatter's estimate of it, which
                    # under white θ noise scatters by a third of w² an update)
                    incr = (c.thermal_rate_density + self._pickoff_arw2()) * T
                self._angle_walk += steps * incr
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

    def _drag_step(self, row: np.ndarray, theta: float) -> float:
        """Whole angle: the held axis's drag of the pattern up to this row (rad, see the module).

        Over interval j the forces hold the axis ``α_j = θ_{j−1} − ρ_{j−1} lead`` (``ρ`` the
        loop's rate, ``lead = T − dt/2``; ``α_1 = θ0``) and the pattern relaxes towards it at
        ``κ = g/(2ωa)``: it turns by ``κ ∫(α_j − θ) dt = κ T (α_j − θ̄_j)`` more than the
        case does, ``θ̄_j = θ_j + r_j dt/2`` its mean over the interval (θ_j is the mean of
        the samples, half a sample later). With ρ = r that is ``κ T lead (r_j − r_{j−1})``:
        a lag ``κ T (θ0 − θ̄_1 + lead Ωz)`` from a start at rate 0 (``θ0 − θ̄_1`` is
        ``Ωz T/2`` for κ T ≪ 1; 0.096 rad on paper_model, κ T = 1.9, its angle 0.091 off).
        The first interval's term waits for the first rate. Rows from a loop already
        running (the first one past 1.5 T) start from that lag, ``κ T (T/2 + lead) ρ``.
        """
        c = self.config
        T = c.interval
        amp = float(row[COLUMN["amplitude"]])
        omega = float(row[COLUMN["omega"]])
        rho = float(row[COLUMN["rate"]])
        kappa = float(row[COLUMN["gain"]]) / (2.0 * omega * amp) if amp > 0.0 else 0.0
        lead = T - 0.5 * c.dt
        before, self._axis_row = self._axis_row, (theta, rho, kappa)
        if before is None:
            if float(row[COLUMN["t"]]) > 1.5 * T:  # (joined a running loop)
                self._first_interval = False
                self._drag = kappa * T * (0.5 * T + lead) * rho
            return self._drag
        th1, rho1, k1 = before
        r = (th1 - theta) / T
        if self._first_interval:  # (the first interval: axis θ0, κ of the feedforward ε/2)
            self._first_interval = False
            k0 = 0.5 * c.eps * c.amplitude / amp if amp > 0.0 else 0.0
            self._drag += k0 * T * (c.theta0 - th1 - 0.5 * r * c.dt)
        alpha = th1 - rho1 * lead
        self._drag += k1 * T * (alpha - theta - 0.5 * r * c.dt)
        return self._drag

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
