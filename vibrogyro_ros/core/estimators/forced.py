"""Forced-mode estimator, eqs. (3)–(5): rate by I/Q demodulation and exact inversion of (4).

y is driven at ω (default ωn) with ε > 0. Over each output interval x and y are fitted
by least squares to ``a cos ωτ + b sin ωτ`` (exact I/Q demodulation for any window
length; whole drive periods are recommended), giving complex amplitudes X, Y. Only the
ratio ``X/Y`` is used, so the drive phase never enters: any (known or not) drive phase
works. With ``Δ = ωn² − ω²`` the steady state (4) is ``X/Y = 2iωΩz / (Δ − Ωz² + iεω)``.
Its modulus ρ gives the quadratic ``ρ² s² − (2ρ²Δ + 4ω²) s + ρ²(Δ² + ε²ω²) = 0`` in
``s = Ωz²`` (for ω = ωn the digest's ``Ωz² = (2ωn² − ωn sqrt(4ωn² − ρ⁴ε²))/ρ²``); the
small root is the branch ``Ωz² < sqrt(Δ² + ε²ω²)`` (``|Ωz| < sqrt(ε ωn)`` at ω = ωn,
:attr:`ForcedEstimatorConfig.max_rate`). The sign is that of ``Re(X Ȳ)`` (the in-phase
part of x against y). The phase of (4) gives independently ``Ωz = ε / (2 Re(Y/X))``.
Both roots fit the modulus. The upper one is returned, and :attr:`Flag.OUT_OF_RANGE` set
(also when ρ exceeds its maximum), where that phase-based rate points beyond the branch
point, unless the lower root fits the complex ratio to rounding (``|R D + κ − 2iωΩz|``,
below: a coupling κ makes Ωz = 0 and one upper rate give the same ratio).

*A resonator that is not isotropic*: only the sense (x) row of eq. (1) relates X to Y,
so (4) holds with ``Δ = k_xx − ω²``, ``ε = c_xx`` and the coupling ``κ = k_xy + iωc_xy``
added: ``X/Y = (2iωΩz − κ) / (Δ − Ωz² + iεω)``. Its modulus is again a quadratic in
``s`` (``|R D + κ|² = 4ω²s``, ``D = Δ − s + iεω``), and sign and phase are read from
``R + κ/D = 2iωΩz/D``. With an isotropic suspension this is (4) itself. The transients
decay at least as fast as the damping matrix's smaller eigenvalue ``ε_min`` says, which
replaces ε in the settling time. (The mean ωn and ε of (4) would read a frequency split
of ε/4 as a 3 % rate error, and c_xx = 1.1 ε as 9 %.)

``rate_var`` = the fit residuals propagated through the inversion (the noise) + the start
transient ``mismatch·(1 + u) e^{−u}`` of the rate's size (and of ε/2) + (amplitude − phase
inversion)² + the bandwidth lag ``τ|Ω̇z|`` and ``τ²|Ω̈z|`` (τ = 2/ε_min, from the outputs'
differences over 2τ and 4τ where they stand out of their noise) + a floor 1e-9 of the
rate's size. Outputs before the settling time are :data:`NOT_PROVIDED` (rate and angle),
and so is the stream's first output: no earlier output shows the rate changing, so its lag
cannot be bounded (forced_sine, noise-free: e²/σ² ≈ 1.7e4 there, the mean 44 from it).
``angle`` is the trapezoidal integral of the provided rate outputs, started at the first
one from ``phi0`` plus that rate times the start-up (the base is taken to turn steadily
while the resonator settles: the transient's rates are not integrated; that extrapolation
carries the start rate's whole error, lag included); its variance adds the rates' noise as
a random walk, their systematic part (transient, phase disagreement) linearly, and the
lag's share as its exact integral ``τ(Ω̂ − Ω̂_start)`` (a first-order lag's error
integrates to that: summing ``τ|Ω̇z|`` as well counted it twice). Told the thermal level
(:attr:`ForcedEstimatorConfig.thermal_var`), both add the sense envelope's thermal wander,
an Ornstein-Uhlenbeck process of rate ε/2 started at 0: ``s (1 − e^{−εt})`` on the rate
(``s = slope² thermal_var/|Y|²``) and its exact double integral on the angle
(:func:`thermal_angle_var`); tactical_high_q over 5 s: the angle's mean e²/σ² 11 with 11 %
beyond 5σ without it (the wander is 0.3 % of the rate's variance, but correlated over 159 s),
1.01 and none with it.
(``vibrogyro bench consistency``: mean e²/σ² 0.5-1.5 under pick-off noise, < 1 % beyond
5σ.) The free mode measures the angle directly.

*Settling and bandwidth*: the free transient decays as ``e^{−εt/2}``; at resonance the
degenerate sense/drive pair makes the envelope ``(1 + εt/2) e^{−εt/2}``, so after a start
or a rate change the estimate settles to a relative δ when ``(1 + u) e^{−u} = δ``,
``u = εt/2`` (u ≈ 11.8 for 1e-4, 14.2 for 1e-5: :attr:`ForcedEstimatorConfig.
settling_time` ≈ 28.5/ε by default). The sense envelope is a first-order lag of time
constant 2/ε, i.e. a rate bandwidth of about ``ε/2`` rad/s = ``ε/(4π)`` Hz
(:attr:`ForcedEstimatorConfig.bandwidth_hz`). Outputs earlier than the settling time
after the start are flagged :attr:`Flag.UNSETTLED`. Accuracy after settling: relative
error ≤ 1e-5 from rest (DOP853 and the propagator), 1e-9 on an exact steady state, for
ω = ωn and ω ≠ ωn, whole or fractional drive periods per interval.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from vibrogyro_ros.core.arrays import FloatArray
from vibrogyro_ros.core.estimators.common import (
    CHUNK,
    MAX_DECIMATION,
    Grid,
    as_block,
    check_params,
    damping_min,
    transpose_into,
)
from vibrogyro_ros.core.estimators.results import NOT_PROVIDED, Estimates, Flag
from vibrogyro_ros.core.params import ResonatorParams, check_finite, check_int

__all__ = [
    "ForcedEstimatorConfig",
    "ForcedOscillationEstimator",
    "forced_settling_time",
    "thermal_angle_var",
    "transient_envelope",
]


@dataclass(frozen=True, kw_only=True)
class ForcedEstimatorConfig:
    """Configuration of :class:`ForcedOscillationEstimator`.

    Parameters
    ----------
    params
        The resonator; its sense (x) row enters (4): ``k_xx``, ``c_xx > 0``, ``k_xy`` and
        ``c_xy`` (:attr:`sense_model`). The mean damping
        ``ε = (c_xx + c_yy)/2`` sets the settling time and bandwidth.
    dt
        Sample step (s).
    decimation
        Samples per output interval; must span at least one drive period (whole periods
        recommended).
    drive_omega
        Drive frequency ω (rad/s); default ωn.
    phi0
        Base angle at the first sample (rad), start of the integrated angle.
    settle_time
        Outputs earlier than this after the first sample are flagged UNSETTLED and their rate
        and angle are :data:`NOT_PROVIDED`; default ``2u/ε_min`` with ``(1 + u) e^{−u} =
        1e-5 / start_mismatch`` (u ≈ 14.2 from rest: the transient down to 1e-5; ``ε_min`` =
        ε for isotropic damping, :attr:`eps_min`).
    start_mismatch
        Size of the start's departure from the steady state, relative to it (1 from rest,
        0 on the exact steady state). Sets the default settling time and the transient's
        share of ``rate_var``. Default: what ``settle_time`` implies (0 for 0, the size that
        settles to 1e-5 at that time otherwise), else 1 (from rest): :attr:`mismatch`.
    thermal_var
        The thermal motion's stationary variance per axis, ``k_B T/(m ωn²)`` (m²; 0: not
        modelled), taken to start from 0 at the first sample (a start from a deterministic
        state, as the simulator's). It adds the sense envelope's Ornstein-Uhlenbeck
        wander (rate ``ε/2``) to the rate and, integrated, to the angle
        (:func:`thermal_angle_var`).
    """

    params: ResonatorParams
    dt: float
    decimation: int
    drive_omega: float | None = None
    phi0: float = 0.0
    settle_time: float | None = None
    start_mismatch: float | None = None
    thermal_var: float = 0.0

    def __post_init__(self) -> None:
        p = check_params(self.params)
        p.check_sample_step(self.dt, name="dt")
        if not self.eps_min > 0.0:
            # (c_xx > 0 among them: the sense row's ε)
            raise ValueError(
                "params: the forced mode (4) needs a positive definite damping matrix "
                "(c_xx c_yy > c_xy², c_xx > 0): a transient that does not decay never settles"
            )
        w = self.omega
        if not (math.isfinite(w) and w > 0.0):
            raise ValueError(f"drive_omega: must be finite and > 0, got {self.drive_omega!r}")
        if w * self.dt > math.pi / 4.0:
            raise ValueError("drive_omega: fewer than 8 samples per drive period")
        m = check_int("decimation", self.decimation, 3, MAX_DECIMATION)
        if m * self.dt * w < 2.0 * math.pi * (1.0 - 1e-9):
            raise ValueError(
                f"decimation: {m} samples span less than one drive period "
                f"(need >= {math.ceil(2.0 * math.pi / (w * self.dt) - 1e-9)})"
            )
        check_finite("phi0", self.phi0)
        tv = check_finite("thermal_var", self.thermal_var)
        if not tv >= 0.0:
            raise ValueError(f"thermal_var: must be >= 0, got {tv!r}")
        if self.start_mismatch is not None:
            mis = check_finite("start_mismatch", self.start_mismatch)
            if not mis >= 0.0:
                raise ValueError(f"start_mismatch: must be >= 0, got {mis!r}")
        if self.settle_time is not None and not (
            math.isfinite(self.settle_time) and self.settle_time >= 0.0
        ):
            raise ValueError(f"settle_time: must be finite and >= 0, got {self.settle_time!r}")

    @property
    def eps(self) -> float:
        """Mean damping ε per unit mass (1/s)."""
        return 0.5 * (self.params.c_xx + self.params.c_yy)

    @property
    def eps_min(self) -> float:
        """Smaller eigenvalue of the damping matrix (1/s): the slowest decay is e^{−ε_min t/2}."""
        return damping_min(self.params)

    @property
    def omega(self) -> float:
        """Drive frequency ω (rad/s)."""
        return self.params.omega_n if self.drive_omega is None else float(self.drive_omega)

    @property
    def sense_model(self) -> tuple[float, float, complex]:
        """``(Δ, ε, κ)`` of the sense row: ``X/Y = (2iωΩz − κ)/(Δ − Ωz² + iεω)``.

        ``Δ = k_xx − ω²``, ``ε = c_xx``, ``κ = k_xy + iωc_xy`` (eq. (1)'s x row at the drive
        frequency; (4) for an isotropic resonator).
        """
        p, w = self.params, self.omega
        return p.k_xx - w * w, p.c_xx, complex(p.k_xy, w * p.c_xy)

    @property
    def settling_time(self) -> float:
        """Time after which outputs are considered settled (s)."""
        if self.settle_time is not None:
            return float(self.settle_time)
        return forced_settling_time(self.params, mismatch=self.mismatch)

    @property
    def mismatch(self) -> float:
        """The start's relative departure from the steady state (:attr:`start_mismatch`)."""
        if self.start_mismatch is not None:
            return float(self.start_mismatch)
        if self.settle_time is None:
            return 1.0
        if self.settle_time == 0.0:
            return 0.0
        env = float(transient_envelope(np.array([0.5 * self.eps_min * self.settle_time]))[0])
        return SETTLED / env if env > 0.0 else math.inf

    @property
    def bandwidth_hz(self) -> float:
        """Approximate rate bandwidth ε/(4π) Hz (first-order lag of time constant 2/ε)."""
        return self.eps / (4.0 * math.pi)

    @property
    def max_rate(self) -> float:
        """Upper end of the invertible branch of (4): ``(Δ² + ε²ω²)^¼`` (rad/s).

        With :attr:`sense_model`'s Δ and ε (the coupling κ moves it by a relative κ/(εω)).
        """
        d, eps, _ = self.sense_model
        return float((d * d + (eps * self.omega) ** 2) ** 0.25)


#: Relative numerical error of a settled forced rate (the propagator and the inversion of
#: (4) on an exact steady state: ≤ 1e-9 of the rate and of ε/2): the floor of ``rate_var``.
FORCED_FLOOR = 1e-9
#: Relative misfit of (4) up to which the lower root counts as exact (rounding).
BRANCH_TIE = 1e-9


#: Relative size to which the forced mode's transient must fall to count as settled.
SETTLED = 1e-5


def transient_envelope(u: FloatArray) -> FloatArray:
    """``(1 + u) e^{−u}``, ``u = ε_min t/2``: the sense transient relative to its start."""
    uu = np.maximum(u, 0.0)
    return np.asarray((1.0 + uu) * np.exp(-uu))


#: A rate difference counts as a change (not noise) beyond this many standard deviations.
SIGNIFICANT = 3.0


def _beyond_noise(d2: FloatArray, noise: FloatArray) -> FloatArray:
    """``d² − noise`` where ``d²`` exceeds SIGNIFICANT² times the noise, else 0."""
    out = np.where(d2 > SIGNIFICANT * SIGNIFICANT * noise, d2 - noise, 0.0)
    return np.asarray(out)


def thermal_angle_var(s: FloatArray, lam: float, t: FloatArray) -> FloatArray:
    """Variance of ``∫0^t e`` for an Ornstein-Uhlenbeck ``e`` started at 0.

    ``e`` of stationary variance ``s`` and rate ``lam``: ``cov(e(t1), e(t2)) =
    s (e^{−λ|t2−t1|} − e^{−λ(t1+t2)})``, whose double integral is
    ``(2s/λ²) [λt − 2(1 − e^{−λt}) + (1 − e^{−2λt})/2]`` (``s ε t³/3`` for λt ≪ 1,
    λ = ε/2: the rate error a random walk).
    """
    lt = lam * np.maximum(t, 0.0)
    # (the bracket as its series where it cancels: x³/3 − x⁴/4 + 7x⁵/60, x = λt)
    small = lt < 1e-2
    br = np.where(
        small,
        lt**3 / 3.0 - lt**4 / 4.0 + 7.0 * lt**5 / 60.0,
        lt - 2.0 * (-np.expm1(-lt)) + 0.5 * (-np.expm1(-2.0 * lt)),
    )
    return np.asarray(2.0 * s * br / lam**2)


def forced_settling_time(params: ResonatorParams, *, mismatch: float = 1.0) -> float:
    """Time (s) after a start or a rate step for the forced mode's transient to fall to 1e-5.

    At resonance the sense transient of the degenerate pair is ``(1 + u) e^{−u}``,
    ``u = εt/2``, times the start's ``mismatch`` with the steady state (1 from rest):
    ``mismatch (1 + u) e^{−u} = 1e-5`` gives u ≈ 14.2, 28.5/ε from rest (the default of
    :attr:`ForcedEstimatorConfig.settling_time`, and what ``vibrogyro run`` and
    ``analyze`` leave out), 0 for a start on the steady state (mismatch ≤ 1e-5). An
    anisotropic damping decays no slower than its smaller eigenvalue ε_min says, which
    takes ε's place. ``inf`` for ε_min ≤ 0.
    """
    eps = damping_min(params)
    if not eps > 0.0:
        return math.inf
    target = mismatch / SETTLED
    if not target > 1.0:
        return 0.0
    u = math.log(target)
    for _ in range(60):  # fixed-point iteration of u = ln(target (1 + u))
        u = math.log(target * (1.0 + u))
    return 2.0 * u / eps


class ForcedOscillationEstimator:
    """Rate from the forced mode, eqs. (3)–(5), by I/Q demodulation and exact inversion of (4).

    See the module docstring. The output time is the centre of each interval (the time the
    demodulated amplitudes refer to); an output appears as soon as its interval is complete.
    """

    def __init__(self, config: ForcedEstimatorConfig) -> None:
        if not isinstance(config, ForcedEstimatorConfig):
            raise ValueError("config: must be a ForcedEstimatorConfig")
        self.config = config
        m = config.decimation
        tau = (np.arange(m) - 0.5 * (m - 1)) * config.dt
        basis = np.stack([np.cos(config.omega * tau), np.sin(config.omega * tau)], axis=1)
        # Least-squares projector: exact I/Q for any window length (no leakage).
        proj = np.linalg.pinv(basis)  # (2, M)
        self._proj0 = np.ascontiguousarray(proj[0])
        self._proj1 = np.ascontiguousarray(proj[1])
        self._gram = basis.T @ basis
        cov = np.linalg.inv(self._gram)
        self._coef_var = float(np.trace(cov)) / 2.0  # per unit residual variance, per axis
        self.reset()

    def reset(self) -> None:
        """Forget the stream."""
        self._grid = Grid(self.config.dt)
        self._t_first: float | None = None
        self._buf = np.empty((3, 0))  # rows t, x, y of the incomplete interval
        self._angle = self.config.phi0
        self._var_rand = 0.0  # the angle's variance from independent (noise) rate errors
        self._sd_sys = 0.0  # its standard deviation from systematic ones (they add up)
        self._last: tuple[float, float] | None = None  # (t, rate) of the last integrated output
        self._back_rate = np.zeros(0)  # the last outputs' rates and noise variances (for _lag)
        self._n_out = 0  # outputs so far
        self._rate_start = 0.0  # the rate (and its noise variance) where the angle started
        self._var_start = 0.0
        self._back_var = np.zeros(0)

    def _lag(self, tc: FloatArray, rate: FloatArray, noise_var: FloatArray) -> FloatArray:
        """The bandwidth's share of the rate error: ``τ Ω̇z − τ² Ω̈z``, ``τ = 2/ε_min``.

        The estimate follows Ωz as a first-order lag of time constant τ (module docstring),
        so a changing rate is read late by about τ Ω̇z (and τ² Ω̈z more). The derivatives are
        the differences of the outputs over the last 2τ and 4τ (at least one output apart);
        a difference counts only where it stands out of the outputs' noise (:func:`_beyond_noise`),
        so that a constant rate adds (almost) nothing.
        """
        tau = 2.0 / self.config.eps_min
        step = self.config.decimation * self.config.dt
        w = 2 * max(1, math.ceil(tau / step))  # (over 2τ: the noise in them 4-16× smaller)
        r_all = np.concatenate([self._back_rate, rate])
        v_all = np.concatenate([self._back_var, noise_var])
        n_back = self._back_rate.size
        lag2 = np.zeros(tc.size)
        idx = np.arange(n_back, r_all.size)
        g = tau / (w * step)
        # (the stream's first outputs: the slope over the outputs there are)
        has = idx + self._n_out - n_back >= 1
        if np.any(has):
            i1 = idx[has]
            i0 = np.maximum(i1 - w, max(n_back - self._n_out, 0))
            g1 = tau / ((i1 - i0) * step)
            d1 = g1 * (r_all[i1] - r_all[i0])
            lag2[has] = _beyond_noise(d1 * d1, g1 * g1 * (v_all[i1] + v_all[i0]))
        has2 = idx - 2 * w >= 0
        if np.any(has2):
            i2 = idx[has2]
            d2 = g * g * (r_all[i2] - 2.0 * r_all[i2 - w] + r_all[i2 - 2 * w])
            n2 = g**4 * (v_all[i2] + 4.0 * v_all[i2 - w] + v_all[i2 - 2 * w])
            lag2[has2] += _beyond_noise(d2 * d2, n2)
        self._n_out += tc.size
        keep = min(2 * w, r_all.size)
        self._back_rate = r_all[r_all.size - keep :].copy()
        self._back_var = v_all[v_all.size - keep :].copy()
        return np.asarray(np.sqrt(np.where(np.isfinite(lag2), lag2, 0.0)))

    def _integrate(
        self,
        tc: FloatArray,
        rate: FloatArray,
        noise_var: FloatArray,
        sys_sd: FloatArray,
        lag_sd: FloatArray,
        settled: NDArray[np.bool_],
        t_first: float,
    ) -> tuple[FloatArray, FloatArray]:
        """Angle and its variance: the trapezoidal integral of the settled rate outputs.

        The angle starts at the first settled output, as ``phi0`` plus that rate times the
        time since the first sample (the base is taken to turn steadily while the resonator
        settles: the rates read during the transient are not integrated). Before it the angle
        is that same extrapolation, with its variance :data:`NOT_PROVIDED`. The variance
        adds the noise of each rate as a random walk and the systematic part linearly.
        """
        cfg = self.config
        k = tc.size
        angle = np.empty(k)
        angle_var = np.full(k, NOT_PROVIDED)
        j = 0
        if self._last is None:
            idx = np.flatnonzero(settled & np.isfinite(rate))
            j = int(idx[0]) if idx.size else k
            angle[:j] = cfg.phi0 + rate[:j] * (tc[:j] - t_first)
            if j < k:
                lead = float(tc[j] - t_first)
                self._angle = cfg.phi0 + float(rate[j]) * lead
                self._var_rand = float(noise_var[j]) * lead * lead
                # (the start extrapolates that rate: its whole error, lag included)
                self._sd_sys = math.hypot(float(sys_sd[j]), float(lag_sd[j])) * lead
                self._last = (float(tc[j]), float(rate[j]))
                self._rate_start, self._var_start = float(rate[j]), float(noise_var[j])
                angle[j] = self._angle
                angle_var[j] = self._var_rand + self._sd_sys**2
                j += 1
        if self._last is None or j >= k:
            return angle, angle_var
        t_seg, r_seg = tc[j:], rate[j:]
        t_prev = np.concatenate([[self._last[0]], t_seg[:-1]])
        r_prev = np.concatenate([[self._last[1]], r_seg[:-1]])
        step = t_seg - t_prev
        angle[j:] = self._angle + np.cumsum(0.5 * step * (r_prev + r_seg))
        var_rand = self._var_rand + np.cumsum(step * step * noise_var[j:])
        sd_sys = self._sd_sys + np.cumsum(step * sys_sd[j:])
        # the lag's integral is −τ (Ω̂(t) − Ω̂(start)) (first-order lag): bounded, not summed
        tau = 2.0 / cfg.eps_min
        d = tau * (r_seg - self._rate_start)
        lag2 = np.maximum(d * d - tau * tau * (noise_var[j:] + self._var_start), 0.0)
        angle_var[j:] = var_rand + sd_sys * sd_sys + np.where(np.isfinite(lag2), lag2, 0.0)
        self._angle = float(angle[-1])
        self._var_rand = float(var_rand[-1])
        self._sd_sys = float(sd_sys[-1])
        self._last = (float(tc[-1]), float(rate[-1]))
        return angle, angle_var

    def invert(self, ratio: NDArray[np.complex128]) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Exact inversion of eq. (4) for complex ratios ``X/Y``.

        Returns
        -------
        rate, rate_phase, out_of_range
            The amplitude-based rate (branch chosen by the phase), the phase-based rate
            ``ε/(2 Re(Y/X))`` and a 0/1 array marking the upper branch or ρ > ρ_max.
        """
        cfg = self.config
        w = cfg.omega
        delta, eps, kappa = cfg.sense_model
        c0 = delta * delta + (eps * w) ** 2
        rho2 = (ratio * ratio.conjugate()).real
        bq = 2.0 * rho2 * delta + 4.0 * w * w
        cq = rho2 * c0
        if kappa != 0.0:
            # |R D + κ|² = 4ω² s (class docstring): R κ̄'s share of the linear coefficient,
            # and the constant |R D(0) + κ|² formed as one modulus (no cancellation below 0)
            bq = bq + 2.0 * (ratio * kappa.conjugate()).real
            r0 = ratio * complex(delta, eps * w) + kappa
            cq = (r0 * r0.conjugate()).real
        disc = bq * bq - 4.0 * rho2 * cq
        over = disc < 0.0
        sq = np.sqrt(np.maximum(disc, 0.0))
        # Small root in the cancellation-free form 2c/(b + sqrt(b² − 4ac)).
        s_lo = 2.0 * cq / (bq + sq)
        with np.errstate(divide="ignore", invalid="ignore"):
            s_hi = np.where(rho2 > 0.0, (bq + sq) / (2.0 * rho2), np.inf)
            lo, phase_lo = self._root(ratio, s_lo)
            hi, phase_hi = self._root(ratio, s_hi)
            miss_lo = self._misfit(ratio, s_lo, lo)
        # Both roots fit the modulus; the phase of (4) tells them apart: the upper one is
        # taken (and flagged, as is ρ beyond its maximum) where the phase-based rate read
        # at the lower root lies beyond the branch point, unless the lower root fits the
        # complex ratio to rounding. There the phase is rounding itself: a coupling κ makes
        # Ωz = 0 and one upper rate give the same ratio. (A misfit comparison alone would
        # follow the noise at rest, where the ratio's phase is random.)
        s_star = math.sqrt(c0)
        beyond = phase_lo * phase_lo > s_star
        upper = beyond & ~(miss_lo <= BRANCH_TIE) & ~over
        rate = np.where(upper, hi, lo)
        w_phase = np.where(upper, phase_hi, phase_lo)
        return rate, w_phase, (upper | over).astype(np.float64)

    def _denominator(self, s: FloatArray) -> NDArray[np.complex128]:
        """``D(s) = Δ − s + iεω`` of the sense row (:attr:`ForcedEstimatorConfig.sense_model`)."""
        delta, eps, _ = self.config.sense_model
        return np.asarray(delta - s + 1j * eps * self.config.omega, dtype=np.complex128)

    def _root(self, ratio: NDArray[np.complex128], s: FloatArray) -> tuple[FloatArray, FloatArray]:
        """A root ``s = Ωz²`` as a rate, and its phase-based rate.

        ``R' = R + κ/D(s) = 2iωΩz/D`` (``R`` itself for an isotropic resonator), so
        ``Re R'`` has the sign of Ωz and ``Re(1/R') = ε/(2Ωz)`` is the phase-based rate.
        """
        _, eps, kappa = self.config.sense_model
        r = ratio + kappa / self._denominator(s) if kappa != 0.0 else ratio
        rate = np.where(r.real >= 0.0, 1.0, -1.0) * np.sqrt(s)
        rho2 = (r * r.conjugate()).real
        re_yx = (r.conjugate()).real / np.where(rho2 > 0.0, rho2, np.nan)  # Re(1/R')
        return rate, np.where(rho2 > 0.0, eps / (2.0 * re_yx), 0.0)

    def _misfit(self, ratio: NDArray[np.complex128], s: FloatArray, rate: FloatArray) -> FloatArray:
        """The misfit ``|R D + κ − 2iωΩz|``, relative to the size of its terms.

        Zero, to rounding, at the root of noise-free data.
        """
        kappa, w = self.config.sense_model[2], self.config.omega
        d = self._denominator(s)
        size = np.abs(ratio) * np.abs(d) + abs(kappa) + 2.0 * w * np.abs(rate)
        miss = np.abs(ratio * d + kappa - 2j * w * rate) / np.where(size > 0.0, size, 1.0)
        return np.where(np.isnan(miss), np.inf, miss)  # (0 where every term is)

    def update(self, t: ArrayLike, state: ArrayLike, force: ArrayLike | None = None) -> Estimates:
        """Feed the next block; return the outputs of the intervals it completes.

        ``force`` is accepted for a uniform API and not used: only the drive frequency
        matters, because the ratio X/Y does not depend on the drive phase.
        """
        tt, ss, _ = as_block(t, state, force)
        self._grid.check(tt)
        n_new = tt.size
        if n_new == 0:
            return Estimates.empty()
        if self._t_first is None:
            self._t_first = float(tt[0])
        old = self._buf.shape[1]
        buf = np.empty((3, old + n_new))
        buf[:, :old] = self._buf
        buf[0, old:] = tt
        transpose_into(buf[1:3, old:], ss[:, :2])
        m = self.config.decimation
        k_all = buf.shape[1] // m
        per = max(1, CHUNK // m)
        parts = [
            self._intervals(buf[:, k0 * m : (k0 + min(per, k_all - k0)) * m])
            for k0 in range(0, k_all, per)
        ]
        self._buf = buf[:, k_all * m :].copy()
        if not parts:
            return Estimates.empty()
        return parts[0] if len(parts) == 1 else Estimates.concat(parts)

    def _intervals(self, rows: FloatArray) -> Estimates:
        """Estimate over whole intervals ``rows`` (t, x, y rows; a multiple of M samples)."""
        cfg = self.config
        m = cfg.decimation
        k = rows.shape[1] // m
        tv = rows[0].reshape(k, m)
        tc = 0.5 * (tv[:, 0] + tv[:, -1])
        p0, p1 = self._proj0, self._proj1
        gram = self._gram

        def demod(v: FloatArray) -> tuple[NDArray[np.complex128], FloatArray]:
            a = np.einsum("km,m->k", v, p0)
            b = np.einsum("km,m->k", v, p1)
            # Σ res² = Σ v² − cᵀ G c at the least-squares solution c = (a, b).
            fit = gram[0, 0] * a * a + 2.0 * gram[0, 1] * a * b + gram[1, 1] * b * b
            sse = np.maximum(np.einsum("km,km->k", v, v) - fit, 0.0)
            return a - 1j * b, sse / (m - 2) * self._coef_var

        big_x, var_x = demod(rows[1].reshape(k, m))
        big_y, var_y = demod(rows[2].reshape(k, m))
        ry = (big_y * big_y.conjugate()).real
        dead = ~(ry > 0.0)
        ratio = big_x / np.where(dead, 1.0, big_y)
        rate, w_phase, out = self.invert(ratio)

        # Residual-based variance, propagated to first order through the inversion of (4):
        # dΩ/dρ = Q^{3/2} / (2ω (Δ² + ε²ω² − Ω⁴)), Q = (Δ − Ω²)² + ε²ω².
        w = cfg.omega
        delta, eps, _ = cfg.sense_model  # (κ's share of the slope neglected: κ ≪ εω)
        s2 = rate * rate
        qd = (delta - s2) ** 2 + (eps * w) ** 2
        den = np.maximum(np.abs(delta * delta + (eps * w) ** 2 - s2 * s2), 1e-300)
        slope = qd**1.5 / (2.0 * w * den)
        rho2 = (ratio * ratio.conjugate()).real
        rx2 = (big_x * big_x.conjugate()).real
        rel = var_y / np.where(dead, 1.0, ry) + var_x / np.where(rx2 > 0.0, rx2, np.inf)
        noise_var = slope * slope * rho2 * rel
        # What noise does not explain: the start's transient, mismatch·(1 + u) e^{−u} of the
        # steady amplitudes (a rate error of that relative size, on the rate itself and on
        # the ratio's ε/2 per unit ρ), the disagreement of the amplitude and phase inversions
        # (large while a transient lasts), and a floor from the numerical error.
        t_first = float(self._t_first) if self._t_first is not None else float(tc[0])
        size = np.abs(rate) + 0.5 * eps
        u = 0.5 * cfg.eps_min * (tc - t_first)
        sys_sd = np.sqrt(
            (cfg.mismatch * transient_envelope(u) * size) ** 2
            + (rate - w_phase) ** 2
            + (FORCED_FLOOR * size) ** 2
        )
        first = self._n_out == 0
        lag_sd = self._lag(tc, rate, noise_var)
        rate_var = noise_var + sys_sd * sys_sd + lag_sd * lag_sd
        # thermal: the in-phase share of the sense envelope's wander δX, δΩ = slope δX/|Y|
        # (the drive's δY moves the ratio by ρ δY/|Y|, ρ ≪ 1: neglected)
        thermal_s = np.zeros(k)
        if cfg.thermal_var > 0.0:
            thermal_s = slope * slope * cfg.thermal_var / np.where(dead, np.inf, ry)
            since = np.maximum(tc - t_first, 0.0)
            rate_var = rate_var - thermal_s * np.expm1(-cfg.eps_min * since)
        settled = tc - t_first >= cfg.settling_time
        # The stream's first output has no earlier one to show the rate changing: its
        # bandwidth lag (up to τ|Ω̇z|) cannot be bounded from the data, so it is not
        # provided (REP 145), and the angle starts at the next settled output.
        provided = settled.copy()
        if first:
            provided[0] = False
        rate = np.where(dead, np.nan, rate)
        rate_var = np.where(dead, np.nan, np.where(provided, rate_var, NOT_PROVIDED))
        angle, angle_var = self._integrate(tc, rate, noise_var, sys_sd, lag_sd, provided, t_first)
        if cfg.thermal_var > 0.0:
            th = thermal_angle_var(thermal_s, 0.5 * cfg.eps_min, tc - t_first)
            angle_var = np.where(angle_var == NOT_PROVIDED, angle_var, angle_var + th)

        flags = np.zeros(k, dtype=np.uint8)
        flags[dead] |= np.uint8(Flag.ILL_CONDITIONED)
        flags[out > 0.0] |= np.uint8(Flag.OUT_OF_RANGE)
        flags[~settled] |= np.uint8(Flag.UNSETTLED)
        return Estimates(
            t=tc,
            rate=rate,
            angle=angle,
            rate_var=rate_var,
            angle_var=angle_var,
            flags=flags,
        )
