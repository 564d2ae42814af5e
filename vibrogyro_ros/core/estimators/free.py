"""Free (or known-forced) oscillation estimator, Bugrov (2005) §3–4: rate by eq. (22), angle by (8).

*Rate*, eq. (22) in its correct general form (digest §4)::

    Ωz = (h − H) / (x² + y²),   H = x ẏ − y ẋ,   h = H + Ωz (x² + y²)

``h`` is the inertial angular momentum per unit mass, ``h0 = x0 ẏ0 − y0 ẋ0 +
Ωz(0) r0²`` from the first sample and the configured ``omega_z0`` (default 0: base at rest
at the start; the simplified identity printed after (23) is a misprint). ``h`` is carried
through every known torque, ``dh/dt = x Fy − y Fx`` (drive) ``− (C v)``-torque (damping
on case-frame velocities; ``−ε H`` when isotropic) ``− k_xy (x² − y²) + (k_xx − k_yy) x
y`` (anisotropic suspension); that right-hand side needs no Ωz, so it is integrated by
an 8-point (8th-order) cumulative Newton–Cotes rule of the sampled integrand (3 samples
of look-ahead). Because ``r² → 0`` twice a period for a line oscillation, the rate is
never divided out sample by sample: over each output interval of ``decimation`` samples
a polynomial Ωz(t) of degree ``poly_degree`` is fitted by least squares to ``r_i²
Ωz(t_i) = h_i − H_i`` (the equation itself, weight ``r⁴`` on Ωz), and evaluated at the
interval's reference sample ``decimation // 2`` (the output time). Its residuals give
the noise part of ``rate_var`` (*Variances* below).

*Angle*, eq. (8) with atan2 at the reference sample, unwrapped on a sub-grid (at most a
quarter period apart; an integer turn count is carried between blocks, so any number of
turns is followed); base angle ``φ = phi0 − (θ − θ0)``, θ the pattern angle. The
velocities in (8) are the inertial ones, ``ẋ − Ωz y, ẏ + Ωz x``, with the fitted Ωz
(digest §3: removes the O(Ωz/ωn) error). With damping, (8) is generalised exactly for
the complex inertial form (digest §7) with a WKB factor: see
:meth:`FreeOscillationEstimator._pattern`. With ``angle_average`` the output is instead
the mean of (8) at every sample of the interval, each carried to the reference time by
that integral: the Cramér–Rao bound's scatter under white pick-off noise (docs/noise.md). With
``rate_fusion`` as well, the rate combines eq. (22)'s with the pattern's turning over
the interval (the slope of that fit), again at the bound.

*Reported, not hidden* (digest §7): :attr:`Flag.NEAR_CIRCULAR` when the pattern
ellipticity ``(a² − b²)/(a² + b²)`` is below ``min_ellipticity`` (θ ill-defined);
:attr:`Flag.IMPERFECT` on every output when the suspension or damping is anisotropic
(the pattern then drifts by up to ``FreeEstimatorConfig.drift_rate_bound`` rad/s and
(8) with the mean ωn carries an error); :attr:`Flag.LOCK_IN` when ``|Ωz|`` is below
``FreeEstimatorConfig.lock_in_rate = Δω/2`` (a frequency split locks the pattern).

*Rate steps with damping*: Ωz linear between samples (the propagator's convention)
kinks the damping torque at every rate step, and any polynomial rule across a kink
leaves a persistent offset in h (≈ 1e-2·ε·dt·ΔΩ·r²). ``kink_correction`` (default on)
integrates the Ωz-dependent part of the damping torque exactly for piecewise-linear
Ωz, from a first-pass h carried as a chain of its own (see
:meth:`FreeOscillationEstimator._kink_correction`).

*Variances* (they cover the actual error: ``vibrogyro bench consistency``, mean e²/σ²
0.6-1.1 under white pick-off noise, no output beyond 5σ, never 0). ``rate_var`` = the
fit's residual variance propagated to the value (floored at the rounding of g = h − H)
+ the variance of the carried h times the fit's exact lever on a constant δh: h0's noise
(the start window's mean of H: it offsets every later rate by δh0/r²), the random walk
that noise in H makes in h through the damping torque, and the numerical error of h
(what the kink correction changed, plus the rounding of its sum). That last part grows
as r² decays (e^{εt}): once its σ exceeds :attr:`FreeEstimatorConfig.rate_sigma_limit`
(1e-3·ω_min) the output is flagged :attr:`Flag.DECAYED` and its rate and angle variances
are :data:`NOT_PROVIDED`: eq. (22) cannot use so small an amplitude, the resonator must be
re-excited. ``angle_var`` = the noise of (8), read from the sub-grid angles' scatter about a
polynomial of the integral's degree and averaged over the intervals (relative to the
amplitude²; an interval 30× above is a misfit and counts alone), + θ0's noise, + the
fitted rate's error carried into (8) by the inertial velocities (½ ∂2θ/∂Ωz), + with
damping the pattern's non-adiabatic shifts ¼ εΔΩz/ωd² accumulated from the jumps of the
rate's slope, + a rounding floor. With ``angle_average`` the first term is the fit's own
variance. ``start_window`` averages h0 and θ0 over a still start, dividing their shares.

*Accuracy* (noise-free, 32 samples/period, decimation = half a period, degree 2,
profiles up to 5 % of ωn, sine plus steps; ``test/core/estimators/test_estimators_free.py``):
rate error / peak |Ωz| ≤ 2e-8 undamped; with damping on propagator data ≤ 4e-8 for
Q ≥ 300 and ≤ 1.4e-6 at Q = 100 (without the kink correction: 1.6e-5 at Q = 100,
3e-6 at Q = 300, 7e-7 at Q = 1000); on DOP853 data with a smooth sine ≤ 3e-8 at Q = 100
with the correction off (with it on, its second-order term ε Ω̈z dt²/12 gives 8e-7) —
except in the one output interval that contains a step (the polynomial cannot follow
it; its ``rate_var`` and ``angle_var`` rise by > 1e3 there). Angle ≤ 1e-10 rad after
ten turns undamped, ≤ 1e-7 rad with damping on smooth profiles.
*Known limits*: (i) with damping a sudden step also moves the pattern itself, by up to
~εΔΩ/ωn² rad (non-adiabatic change of σ² = ωd² − iεΩz; the DOP853 reference shows the
same): physics, not estimator error. (ii) Below ~32 samples/period the 8th-order rule
degrades (3e-6 of the peak at 16 samples/period, Q = 100). (iii) With damping and
noise, h random-walks (see *Noise*) and the amplitude decays: the free mode must be
re-excited eventually. (iv) At Q = 100 the noise-free residual grows as the amplitude
decays (the rate error is δh/r²): on propagator data ≤ 3e-8 of the peak over the first
20 s, 1.4e-6 at 60 s (sine plus steps, r² down 40×), and up to 4e-6 there for a sine
alone from a line start: the first-pass h of the kink correction drifts over ε t ≈ 4.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike
from scipy.signal import lfilter

from vibrogyro_ros.core.arrays import FloatArray
from vibrogyro_ros.core.estimators.common import (
    CHUNK,
    MAX_DECIMATION,
    Grid,
    as_block,
    check_params,
    damping_split,
    transpose_into,
)
from vibrogyro_ros.core.estimators.linalg import solve_spd
from vibrogyro_ros.core.estimators.quadrature import (
    CENTRED,
    CENTRED_FALLING,
    CENTRED_RISING,
    LOOK_BACK,
    START,
    START_FALLING,
    START_RISING,
    stencil,
)
from vibrogyro_ros.core.estimators.results import NOT_PROVIDED, Estimates, Flag
from vibrogyro_ros.core.params import ResonatorParams, check_finite, check_int

__all__ = ["FreeEstimatorConfig", "FreeOscillationEstimator"]

#: Samples needed beyond the last one used: the kink correction needs the first-pass h up to
#: 3 samples ahead, which needs the centred rule 4 samples further.
LOOK_AHEAD = 7
#: Relative rounding of the sums and products behind h, H and the angle (a few ulp): the
#: floor of every stated variance, so a noise-free output never claims zero error.
ROUNDING = 4.0 * 2.0**-52
#: Outputs over which the single-sample angle's noise variance is averaged (its per-interval
#: estimate has only a few degrees of freedom).
NOISE_MEMORY = 16.0
#: An interval's angle scatter this many times the running mean is a misfit, not noise.
OUTLIER = 30.0
#: Rows of the estimator's sample buffer.
BUFFER_ROWS = ("t", "x", "y", "vx", "vy", "fx", "fy")


@dataclass(frozen=True, kw_only=True)
class FreeEstimatorConfig:
    """Configuration of :class:`FreeOscillationEstimator`.

    Parameters
    ----------
    params
        The resonator (stiffness and damping per unit mass), assumed known; its torques are
        integrated into ``h``. Ωx, Ωy, W must be zero.
    dt
        Sample step (s); at least 8 samples per period. The 8th-order quadrature of ``h``
        wants >= 32 samples per period when the damping or drive torque is large.
    decimation
        Samples per output interval; must span at least half a resonance period (π/ω_min),
        so that a line oscillation never leaves a whole interval near the origin.
    omega_z0
        Ωz at the first sample (rad/s) — needed for ``h0``; default 0 (base at rest).
    phi0
        Base angle at the first sample (rad).
    poly_degree
        Degree (0–4) of the local polynomial model of Ωz(t) over an interval.
    min_ellipticity
        Threshold on ``(a² − b²)/(a² + b²)`` below which :attr:`Flag.NEAR_CIRCULAR` is set.
    start_window
        Samples at the start over which Ωz is known to stay ``omega_z0`` (base still). ``h0``
        and the reference pattern angle θ0 are averaged over them: with noisy samples a
        single-sample ``h0`` biases every later rate by ``δh0/r²`` (and θ0 every angle).
        Default 1: the exact single-sample definition. The first outputs wait for it.
    kink_correction
        Integrate the damping torque exactly for an Ωz that is linear between samples (the
        propagator's convention), which removes the h offset a rate step leaves with
        damping. For a rate that is smooth between samples it costs a second-order term
        ``ε Ω̈z dt²/12`` in dh/dt: switch it off for smooth data at heavy damping.
    angle_average
        The angle output from every sample of the interval instead of the reference sample
        alone: eq. (8) at each sample, carried to the reference time by the integral of the
        fitted Ωz polynomial, averaged (the least-squares angle at that time). With white
        pick-off noise its scatter is the Cramér–Rao bound's instead of 5–10× it; it costs
        eq. (8) at every sample, and the fitted polynomial must follow Ωz within the
        interval (an Ωz the degree cannot follow biases the mean, not the single sample).
        Default off: the paper's single-sample angle.
    rate_fusion
        With ``angle_average``: the rate output combines eq. (22)'s fitted rate with the
        rate of the pattern's turning within the interval (the slope of that angle fit,
        which measures the fitted rate's error), weighted by their variances. Under white
        pick-off noise its scatter is the Cramér–Rao bound's (eq. (22) alone: 3.3×), and the
        start offset δh0/r² shrinks with the weight. Isotropic suspension and damping only:
        otherwise the pattern drifts (digest §7) and its turning is not −Ωz.
    max_rate_sigma
        Rate standard deviation (rad/s) beyond which eq. (22) is no longer usable: the
        amplitude has decayed (the rate error is δh/r², r² ∝ e^{−εt}). Such outputs are
        flagged :attr:`Flag.DECAYED` and their rate and angle variances are
        :data:`NOT_PROVIDED`. Default ``1e-3·ω_min`` (:attr:`rate_sigma_limit`).
    """

    params: ResonatorParams
    dt: float
    decimation: int
    omega_z0: float = 0.0
    phi0: float = 0.0
    poly_degree: int = 2
    min_ellipticity: float = 1e-2
    start_window: int = 1
    kink_correction: bool = True
    angle_average: bool = False
    rate_fusion: bool = False
    max_rate_sigma: float | None = None

    def __post_init__(self) -> None:
        p = check_params(self.params)
        p.check_sample_step(self.dt, name="dt")
        check_int("poly_degree", self.poly_degree, 0)
        if self.poly_degree > 4:
            raise ValueError(f"poly_degree: must be <= 4, got {self.poly_degree!r}")
        m = check_int("decimation", self.decimation, self.poly_degree + 2, MAX_DECIMATION)
        half = math.pi / p.omega_min
        if m * self.dt < half * (1.0 - 1e-9):
            raise ValueError(
                f"decimation: {m} samples span {m * self.dt:.6g} s, less than half a period "
                f"{half:.6g} s (need >= {math.ceil(half / self.dt - 1e-9)})"
            )
        w0 = check_finite("omega_z0", self.omega_z0)
        if abs(w0) >= p.omega_min:
            raise ValueError(f"omega_z0: |Ωz(0)| must be below ω_min = {p.omega_min:.6g}")
        check_finite("phi0", self.phi0)
        e = check_finite("min_ellipticity", self.min_ellipticity)
        if not 0.0 <= e < 1.0:
            raise ValueError(f"min_ellipticity: must be in [0, 1), got {e!r}")
        check_int("start_window", self.start_window, 1)
        if not isinstance(self.kink_correction, bool):
            raise ValueError(f"kink_correction: must be a bool, got {self.kink_correction!r}")
        if not isinstance(self.angle_average, bool):
            raise ValueError(f"angle_average: must be a bool, got {self.angle_average!r}")
        if not isinstance(self.rate_fusion, bool):
            raise ValueError(f"rate_fusion: must be a bool, got {self.rate_fusion!r}")
        if self.max_rate_sigma is not None:
            lim = check_finite("max_rate_sigma", self.max_rate_sigma)
            if not lim > 0.0:
                raise ValueError(f"max_rate_sigma: must be > 0, got {lim!r}")
        if self.rate_fusion and not self.angle_average:
            raise ValueError("rate_fusion: needs angle_average (the angle fit it reads)")
        if self.rate_fusion and not (p.is_isotropic_stiffness and p.is_isotropic_damping):
            raise ValueError(
                "rate_fusion: needs an isotropic resonator (an anisotropic one makes the "
                "pattern drift, so its turning is not −Ωz)"
            )

    @property
    def rate_sigma_limit(self) -> float:
        """:attr:`max_rate_sigma`, or its default ``1e-3·ω_min`` (rad/s)."""
        if self.max_rate_sigma is not None:
            return float(self.max_rate_sigma)
        return 1e-3 * self.params.omega_min

    @property
    def lock_in_rate(self) -> float:
        """Half the frequency split Δω/2 (rad/s): below it the pattern can lock (digest §7)."""
        return 0.5 * (self.params.omega_max - self.params.omega_min)

    @property
    def drift_rate_bound(self) -> float:
        """Bound ¼|ε_x − ε_y| (rad/s) on the pattern drift caused by damping anisotropy."""
        return 0.25 * damping_split(self.params)


class FreeOscillationEstimator:
    """Rate by eq. (22) and angle by eq. (8) from free (or known-forced) oscillation.

    See the module docstring for the method. Outputs appear once ``decimation`` samples of
    an interval and 7 more (quadrature and kink-correction look-ahead) have arrived; the
    output time is the interval's sample ``decimation // 2``.
    """

    def __init__(self, config: FreeEstimatorConfig) -> None:
        if not isinstance(config, FreeEstimatorConfig):
            raise ValueError("config: must be a FreeEstimatorConfig")
        self.config = config
        p = config.params
        m = config.decimation
        self._ref = m // 2
        # Local time τ in half-interval units, 0 at the reference sample: well-scaled basis.
        half = 0.5 * m
        self._tau = (np.arange(m) - self._ref) / half
        self._tau_pow = [self._tau**j for j in range(2 * config.poly_degree + 1)]
        # The pattern angle is evaluated on a sub-grid that contains the reference sample,
        # at most a quarter period apart (safe unwrapping for |Ωz| < ωn/2), >= 4 per interval;
        # on every sample with angle_average, whose fit uses them all.
        quarter = int(0.25 * 2.0 * math.pi / p.omega_max / config.dt)
        # (and >= poly_degree + 6, so that the noise of (8) can be read from them: below)
        per = config.poly_degree + 6
        stride = 1 if config.angle_average else max(1, min(m // 4, m // per, quarter))
        self._pos = slice(self._ref % stride, m, stride)  # a view, not a copy
        self._iref = self._ref // stride
        self._tau_p = self._tau[self._pos]
        self._n_pos = self._tau_p.size
        # Residual maker of a polynomial of degree poly_degree + 1 in τ on the sub-grid (the
        # integral of the rate's): what is left of the angles is their noise alone.
        basis = np.stack([self._tau_p**j for j in range(config.poly_degree + 2)], axis=1)
        self._noise_dof = max(self._n_pos - basis.shape[1], 0)
        # kept as an orthonormal basis of its columns, (d+2, P): the P x P residual maker
        # itself would cost P^2 per interval and memory (8 GB at P = 32 000). Modified
        # Gram-Schmidt by products and pairwise sums, no BLAS/LAPACK: the same bits on every
        # machine's OpenBLAS kernel (the replay fixtures compare bits).
        ortho: list[FloatArray] = []
        for j in range(basis.shape[1]):
            v = basis[:, j].copy()
            for u in ortho:
                v -= (v * u).sum() * u
            v /= math.sqrt(float((v * v).sum()))
            ortho.append(v)
        self._ortho = np.stack(ortho)
        self._half_dt = half * config.dt
        eps = 0.5 * (p.c_xx + p.c_yy)
        self._half_eps = 0.5 * eps
        self._wd2 = p.omega_n**2 - 0.25 * eps * eps
        self._imperfect = not (p.is_isotropic_stiffness and p.is_isotropic_damping)
        damped = p.c_xx != 0.0 or p.c_yy != 0.0 or p.c_xy != 0.0
        self._kink = damped and config.kink_correction
        # Largest principal damping rate: the gain from noise in H to h.
        self._c_eff = 0.5 * (p.c_xx + p.c_yy) + 0.5 * damping_split(p)
        self.reset()

    def reset(self) -> None:
        """Forget the stream: the next sample is the start (``h0``, ``θ0``, ``phi0``)."""
        self._grid = Grid(self.config.dt)
        self._n = 0  # samples received
        self._s = 0  # global index of the first sample of the pending interval
        self._b = 0  # global index of the first buffered sample (s − min(3, s))
        self._buf = np.empty((len(BUFFER_ROWS), 0))  # rows t, x, y, vx, vy, fx, fy
        self._forced = False  # a force has been given (else its torque is skipped)
        self._h_s = 0.0  # h at global sample s
        self._h0_s = 0.0  # first-pass (uncorrected) h at global sample s
        self._h0_back = np.empty(0)  # first-pass h at the look-back samples before s
        self._var_h = 0.0  # variance of h: the start's h0, then noise through the damping torque
        self._var_theta0 = 0.0  # variance of the reference angle (of φ) from the start samples
        self._var_jump = 0.0  # variance of the pattern's non-adiabatic shifts so far
        self._rates_back = np.zeros(0)  # the last two finite rate outputs
        self._noise_ema: float | None = None  # running mean of the angle noise (× amplitude²)
        self._scale0 = 1.0  # amplitude² at the start
        self._theta_ref = 0.0  # 2θ at the first sample (wrapped)
        self._theta_last = 0.0  # wrapped 2θ at the last sub-grid sample before s
        self._turns = 0.0  # 2π turns of 2θ there (an integer, exact in a float)

    # -- per-sample quantities --
    def _torque(self, rows: FloatArray, big_h: FloatArray) -> FloatArray:
        """dh/dt: torque per unit mass of damping, suspension and drive (no Ωz needed)."""
        p = self.config.params
        x, y, vx, vy = rows[1], rows[2], rows[3], rows[4]
        if p.c_xx == p.c_yy and p.c_xy == 0.0:
            q = -p.c_xx * big_h  # isotropic: −ε H
        else:
            q = p.c_xx * y * vx - p.c_yy * x * vy - p.c_xy * (x * vx - y * vy)
        if self._forced:
            q = q + (x * rows[6] - y * rows[5])
        if p.k_xy != 0.0:
            q = q - p.k_xy * (x * x - y * y)
        if p.k_xx != p.k_yy:
            q = q + (p.k_xx - p.k_yy) * x * y
        return np.asarray(q)

    def _pattern(
        self,
        x: FloatArray,
        y: FloatArray,
        vx: FloatArray,
        vy: FloatArray,
        w: FloatArray,
        *,
        with_ellipticity: bool = False,
    ) -> tuple[FloatArray, FloatArray | None]:
        """Doubled pattern angle 2θ (wrapped) and ellipticity, eq. (8) generalised.

        In the inertial complex form (digest §7), ζ = e^{−εt/2} ψ with ψ̈ + σ² ψ = 0,
        σ² = ωd² − iεΩz(t). WKB: ψ = σ^{−1/2} (P e^{i∫σ} + N e^{−i∫σ}) with constant P, N,
        and the pattern's major axis is at ``2θ = arg(P N)``. From one sample, the local
        modes p, n (ψ = p + n, ψ̇ ≈ iσ(p − n)) give ``arg(p n) = arg(σ² z² + w²) − arg σ²``,
        ``w = ż + iΩz z + (ε/2) z`` (inertial, decay-free velocity), and ``arg(P N) =
        arg(p n) + arg σ``: so ``2θ = arg(σ² z² + w²) − ½ arg σ²``. Without the WKB factor
        a varying Ωz leaves an error ¼ εΔΩz/ωd² in θ. For ε = 0 this is exactly (8) with
        inertial velocities. Ellipticity ``(a² − b²)/(a² + b²) = |σ² z² + w²| / (|w|² +
        |σ²| r²)``.
        """
        he = self._half_eps
        ux = vx - w * y
        uy = vy + w * x
        if he != 0.0:
            ux = ux + he * x
            uy = uy + he * y
        a = self._wd2
        xx, xy2 = x * x - y * y, 2.0 * x * y
        num = a * xy2 + 2.0 * ux * uy
        den = a * xx + ux * ux - uy * uy
        if he != 0.0:
            b = 2.0 * he * w  # ε Ωz
            num = num - b * xx
            den = den + b * xy2
        theta2 = np.arctan2(num, den)
        if he != 0.0:
            # ½ arctan(b/a) by its series: b/a ≤ (ε/ωn)(|Ωz|/ωn), error (b/a)⁵/10.
            r = b / a
            theta2 = theta2 + 0.5 * r * (1.0 - r * r * (1.0 / 3.0 - 0.2 * r * r))
        if not with_ellipticity:
            return np.asarray(theta2), None
        mod = np.hypot(num, den)
        sig2 = np.hypot(a, 2.0 * he * w)  # |σ²|
        norm = ux * ux + uy * uy + sig2 * (x * x + y * y)
        ellip = mod / np.where(norm > 0.0, norm, 1.0)
        return np.asarray(theta2), np.asarray(ellip)

    def _smoothed(self, v: FloatArray) -> FloatArray:
        """Running mean of ``v`` over the last ~``NOISE_MEMORY`` outputs (carried on).

        An interval whose value exceeds ``OUTLIER`` times the mean so far is no noise (a rate
        step inside it): it keeps its own value and stays out of the mean.
        """
        a = 1.0 / NOISE_MEMORY
        if self._noise_ema is None:
            self._noise_ema = float(v[0])
        zi = [(1.0 - a) * self._noise_ema]
        first = lfilter([a], [1.0, a - 1.0], v, zi=zi)[0]
        before = np.concatenate([[self._noise_ema], first[:-1]])
        wild = v > OUTLIER * before
        if not np.any(wild):
            self._noise_ema = float(first[-1])
            return np.asarray(first)
        kept = np.where(wild, before, v)
        mean = lfilter([a], [1.0, a - 1.0], kept, zi=zi)[0]
        self._noise_ema = float(mean[-1])
        return np.asarray(np.where(wild, v, mean))

    def update(self, t: ArrayLike, state: ArrayLike, force: ArrayLike | None = None) -> Estimates:
        """Feed the next block; return the outputs of every interval completed by it.

        Parameters
        ----------
        t
            Sample times (N,), continuing the stream's uniform grid of step ``dt``.
        state
            Case-frame ``x, y, ẋ, ẏ`` (N, 4).
        force
            External force per unit mass (N, 2); ``None`` means zero.
        """
        tt, ss, ff = as_block(t, state, force)
        self._grid.check(tt)
        n_new = tt.shape[0]
        if n_new == 0:
            return Estimates.empty()
        cfg = self.config
        old = self._buf.shape[1]
        buf = np.empty((len(BUFFER_ROWS), old + n_new))
        buf[:, :old] = self._buf
        buf[0, old:] = tt
        transpose_into(buf[1:5, old:], ss)
        if ff is None or not np.any(ff):
            # A zero force adds exactly ±0 to the torque: skipping it changes no bit.
            buf[5:7, old:] = 0.0
        else:
            transpose_into(buf[5:7, old:], ff)
            self._forced = True
        self._buf = buf
        self._n += n_new

        m = cfg.decimation
        k_all = (self._n - LOOK_AHEAD - self._s) // m
        first = -(-cfg.start_window // m) if self._s == 0 else 1  # intervals h0 needs
        if k_all < first:
            return Estimates.empty()
        # Work through cache-sized chunks of whole intervals: the per-sample passes are
        # memory-bound on long blocks, and the result does not depend on the chunking.
        per = max(1, CHUNK // m)
        parts = []
        b = self._b
        k0 = 0
        while k0 < k_all:
            kc = min(max(per, first), k_all - k0)
            parts.append(self._intervals(buf, b, kc))
            k0 += kc
            first = 1
        # Keep 3 samples of look-back for the centred rule.
        new_b = self._s - min(LOOK_BACK, self._s)
        self._buf = buf[:, new_b - b :].copy()
        self._b = new_b
        return parts[0] if len(parts) == 1 else Estimates.concat(parts)

    def _kink_correction(
        self,
        rows: FloatArray,
        big_h: FloatArray,
        r2_all: FloatArray,
        plain: FloatArray,
        s0: int,
        lb: int,
        n_use: int,
    ) -> tuple[FloatArray, FloatArray]:
        """Correct the damping-torque steps where Ωz(t) has kinks (rate steps, ramps).

        With v = u − Ωz J r (u the inertial velocity), the damping torque is smooth part
        ``+ Ωz B(r)``, ``B = c_xx y² + c_yy x² − 2 c_xy x y`` (isotropic: ε r²). Ωz is
        piecewise linear between samples (the propagator's convention), so its kinks make
        the sampled torque kink, and a polynomial rule across a kink errs by O(ε ΔΩ dt r²) —
        an offset in h that persists. Here ∫ Ωz B over each step is done exactly for linear
        Ωz, ``Ωz_i ∫(1−s)B + Ωz_{i+1} ∫ s B`` (B by the same smooth rule), replacing the
        rule's ``Σ w_j Ωz B``. Ωz_i from the first-pass h: ``g/r²``, except where r² is
        below 1 % of its value 3 samples away (the mass passing the origin): there the
        least-squares value over the sample and its two neighbours (no division by r² → 0).
        Returns the correction of each step and the first-pass h at samples s0 .. s0+n_use+3.
        """
        p = self.config.params
        h0c = np.cumsum(np.concatenate([[self._h0_s], plain]))  # s0 .. s0+n_use+3
        h0 = np.concatenate([self._h0_back, h0c])  # lb .. s0+n_use+3
        nl = h0.size
        x, y = rows[1, :nl], rows[2, :nl]
        r2 = r2_all[:nl]
        g0 = h0 - big_h[:nl]
        # Ωz at the step ends s0 .. s0+n_use (local o .. o+n_use): g/r² unless r² is small
        # against the samples two steps away (the mass passing the origin), then the
        # least-squares value over the sample and its two neighbours.
        o = s0 - lb
        sel = slice(o, o + n_use + 1)
        r2s, g0s = r2[sel], g0[sel]
        # r² is smooth: its maximum over the samples ±3 away is at an end of the window.
        near = np.maximum(r2s, r2[o + 3 : o + n_use + 4])
        lo3 = max(o - 3, 0)
        near[lo3 - (o - 3) :] = np.maximum(near[lo3 - (o - 3) :], r2[lo3 : o + n_use - 2])
        direct = r2s >= 1e-2 * near
        w_end = g0s / np.where(direct, r2s, 1.0)
        if not np.all(direct):
            r2g, r4 = r2 * g0, r2 * r2
            lo_ = max(o - 1, 0)
            pad = lo_ - (o - 1)  # 1 at the stream start (no sample before 0)
            num = r2g[sel].copy()
            den = r4[sel].copy()
            num[pad:] += r2g[lo_ : o + n_use]
            den[pad:] += r4[lo_ : o + n_use]
            num += r2g[o + 1 : o + n_use + 2]
            den += r4[o + 1 : o + n_use + 2]
            w_end = np.where(direct, w_end, num / np.where(den > 0.0, den, 1.0))
        if p.c_xx == p.c_yy and p.c_xy == 0.0:
            bv, eg, scale = r2, g0, p.c_xx  # B = ε r², Ωz B = ε g
        else:
            bv = p.c_xx * y * y + p.c_yy * x * x - 2.0 * p.c_xy * x * y
            eg = g0 * (bv / np.where(r2 > 0.0, r2, 1.0))
            scale = 1.0
        ba = stencil(bv, lb, s0, n_use, CENTRED_FALLING, START_FALLING)  # ∫ (1 − s) B
        bb = stencil(bv, lb, s0, n_use, CENTRED_RISING, START_RISING)  # ∫ s B
        ew = stencil(eg, lb, s0, n_use, CENTRED, START)  # the rule's Σ w Ωz B
        corr = (self.config.dt * scale) * (w_end[:-1] * ba + w_end[1:] * bb - ew)
        # Carry the first-pass chain: its value at the next start and 3 samples before it.
        nxt = s0 + n_use
        self._h0_s = float(h0c[n_use])
        self._h0_back = h0[nxt - min(LOOK_BACK, nxt) - lb : nxt - lb].copy()
        return corr, h0c

    def _start(self, rows: FloatArray, big_h: FloatArray, inc: FloatArray) -> None:
        """Set h0 and θ0 from the first ``start_window`` samples (Ωz = omega_z0 there)."""
        cfg = self.config
        n0, w0 = cfg.start_window, cfg.omega_z0
        x, y, vx, vy = rows[1, :n0], rows[2, :n0], rows[3, :n0], rows[4, :n0]
        # h_i − ∫_0^{t_i} q = h0 for every i: h_i = H_i + Ωz(0) r_i² while the base is still.
        drift = np.cumsum(np.concatenate([[0.0], inc[: n0 - 1]]))
        self._h_s = float(np.mean(big_h[:n0] + w0 * (x * x + y * y) - drift))
        self._h0_s = self._h_s
        # The pattern turns at −Ωz(0) in the case frame: undo that before averaging 2θ.
        th, _ = self._pattern(x, y, vx, vy, np.full(n0, w0))
        th0 = float(th[0])
        lag = 2.0 * w0 * cfg.dt * np.arange(n0)
        self._theta_ref = float(np.mean(np.unwrap(th) + lag))
        self._theta_last = th0

    def _intervals(self, buf: FloatArray, b: int, k: int) -> Estimates:
        """Estimate over the next k intervals (buffer ``buf`` starts at global sample b)."""
        cfg = self.config
        m = cfg.decimation
        s0 = self._s
        n_use = k * m
        lb = s0 - min(LOOK_BACK, s0)  # look-back start (global)
        hi = s0 + n_use + LOOK_AHEAD  # exclusive global end of the samples the steps need
        rows = buf[:, lb - b : hi - b]
        big_h = rows[1] * rows[4] - rows[2] * rows[3]  # H = x ẏ − y ẋ, eq. (19)
        r2_all = rows[1] * rows[1] + rows[2] * rows[2]
        q = self._torque(rows, big_h)
        dt = cfg.dt

        # First pass: steps of ∫q by the 8th-order rule, 3 steps beyond the interval, as a
        # chain of its own (carried between calls, so it is the same however cut).
        plain = dt * stencil(q, lb, s0, n_use + 3, CENTRED, START)
        if s0 == 0:
            self._start(rows, big_h, plain)
        inc = plain[:n_use]
        h_plain: FloatArray | None = None
        if self._kink:
            corr, h_plain = self._kink_correction(rows, big_h, r2_all, plain, s0, lb, n_use)
            inc = inc + corr
        h_all = np.cumsum(np.concatenate([[self._h_s], inc]))

        lo = s0 - lb
        sl = slice(lo, lo + n_use)
        r2 = r2_all[sl].reshape(k, m)
        g = h_all[:-1].reshape(k, m) - big_h[sl].reshape(k, m)  # = r² Ωz, eq. (22)

        # Weighted least squares of r² p(τ) = g over each interval, via normal equations.
        d = cfg.poly_degree
        # One fused product-and-sum per moment ('km,m->k' reduces row by row, so the result
        # does not depend on the batch; a BLAS matmul would, in the last bit).
        w4 = r2 * r2
        wg = r2 * g
        mom = np.empty((k, 2 * d + 1))
        rhs = np.empty((k, d + 1, 3))
        for j in range(2 * d + 1):
            mom[:, j] = np.einsum("km,m->k", w4, self._tau_pow[j])
        for j in range(d + 1):
            rhs[:, j, 0] = np.einsum("km,m->k", wg, self._tau_pow[j])
            # (a constant offset δh in g = r² Ωz moves the fit by the solution for r²)
            rhs[:, j, 2] = np.einsum("km,m->k", r2, self._tau_pow[j])
        gg = np.einsum("km,km->k", g, g)
        idx = np.arange(d + 1)
        normal = mom[:, idx[:, None] + idx[None, :]]  # Hankel (K, d+1, d+1)
        # Sub-grid samples laid out (P, K): the long axis innermost for every pass.
        pos = self._pos

        def sub(row: int) -> FloatArray:
            return np.ascontiguousarray(rows[row, sl].reshape(k, m)[:, pos].T)

        xp, yp, vxp, vyp = sub(1), sub(2), sub(3), sub(4)
        # (a row reduction of (K, P): the same last bit however the stream is cut)
        energy = xp * xp + yp * yp + (vxp * vxp + vyp * vyp) / self._wd2
        scale = np.ascontiguousarray(energy.T).mean(axis=1)
        ill = ~(mom[:, 0] > 1e-8 * m * scale * scale)
        normal[ill] = np.eye(d + 1)
        rhs[ill, :, 0] = 0.0
        rhs[ill, :, 2] = 0.0
        rhs[:, :, 1] = 0.0
        rhs[:, 0, 1] = 1.0
        sol = solve_spd(normal, rhs)
        coef = np.ascontiguousarray(sol[:, :, 0].T)  # (d+1, K)
        # Σ res² = Σ g² − cᵀ b at the least-squares solution.
        sse = gg.copy()
        for j in range(d + 1):
            sse -= coef[j] * rhs[:, j, 0]
        sse = np.maximum(sse, 0.0)
        rate = coef[0].copy()
        # A noise-free fit's residual can cancel to exactly 0: its floor is the rounding of
        # g = h − H, differences of products of the samples (|x ẏ|, |y ẋ| ≤ ωd (r² + v²/ωd²)).
        g_scale = math.sqrt(self._wd2) * scale + abs(self._h_s)
        sigma2 = np.maximum(sse / (m - d - 1), (ROUNDING * g_scale) ** 2)
        rate_var = sigma2 * sol[:, 0, 1]
        if s0 == 0:
            # h0 is the mean of H over the start window: its noise offsets every later rate
            # by δh0/r² (no averaging over outputs), so it enters var_h from the start.
            self._var_h = float(sigma2[0]) / cfg.start_window
        lever = sol[:, 0, 2]  # δΩz(ref) per unit δh
        # The numerical error of the carried h: bounded by what the kink correction changed
        # (the first-pass chain's error is of that size; the corrected one's is smaller), and
        # the rounding of its sum. It moves the rate by δh/r², which grows as r² decays.
        dh_num = (
            ROUNDING
            * np.sqrt(float(s0 // m + 1) + np.arange(k))
            * np.abs(h_all[:-1].reshape(k, m)).max(axis=1)
        )
        if h_plain is not None:
            dh_num = dh_num + np.abs(h_all[:-1] - h_plain[:n_use]).reshape(k, m).max(axis=1)
        num_var = (dh_num * lever) ** 2
        if self._c_eff > 0.0:
            # Noise in H is integrated into h by the damping torque: a random walk of
            # variance (c dt)² Σ σ_H² (σ_H² ≈ the fit's residual variance), which moves the
            # rate by δh Σr²/Σr⁴ and does not average out.
            step_var = (self._c_eff * cfg.dt) ** 2 * m * sigma2
            var_h = np.cumsum(np.concatenate([[self._var_h], step_var]))[1:]
            self._var_h = float(var_h[-1])
        else:
            var_h = np.full(k, self._var_h)
        carried_var = var_h * lever * lever + num_var  # δh/r²: grows as the amplitude decays
        rate_var = rate_var + carried_var
        rate[ill] = np.nan
        rate_var[ill] = np.nan

        # Fitted Ωz and its integral on the sub-grid (Horner), (P, K).
        tp = self._tau_p[:, None]
        w_p = np.repeat(coef[d][None, :], self._n_pos, axis=0)
        i_p = w_p / (d + 1)
        for j in range(d - 1, -1, -1):
            w_p = w_p * tp + coef[j]
            i_p = i_p * tp + coef[j] / (j + 1)
        i_p = i_p * (tp * self._half_dt)
        w_p[:, ill] = 0.0

        # Pattern angle, eq. (8), unwrapped (in time order) with an integer turn count.
        th2, _ = self._pattern(xp, yp, vxp, vyp, w_p)
        th = th2.T.reshape(-1)
        dth = np.diff(th, prepend=self._theta_last)
        turns = self._turns + np.cumsum(np.rint(dth * (-0.5 / np.pi)))
        th_u = th + (2.0 * np.pi) * turns
        self._theta_last = float(th[-1])
        self._turns = float(turns[-1])
        phi = np.ascontiguousarray(
            (cfg.phi0 - 0.5 * (th_u - self._theta_ref)).reshape(k, self._n_pos).T
        )
        ir = self._iref
        ares = np.ascontiguousarray((phi - phi[ir] - i_p).T)  # (K, P)
        # Each interval reduced as one contiguous row: numpy's axis-0 reduction adds rows in
        # order for several intervals but pairwise for one, which would change the last bit
        # with the block split; a row reduction is the same pairwise sum whatever the count.
        if cfg.angle_average:
            # Every sample's angle carried to the reference time; a line in τ through them
            # (the fitted rate's own error is a slope there, kept out of the angle and of
            # its scatter), read at the reference sample: the least-squares angle.
            tc = self._tau_p - self._tau_p.mean()
            stt = float(tc @ tc)
            mean = ares.mean(axis=1)
            slope = np.einsum("kp,p->k", ares, tc) / stt  # row by row: split-independent
            angle = phi[ir] + mean - slope * float(self._tau_p.mean())
            res = ares - mean[:, None] - slope[:, None] * tc[None, :]
            sigma2 = (res * res).sum(axis=1) / max(self._n_pos - 2, 1)
            angle_var = sigma2 * (1.0 / self._n_pos + float(self._tau_p.mean()) ** 2 / stt)
            if cfg.rate_fusion:
                # The slope is the fitted rate's error as the pattern's turning sees it
                # (per half-interval of τ): an independent rate estimate, combined with
                # eq. (22)'s by inverse variances (the two errors are nearly uncorrelated:
                # one is read from h, the other from the pattern's orientation).
                turn_var = sigma2 / stt / self._half_dt**2
                total = rate_var + turn_var
                valid = total > 0.0  # both 0 on noise-free data: equal weights
                safe = np.where(valid, total, 1.0)
                rate = rate + np.where(valid, rate_var / safe, 0.5) * (slope / self._half_dt)
                rate_var = np.where(valid, rate_var * turn_var / safe, 0.0)
                rate_var[ill] = np.nan
        else:
            # The noise of (8): the sub-grid angles' scatter about a polynomial of the
            # integral's degree (not about the fitted rate's integral, whose own noise would
            # count twice). Its few degrees of freedom are averaged over the intervals,
            # relative to the amplitude's square (which sets the noise of (8) for a given
            # pick-off noise).
            angle = phi[ir].copy()
            a0 = ares + i_p.T  # φ_i − φ_ref
            # (row by row, not a BLAS product: the same last bit however the stream is cut)
            # (products then numpy's pairwise sum along each row: the same bits whatever
            # the arrays' alignment and however the stream is cut, as the replay needs)
            res = a0.copy()
            for u in self._ortho:
                res -= (res * u).sum(axis=1)[:, None] * u
            dof = self._noise_dof
            raw = (res * res).sum(axis=1) / dof if dof else (ares * ares).sum(axis=1)
            level = self._smoothed(raw * scale)
            angle_var = level / np.where(scale > 0.0, scale, 1.0)
            if s0 == 0:
                self._scale0 = float(scale[0]) if scale[0] > 0.0 else 1.0
            # θ0's noise, at the start's amplitude, with the noise level known so far
            theta0_var = level / (self._scale0 * cfg.start_window)
            sigma2 = angle_var
        if cfg.angle_average:
            if s0 == 0:
                # θ0 is the mean over the start window: its noise offsets every later angle.
                self._var_theta0 = float(sigma2[0]) / cfg.start_window
            theta0_var = np.full(k, self._var_theta0)
        # The fitted Ωz enters (8) through the inertial velocities: its error moves the
        # angle by ½ ∂(2θ)/∂Ωz · δΩz (large once the amplitude has decayed).
        dw = 1e-6 * self.config.params.omega_n
        xi, yi, vxi, vyi, wi = xp[ir], yp[ir], vxp[ir], vyp[ir], w_p[ir]
        up, _ = self._pattern(xi, yi, vxi, vyi, wi + dw)
        dn, _ = self._pattern(xi, yi, vxi, vyi, wi - dw)
        gain = 0.5 * np.angle(np.exp(1j * (up - dn))) / (2.0 * dw)
        # With damping a sudden rate change moves the pattern itself by ¼ εΔΩz/ωd² (known
        # limit (i)): the jumps of the fitted rate's slope (second differences of the
        # outputs; a smooth profile makes them small) accumulate as a random walk.
        var_jump = np.zeros(k)
        if self._half_eps != 0.0:
            fin = np.where(ill, np.nan, rate)
            ext = np.concatenate([self._rates_back, fin])
            ok = np.isfinite(ext)
            ext = ext[ok] if not np.all(ok) else ext
            jump = np.zeros(k)
            if ext.size >= 3:
                d2 = np.abs(np.diff(ext, 2))
                jump[-min(k, d2.size) :] = d2[-min(k, d2.size) :]
            self._rates_back = ext[-2:].copy()
            c = 0.5 * self._half_eps / self._wd2  # ¼ ε / ωd²
            var_jump = np.cumsum(np.concatenate([[self._var_jump], (c * jump) ** 2]))[1:]
            self._var_jump = float(var_jump[-1])
        angle_var = (
            angle_var
            + var_jump
            + theta0_var
            + np.where(ill, 0.0, gain * gain * rate_var)
            + (ROUNDING * (1.0 + np.abs(angle))) ** 2
        )

        # Flags.
        _, ellip_or_none = self._pattern(
            xp[ir], yp[ir], vxp[ir], vyp[ir], w_p[ir], with_ellipticity=True
        )
        ellip = np.zeros(k) if ellip_or_none is None else ellip_or_none
        flags = np.zeros(k, dtype=np.uint8)
        flags[ill] |= np.uint8(Flag.ILL_CONDITIONED)
        flags[~(ellip >= cfg.min_ellipticity)] |= np.uint8(Flag.NEAR_CIRCULAR)
        # Amplitude decayed beyond what eq. (22) can use: say so, publish no precise number.
        # (the carried h's share: a step inside an interval raises the fit's share alone)
        decayed = ~ill & ~(carried_var <= cfg.rate_sigma_limit**2)
        flags[decayed] |= np.uint8(Flag.DECAYED)
        rate_var = np.where(decayed, NOT_PROVIDED, rate_var)
        angle_var = np.where(decayed, NOT_PROVIDED, angle_var)
        if self._imperfect:
            flags |= np.uint8(Flag.IMPERFECT)
            lock = cfg.lock_in_rate
            if lock > 0.0:
                flags[np.abs(rate) < lock] |= np.uint8(Flag.LOCK_IN)

        out = Estimates(
            t=rows[0, sl].reshape(k, m)[:, self._ref].copy(),
            rate=rate,
            angle=angle,
            rate_var=rate_var,
            angle_var=angle_var,
            flags=flags,
        )
        self._h_s = float(h_all[-1])
        self._s = s0 + n_use
        return out
