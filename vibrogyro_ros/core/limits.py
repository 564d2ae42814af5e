r"""Theoretical noise limits of the vibratory gyroscope: thermomechanical ARW and Cramér–Rao bounds.

Conventions
-----------
* Angle random walk N (rad/√s) is the IEEE Std 952 coefficient: the Allan deviation of a
  white rate noise is ``σ(τ) = N/√τ``, and N² is the **two-sided** PSD of the rate noise
  ((rad/s)²/Hz): the mean of the rate over τ has variance ``N²/τ``, the Allan variance
  ``½ E[(ȳ₂ − ȳ₁)²] = N²/τ``. In customary units ``N [°/√h] = N [rad/√s] · (180/π) · 60``.
* Noise densities of the pick-offs are two-sided too (:mod:`vibrogyro_ros.core.noise`):
  per-sample ``σ = n/√dt``.
* Thermal force noise (fluctuation–dissipation): a viscous force ``r v`` comes with a
  random force of **one-sided** PSD ``4 k_B T r``; per unit mass, with ``ε = r/m``, the
  one-sided PSD is ``S_f = 4 k_B T ε / m`` (two-sided ``2 k_B T ε/m``), on each axis.

Derivation of the thermomechanical ARW (open loop, mode matched, forced mode (3)–(5))
------------------------------------------------------------------------------------
y is driven at ω = ωn to the displacement amplitude A, ``y = A cos ωt``. The Coriolis force
on x is ``2 Ωz ẏ = −2 Ωz A ω sin ωt``: a sinusoid of amplitude ``F_c = 2 A ω Ωz`` in a known
phase. The x thermal force noise ``f_x(t)`` enters the x equation at the *same point* as the
Coriolis force, so the resonator filters both alike and the rate error at low frequency is
the Coriolis-phase component of ``f_x`` divided by ``2 A ω``. Write the narrow-band part of
``f_x`` near ω as ``f_x = a(t) cos ωt − b(t) sin ωt``; for a white ``f_x`` of one-sided PSD
``S_f``, each quadrature (a, b) is a baseband white noise of **two-sided** PSD ``S_f``
(check: ``var f_x = ½(var a + var b) = var a``, and ``a`` fills the band ±B/2 that ``f_x``
fills at ω ± B/2). The rate error ``b/(2Aω)`` therefore has the two-sided PSD

.. math:: N^2 = \frac{S_f}{4 A^2 \omega^2} = \frac{4 k_B T \varepsilon / m}{4 A^2 \omega^2}
          = \frac{k_B T\,\varepsilon}{m A^2 \omega^2} = \frac{k_B T}{m A^2 \omega Q},
          \qquad Q = \omega/\varepsilon ,

i.e. ``N = sqrt(k_B T / (m A² ω Q))`` rad/√s, the issue's formula, as an Allan deviation
at τ = 1 s. The factor trap: using the one-sided ``S_f`` as if it were the two-sided level of
the quadratures (or reading N as a one-sided density) gives a result off by √2.
Exact version of the same argument (any Q): the long average of the demodulated x
picks the x PSD at ω, ``S_x(ω) = S_f |H(ω)|² = S_f/(εω)²``, and the signal is
``2 Ωz A/ε``: the same N. The y thermal noise does not enter at low frequency: it moves Y,
and through the Coriolis coupling X by ``R·δY``, so the ratio X/Y the estimator inverts
is unchanged.

Time scale: the sense envelope is a first-order lag of time constant ``T_c = 2/ε``
(:func:`thermal_correlation_time`), so the rate noise is exponentially correlated
(Gauss–Markov) with white level N²; its Allan variance is (IEEE Std 952 Annex C)

.. math:: \sigma^2(\tau) = \frac{N^2}{\tau}\left[1 - \frac{T_c}{2\tau}
          \left(3 - 4 e^{-\tau/T_c} + e^{-2\tau/T_c}\right)\right]

(:func:`adev_thermal`), → ``N/√τ`` for τ ≫ T_c. For τ ≪ T_c the curve rises as √τ: an
open-loop high-Q gyro shows its thermal ARW only beyond ``2Q/ω``. Numerically checked in
``test/core/test_limits.py`` (this formula against the PSD integral; and the propagator's
thermal noise through the forced estimator and :mod:`vibrogyro_ros.core.allan` against
:func:`thermal_arw`).

Cramér–Rao bounds for pick-off-noise-limited estimation
------------------------------------------------------
*Forced mode* (:func:`forced_crb_arw`): over a record of n samples the demodulated complex
amplitudes X, Y of x and y have circular Gaussian errors of variance ``2σ²/n`` per real
component (least-squares fit of ``a cos + b sin``). The steady state (4) is ``X = R(Ωz) Y``,
``R = 2iωΩz / (Δ − Ωz² + iεω)``, ``Δ = ωn² − ω²``. Linearising ``X − R Y`` (noise
``n_x − R n_y``, sensitivity ``−R' Y``) gives the Fisher information ``|R'|² |Y|² /
(2 (σ_x² + |R|² σ_y²)/n)`` and, per unit time, the ARW bound

.. math:: N_{CRB}^2 = \frac{2 (n_x^2 + |R|^2 n_y^2)}{A^2 |R'(\Omega_z)|^2}, \qquad
          R' = \frac{2 i \omega (\Delta + \Omega_z^2 + i\varepsilon\omega)}
          {(\Delta - \Omega_z^2 + i\varepsilon\omega)^2},

→ ``ε n_x / (√2 A)`` at ω = ωn, small Ωz. This is the bound for estimators that use the
position pick-offs (as :class:`~vibrogyro_ros.core.estimators.ForcedOscillationEstimator`
does). Pick-off noise, unlike force noise, is white at every τ (it does not pass the
resonator), so ``σ(τ) = N_CRB/√τ`` from the first output on.

*Free mode, angle* (:func:`free_angle_crb`): the pattern (ellipse of semi-axes a ≥ b at
angle θ, phase γ, known ω) observed on whole periods with white noise σ_p on x, y and σ_v
on ẋ, ẏ. Per sample, the Fisher matrix of (θ, γ) averaged over a period is
``(1/σ_p² + ω²/σ_v²) [[(a²+b²)/2, ab], [ab, (a²+b²)/2]]`` (a and b decouple over whole
periods), hence

.. math:: \operatorname{var}\hat\theta \ge \frac{2 (a^2 + b^2)}{n (a^2 - b^2)^2
          (1/\sigma_p^2 + \omega^2/\sigma_v^2)},

``2/(n a² (1/σ_p² + ω²/σ_v²))`` for a line oscillation, infinite for a circle.

*Free mode, rate* (:func:`free_rate_crb`): the same pattern in a case frame turning at a
constant Ωz over the window, ``z = e^{−iΩz t} ζ(t)``, ``ż = e^{−iΩz t}(ζ̇ − iΩz ζ)``; the
5×5 Fisher matrix of (Ωz, θ, γ, a, b) is summed over the window's samples from the exact
analytic derivatives, and the bound is the (Ωz, Ωz) element of its inverse. The velocity
pick-offs carry Ωz instantly (``ż`` contains ``−iΩz z``: eq. (22)'s ``Ωz r² = h − H``),
the positions only through the pattern's turning.

Thermal limit of the free (whole-angle) mode
--------------------------------------------
*Free mode, thermal angle random walk* (:func:`free_thermal_angle_arw`). In the inertial
complex form ``q = x + iy``, ``q̈ + ε q̇ + ω² q = f`` with ``f = f_x + i f_y`` white of
two-sided PSD ``E|f|² = S_c = 2 · 2 k_B T ε/m`` (both axes). Writing ``q = P e^{iωt} + N e^{−iωt}``
(variation of constants, ε ≪ ω) gives ``Ṗ = f e^{−iωt}/(2iω)`` and ``Ṅ = −f e^{iωt}/(2iω)``:
P and N diffuse independently (their cross term oscillates at 2ω), each with
``E|dP|² = S_c dt/(4ω²)``, half of it across its phase. The ellipse of semi-axes a ≥ b at
angle θ has ``|P| = (a + b)/2``, ``|N| = (a − b)/2`` and ``2θ = arg P + arg N``, so

.. math:: \frac{\operatorname{var} d\theta}{dt} = \frac{S_c}{32 \omega^2}\left(
          \frac{4}{(a+b)^2} + \frac{4}{(a-b)^2}\right)
          = \frac{k_B T\,\varepsilon\,(a^2 + b^2)}{m\,\omega^2 (a^2 - b^2)^2},

a random walk of the pattern (and so of the measured base angle) with coefficient
``N_θ = sqrt(k_B T (a² + b²) / (m ω Q (a² − b²)²))`` rad/√s; for a line (b = 0) it is the
forced mode's ``sqrt(k_B T / (m A² ω Q))`` with A = a. The amplitudes decay as e^{−εt/2}, so
``N_θ`` grows as e^{εt/2} over a ring-down. Checked against the simulated thermal noise
through the free estimator in ``test/core/test_limits.py``. For the rate, the pattern angle is
``θ(t) = θ0 − ∫Ωz + W(t)`` with W a Brownian motion of variance rate ``N_θ²``; the maximum-
likelihood rate over a window T is the end-point difference of θ divided by T, of variance
``N_θ²/T``: the free mode's thermal rate limit is the ARW ``N_θ``, reached by differencing
successive angle outputs (eq. (22)'s h integrates the unknown thermal torque and drifts).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from vibrogyro_ros.core.allan import AllanResult, Term
from vibrogyro_ros.core.arrays import FloatArray
from vibrogyro_ros.core.params import BOLTZMANN, check_int

__all__ = [
    "BOLTZMANN",
    "DEG_PER_SQRT_H",
    "LimitComparison",
    "adev_thermal",
    "adev_white",
    "allan_ratio",
    "arw_to_deg_per_sqrt_h",
    "compare_with_limits",
    "forced_crb_arw",
    "free_angle_crb",
    "free_rate_crb",
    "free_thermal_angle_arw",
    "limits_deg_per_sqrt_h",
    "thermal_arw",
    "thermal_correlation_time",
    "thermal_force_psd",
]

#: Longest window :func:`free_rate_crb` takes (about 5 s of Fisher sums).
_MAX_WINDOW = 100_000_000
#: Samples per piece of those sums: (5, 5, piece) complex products, 6.5 MB.
_FISHER_PIECE = 1 << 14

#: One rad/√s in °/√h: (180/π) · √3600.
DEG_PER_SQRT_H = 180.0 / math.pi * 60.0


def _pos(name: str, value: float) -> float:
    v = float(value)
    if not (math.isfinite(v) and v > 0.0):
        raise ValueError(f"{name}: must be finite and > 0, got {value!r}")
    return v


def _nonneg(name: str, value: float) -> float:
    v = float(value)
    if not (math.isfinite(v) and v >= 0.0):
        raise ValueError(f"{name}: must be finite and >= 0, got {value!r}")
    return v


def _overflow(**inputs: float) -> ValueError:
    names = ", ".join(inputs)
    got = ", ".join(f"{k}={x!r}" for k, x in inputs.items())
    return ValueError(f"{names}: the limit is outside float64's range for these values ({got})")


def _representable(value: Callable[[], float], *, positive: bool = False, **inputs: float) -> float:
    """``value()``, or ``ValueError`` naming ``inputs`` when float64 cannot represent it.

    Each input is in range alone, but products of several can overflow or underflow
    (denormal masses, 1e200 amplitudes): the limit is then not a number to report. With
    ``positive``, an underflow to 0 counts too. Early returns for a limit that is infinite
    by its nature (a circle's angle) come before this.
    """
    try:
        v = float(value())
    except (ZeroDivisionError, OverflowError):
        v = math.nan
    if not math.isfinite(v) or (positive and v <= 0.0):
        raise _overflow(**inputs)
    return v


def _tau(tau: ArrayLike) -> FloatArray:
    t = np.asarray(tau, dtype=np.float64)
    if not np.all(np.isfinite(t) & (t > 0.0)):
        raise ValueError("tau: cluster times must be finite and > 0")
    return t


def _finite(values: FloatArray, **inputs: float) -> FloatArray:
    """``values``, or the :func:`_overflow` error naming ``inputs`` unless all finite."""
    if not np.all(np.isfinite(values)):
        raise _overflow(**inputs)
    return values


def limits_deg_per_sqrt_h(limits: Mapping[str, float]) -> dict[str, float]:
    """The thermal, Cramér–Rao and total ARW of ``limits`` in °/√h (``*_deg_per_sqrt_h``)."""
    return {
        f"{k}_deg_per_sqrt_h": arw_to_deg_per_sqrt_h(limits[k])
        for k in ("thermal_arw", "crb_arw", "total_arw")
    }


def arw_to_deg_per_sqrt_h(arw: float) -> float:
    """ARW in rad/√s → °/√h."""
    return float(arw) * DEG_PER_SQRT_H


def thermal_force_psd(*, temperature: float, mass: float, eps: float) -> float:
    """One-sided PSD ``4 k_B T ε / m`` of the thermal force per unit mass ((m/s²)²/Hz)."""
    t, e, m = _pos("temperature", temperature), _nonneg("eps", eps), _pos("mass", mass)
    # with damping, an underflow to 0 would switch the noise off without a word
    return _representable(
        lambda: 4.0 * BOLTZMANN * t * e / m, positive=e > 0.0, temperature=t, mass=m, eps=e
    )


def thermal_arw(
    *, temperature: float, mass: float, amplitude: float, omega: float, quality: float
) -> float:
    """Thermomechanical ARW ``N = sqrt(k_B T / (m A² ω Q))`` (rad/√s), see module docstring.

    Parameters
    ----------
    temperature
        T (K).
    mass
        Proof mass m (kg).
    amplitude
        Drive displacement amplitude A (m).
    omega
        Drive (= natural) frequency ω (rad/s).
    quality
        Q = ω/ε of the sense mode.
    """
    t = _pos("temperature", temperature)
    m = _pos("mass", mass)
    a = _pos("amplitude", amplitude)
    w = _pos("omega", omega)
    q = _pos("quality", quality)
    return _representable(
        lambda: math.sqrt(BOLTZMANN * t / (m * a * a * w * q)),
        positive=True,
        temperature=t,
        mass=m,
        amplitude=a,
        omega=w,
        quality=q,
    )


def free_thermal_angle_arw(
    *, temperature: float, mass: float, eps: float, omega: float, a: float, b: float = 0.0
) -> float:
    """Thermal random walk of a free pattern's angle, ``N_θ`` (rad/√s); module docstring.

    ``sqrt(k_B T ε (a² + b²) / (m ω² (a² − b²)²))`` for the pattern's current semi-axes
    ``a > b >= 0`` (m); ``inf`` for a circle.
    """
    t = _pos("temperature", temperature)
    m = _pos("mass", mass)
    e = _nonneg("eps", eps)
    w = _pos("omega", omega)
    aa = _pos("a", a)
    bb = _nonneg("b", b)
    if bb >= aa:
        return math.inf
    return _representable(
        lambda: math.sqrt(
            BOLTZMANN * t * e * (aa * aa + bb * bb) / (m * w * w * (aa * aa - bb * bb) ** 2)
        ),
        positive=e > 0.0,
        temperature=t,
        mass=m,
        eps=e,
        omega=w,
        a=aa,
        b=bb,
    )


def thermal_correlation_time(*, eps: float) -> float:
    """Time constant ``2/ε`` (s) of the sense envelope: the thermal rate noise's correlation."""
    e = _pos("eps", eps)
    return _representable(lambda: 2.0 / e, eps=e)


def adev_white(tau: ArrayLike, *, arw: float) -> FloatArray:
    """Allan deviation ``N/√τ`` of white rate noise (IEEE convention)."""
    t = _tau(tau)
    n = _nonneg("arw", arw)
    with np.errstate(over="ignore"):
        return _finite(np.asarray(n / np.sqrt(t), dtype=np.float64), arw=n)


def adev_thermal(tau: ArrayLike, *, arw: float, eps: float) -> FloatArray:
    """Allan deviation of the thermal rate noise: white level N² through the lag ``2/ε``.

    The exponentially correlated (Gauss–Markov) curve of the module docstring; it tends to
    ``N/√τ`` for ``τ ≫ 2/ε`` and to ``N √(τ/3) / T_c`` (a √τ rise) for ``τ ≪ 2/ε``.
    """
    tc = thermal_correlation_time(eps=eps)
    t = _tau(tau)
    n = _nonneg("arw", arw)
    u = t / tc
    # 1 − (3 − 4e^{−u} + e^{−2u})/(2u), by its series for small u (the difference cancels).
    with np.errstate(divide="ignore", invalid="ignore", over="ignore", under="ignore"):
        em = np.expm1(-u)
        bracket = 1.0 - (-4.0 * em + np.expm1(-2.0 * u)) / (2.0 * u)
        small = u * u * (1.0 / 3.0 - u / 4.0 + 7.0 * u * u / 60.0 - u**3 / 24.0)
        g = np.where(u < 1e-2, small, bracket)
        curve = np.asarray(n * np.sqrt(g / t), dtype=np.float64)
    return _finite(curve, arw=n, eps=float(eps))


def forced_crb_arw(
    *,
    omega_n: float,
    eps: float,
    amplitude: float,
    position_density: float,
    y_position_density: float | None = None,
    rate: float = 0.0,
    omega: float | None = None,
) -> float:
    """Cramér–Rao ARW bound (rad/√s) of the forced mode from the position pick-offs.

    Parameters
    ----------
    omega_n, eps
        Natural frequency (rad/s) and damping per unit mass (1/s).
    amplitude
        Displacement amplitude A of the driven (y) axis (m).
    position_density, y_position_density
        Two-sided white densities of the x and y pick-offs (m/√Hz); y defaults to x.
    rate
        The true Ωz (rad/s) about which the bound is evaluated.
    omega
        Drive frequency (default ωn).
    """
    wn = _pos("omega_n", omega_n)
    e = _pos("eps", eps)
    a = _pos("amplitude", amplitude)
    nx = _nonneg("position_density", position_density)
    ny = nx if y_position_density is None else _nonneg("y_position_density", y_position_density)
    w = wn if omega is None else _pos("omega", omega)
    r = float(rate)
    if not math.isfinite(r):
        raise ValueError(f"rate: must be finite, got {rate!r}")
    delta = wn * wn - w * w

    def bound() -> float:
        den = complex(delta - r * r, e * w)
        big_r = 2j * w * r / den
        big_r1 = 2j * w * complex(delta + r * r, e * w) / (den * den)
        return math.sqrt(2.0 * (nx * nx + abs(big_r) ** 2 * ny * ny) / (a * a * abs(big_r1) ** 2))

    return _representable(
        bound,
        positive=nx > 0.0 or ny > 0.0,
        omega_n=wn,
        eps=e,
        amplitude=a,
        position_density=nx,
        y_position_density=ny,
    )


def free_angle_crb(
    *,
    a: float,
    b: float,
    omega: float,
    n_samples: int,
    position_sigma: float,
    velocity_sigma: float = math.inf,
) -> float:
    """Cramér–Rao bound on the standard deviation (rad) of the pattern angle θ.

    Closed form for whole periods (module docstring). ``position_sigma`` and
    ``velocity_sigma`` are per-sample standard deviations (``inf``: channel not used).
    """
    aa = _pos("a", a)
    bb = _nonneg("b", b)
    if bb >= aa:
        return math.inf
    w = _pos("omega", omega)
    n = check_int("n_samples", n_samples, 1)
    sp = float(position_sigma)
    sv = float(velocity_sigma)
    if not (sp > 0.0 and sv > 0.0) or math.isnan(sp) or math.isnan(sv):
        raise ValueError("position_sigma: and velocity_sigma must be > 0 (inf = unused)")
    try:
        info = 1.0 / (sp * sp) + w * w / (sv * sv)
    except (ZeroDivisionError, OverflowError):
        raise _overflow(a=aa, b=bb, omega=w, position_sigma=sp, velocity_sigma=sv) from None
    if info == 0.0:
        return math.inf
    return _representable(
        lambda: math.sqrt(2.0 * (aa * aa + bb * bb) / (n * (aa * aa - bb * bb) ** 2 * info)),
        positive=True,
        a=aa,
        b=bb,
        omega=w,
        position_sigma=sp,
        velocity_sigma=sv,
    )


def _fisher_free(
    *,
    omega: float,
    a: float,
    b: float,
    theta: float,
    rate: float,
    t: FloatArray,
    position_sigma: float,
    velocity_sigma: float,
) -> FloatArray:
    """5×5 Fisher matrix of (Ωz, θ, γ, a, b) for the case-frame samples at times ``t``."""
    w = omega
    psi = w * t  # γ = 0 at t = 0 (the window centre)
    c, s = np.cos(psi), np.sin(psi)
    rot = np.exp(1j * theta)
    zeta = rot * (a * c + 1j * b * s)
    zeta_d = rot * w * (-a * s + 1j * b * c)
    zeta_dd = -w * w * zeta
    back = np.exp(-1j * rate * t)
    z = back * zeta
    zd = back * (zeta_d - 1j * rate * zeta)
    # Derivatives of (z, ż) with respect to each parameter.
    dz = np.empty((5, t.size), dtype=np.complex128)
    dzd = np.empty((5, t.size), dtype=np.complex128)
    dz[0] = -1j * t * z
    dzd[0] = -1j * t * zd - 1j * z
    dz[1] = 1j * z
    dzd[1] = 1j * zd
    dz[2] = back * zeta_d / w
    dzd[2] = back * (zeta_dd - 1j * rate * zeta_d) / w
    ua = rot * c
    ub = rot * 1j * s
    dz[3] = back * ua
    dzd[3] = back * (rot * (-w * s) - 1j * rate * ua)
    dz[4] = back * ub
    dzd[4] = back * (rot * (1j * w * c) - 1j * rate * ub)
    wp = 0.0 if math.isinf(position_sigma) else 1.0 / position_sigma**2
    wv = 0.0 if math.isinf(velocity_sigma) else 1.0 / velocity_sigma**2
    # Re(u v̄) sums the x and y channel products.
    fp = (dz[:, None, :] * dz.conj()[None, :, :]).real.sum(axis=-1)
    fv = (dzd[:, None, :] * dzd.conj()[None, :, :]).real.sum(axis=-1)
    return np.asarray(wp * fp + wv * fv, dtype=np.float64)


def free_rate_crb(
    *,
    omega: float,
    a: float,
    b: float,
    n_samples: int,
    dt: float,
    position_sigma: float,
    velocity_sigma: float,
    theta: float = 0.0,
    rate: float = 0.0,
) -> float:
    """Cramér–Rao bound on the standard deviation (rad/s) of a constant Ωz over one window.

    The window is ``n_samples`` samples ``dt`` apart, centred on t = 0; the pattern
    (a, b, θ, phase γ) is unknown, ω known; ``*_sigma`` are per-sample standard deviations
    (``inf``: channel not used). Numerical inverse of the exact 5×5 Fisher matrix.
    """
    w = _pos("omega", omega)
    aa = _pos("a", a)
    bb = _nonneg("b", b)
    step = _pos("dt", dt)
    n = check_int("n_samples", n_samples, 3, _MAX_WINDOW)
    sp, sv = float(position_sigma), float(velocity_sigma)
    if not (sp > 0.0 and sv > 0.0) or math.isnan(sp) or math.isnan(sv):
        raise ValueError("position_sigma: and velocity_sigma must be > 0 (inf = unused)")
    t = np.asarray((np.arange(n) - 0.5 * (n - 1)) * step, dtype=np.float64)
    inputs = {
        "omega": w,
        "a": aa,
        "b": bb,
        "dt": step,
        "position_sigma": sp,
        "velocity_sigma": sv,
    }
    try:
        # overflows are caught by the finiteness check below; the sums in pieces, so a
        # long window needs no (5, 5, n) temporaries
        with np.errstate(all="ignore"):
            fisher = sum(
                (
                    _fisher_free(
                        omega=w,
                        a=aa,
                        b=bb,
                        theta=float(theta),
                        rate=float(rate),
                        t=t[lo : lo + _FISHER_PIECE],
                        position_sigma=sp,
                        velocity_sigma=sv,
                    )
                    for lo in range(0, n, _FISHER_PIECE)
                ),
                np.zeros((5, 5)),
            )
    except (ZeroDivisionError, OverflowError):
        raise _overflow(**inputs) from None
    _finite(fisher, **inputs)
    try:
        cov = np.linalg.inv(fisher)
    except np.linalg.LinAlgError:
        return math.inf  # e.g. a circle: θ and γ cannot be told apart
    return float(math.sqrt(cov[0, 0])) if cov[0, 0] > 0.0 else math.inf


def allan_ratio(
    res: AllanResult,
    theory: ArrayLike,
    *,
    min_spans: float = 100.0,
    tau_min: float = 0.0,
    tau_max: float = math.inf,
) -> float:
    """Measured over theoretical Allan deviation, combined over the usable cluster times.

    Uses the points with ``tau_min <= τ <= tau_max`` and at least ``min_spans`` record
    lengths τ in the record (``T/τ >= min_spans``, so each point has ~1.5·T/τ degrees of
    freedom); returns ``sqrt(Σ w σ̂²/σ² / Σ w)`` with weights ``w = T/τ`` (each squared ratio
    is an unbiased estimate of 1 when the theory is right). NaN when no point qualifies.
    """
    th = np.asarray(theory, dtype=np.float64)
    if th.shape != res.tau.shape:
        raise ValueError(f"theory: needs one value per τ ({res.tau.size}), got {th.size}")
    total = res.n_samples * res.tau0
    ok = (res.tau >= tau_min) & (res.tau <= tau_max) & (total / res.tau >= min_spans) & (th > 0.0)
    if not np.any(ok):
        return math.nan
    w = total / res.tau[ok]
    r2 = (res.adev[ok] / th[ok]) ** 2
    return float(math.sqrt(float(np.sum(w * r2) / np.sum(w))))


@dataclass(frozen=True, kw_only=True)
class LimitComparison:
    """A forced-mode rate's Allan curve against its theory (:func:`compare_with_limits`)."""

    #: The theoretical Allan deviation at the curve's τ: thermal (first-order lag,
    #: :func:`adev_thermal`) and pick-off white (:func:`adev_white`) in root sum square.
    theory: FloatArray
    #: :func:`allan_ratio` of the curve over ``theory``; None without a limit or a usable τ.
    allan_ratio: float | None
    #: The measured ARW term over the theoretical curve's N on the same τ run; None where
    #: the curve has no ARW term or the theory is not white there.
    arw_ratio: float | None


def compare_with_limits(
    res: AllanResult, *, arw: Term | None, limits: Mapping[str, float], eps: float
) -> LimitComparison:
    """Compare an Allan curve (and its ARW term ``arw``) with the limits of its device.

    ``limits`` holds ``thermal_arw`` and ``crb_arw`` (rad/√s), as
    :meth:`~vibrogyro_ros.core.noise.ForcedExperiment.limits` gives them; ``eps`` is the
    damping that sets the thermal part's correlation time 2/ε.
    """
    thermal_arw, crb_arw = limits["thermal_arw"], limits["crb_arw"]
    thermal = (
        adev_thermal(res.tau, arw=thermal_arw, eps=eps)
        if thermal_arw > 0.0
        else np.zeros_like(res.tau)
    )
    theory = np.sqrt(thermal**2 + adev_white(res.tau, arw=crb_arw) ** 2)
    ratio = allan_ratio(res, theory) if np.any(theory > 0.0) else math.nan
    # The ARW term is read on the −1/2 run of the curve; compare it with the theoretical
    # curve's N over the same τ run (log-mean of σ√τ, as noise_terms fits it), not with the
    # white-region level: a high-Q device's thermal part is not white there.
    arw_ratio = None
    if arw is not None:
        run = (res.tau >= arw.tau_min) & (res.tau <= arw.tau_max) & (theory > 0.0)
        if int(np.sum(run)) >= 2:
            lt, ls = np.log(res.tau[run]), np.log(theory[run])
            slope = float((ls[-1] - ls[0]) / (lt[-1] - lt[0]))
            # Only where the theory itself is white there (a −1/2 run read off a √τ rise
            # is a statistical accident, not an ARW).
            if abs(slope + 0.5) <= 0.15:
                arw_ratio = arw.value / float(np.exp(np.mean(ls + 0.5 * lt)))
    return LimitComparison(
        theory=theory,
        allan_ratio=None if math.isnan(ratio) else ratio,
        arw_ratio=arw_ratio,
    )
