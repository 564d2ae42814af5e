"""Theoretical limits (core/limits.py) against independent computations and simulation.

* The Gauss–Markov Allan curve against the Allan-variance PSD integral (scipy quad).
* The free-mode closed-form angle bound against the numerically inverted Fisher matrix.
* The Allan round trips: the propagator's thermal force noise through
  the forced estimator and core/allan.py gives the derived thermomechanical ARW; pick-off
  noise gives the Cramér–Rao bound. Each with several fixed seeds; the stated confidence is
  a 99 % Student-t interval of the mean ratio over the seeds, which must lie inside
  [0.9, 1.1] (the issue's target), not only the point estimate.
* The free estimator can never beat the free-mode Cramér–Rao bounds.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats
from scipy.integrate import quad

from vibrogyro_ros.core import limits as lim
from vibrogyro_ros.core.allan import AllanResult, overlapping_adev
from vibrogyro_ros.core.noise import (
    ForcedExperiment,
    FreeExperiment,
    NoiseConfig,
    PickoffNoise,
    run_forced,
    run_free,
    simulate_record,
)
from vibrogyro_ros.core.params import BOLTZMANN, ResonatorParams

WN = 2.0 * math.pi  # model units: one period per second


def _ci99(r: np.ndarray) -> tuple[float, float]:
    half = stats.t.ppf(0.995, r.size - 1) * float(np.std(r, ddof=1)) / math.sqrt(r.size)
    return float(np.mean(r)) - half, float(np.mean(r)) + half


@pytest.mark.parametrize("tau", [0.01, 0.3, 1.0, 4.0, 40.0, 400.0])
def test_gauss_markov_allan_curve_is_the_psd_integral(tau: float) -> None:
    # σ²(τ) = 2 ∫ S₁(f) sin⁴(πfτ)/(πfτ)² df with the one-sided PSD of white noise of
    # two-sided level N² through a first-order lag of time constant T_c.
    eps, n = 0.5, 2.0
    tc = 2.0 / eps

    def integrand(f: float) -> float:
        s1 = 2.0 * n * n / (1.0 + (2.0 * math.pi * f * tc) ** 2)
        x = math.pi * f * tau
        return s1 * math.sin(x) ** 4 / x**2

    var = 2.0 * quad(integrand, 0.0, np.inf, limit=5000)[0]
    assert float(lim.adev_thermal(tau, arw=n, eps=eps)) == pytest.approx(math.sqrt(var), rel=1e-6)


def test_gauss_markov_curve_limits() -> None:
    # White for τ ≫ T_c, a √τ rise N √(τ/3)/T_c for τ ≪ T_c (series branch of the code).
    eps, n = 2.0, 3.0
    tc = 2.0 / eps
    assert float(lim.adev_thermal(1e6, arw=n, eps=eps)) == pytest.approx(n / 1e3, rel=2e-6)
    for tau in (1e-6, 1e-4, 5e-3):
        small = n * math.sqrt(tau / 3.0) / tc
        assert float(lim.adev_thermal(tau, arw=n, eps=eps)) == pytest.approx(small, rel=tau)


def test_thermal_arw_customary_units() -> None:
    # 1 rad/√s = (180/π)·60 °/√h; k_B is the exact SI value.
    assert lim.arw_to_deg_per_sqrt_h(1.0) == pytest.approx(3437.746770784939)
    assert BOLTZMANN == 1.380649e-23


@pytest.mark.parametrize(("a", "b"), [(1.0, 0.0), (1.0, 0.4), (2.0, 1.5)])
def test_free_angle_bound_closed_form_equals_inverted_fisher(a: float, b: float) -> None:
    # Whole periods: the closed form of the docstring against the exact Fisher matrix of
    # (θ, γ, a, b) (Ωz known = 0) summed over the samples and inverted numerically.
    dt, n = 1.0 / 32.0, 96
    t = (np.arange(n) - 0.5 * (n - 1)) * dt
    fisher = lim._fisher_free(
        omega=WN, a=a, b=b, theta=0.7, rate=0.0, t=t, position_sigma=0.01, velocity_sigma=0.05
    )
    numeric = math.sqrt(np.linalg.inv(fisher[1:, 1:])[0, 0])
    closed = lim.free_angle_crb(
        a=a, b=b, omega=WN, n_samples=n, position_sigma=0.01, velocity_sigma=0.05
    )
    assert closed == pytest.approx(numeric, rel=1e-9)


def test_forced_crb_small_rate_limit() -> None:
    # At ω = ωn and Ωz → 0 the bound is ε n_x / (√2 A) (docstring), and it grows with the y
    # noise by the factor sqrt(1 + |R|²) where |R| = 2Ωz/ε for small Ωz.
    eps, amp, nx = 0.3, 0.5, 1e-3
    b0 = lim.forced_crb_arw(omega_n=WN, eps=eps, amplitude=amp, position_density=nx, rate=1e-9)
    assert b0 == pytest.approx(eps * nx / (math.sqrt(2.0) * amp), rel=1e-12)
    # At Ωz = 0.1 ε the factor is 1.0198 and |R| departs from 2Ωz/ε by ~4e-7 relative.
    rate = 0.1 * eps
    b1 = lim.forced_crb_arw(omega_n=WN, eps=eps, amplitude=amp, position_density=nx, rate=rate)
    assert b1 == pytest.approx(b0 * math.sqrt(1.0 + (2.0 * rate / eps) ** 2), rel=2e-6)


# --- allan_ratio, on curves built by hand --------------------------------------------------


def _curve(tau: list[float], adev: list[float], *, n_samples: int, tau0: float) -> AllanResult:
    """An Allan curve with the given points (bounds and EDF play no part in allan_ratio)."""
    a = np.asarray(adev, dtype=np.float64)
    return AllanResult(
        tau=np.asarray(tau, dtype=np.float64), adev=a, lo=0.9 * a, hi=1.1 * a,
        edf=np.full(a.size, 10.0), n_samples=n_samples, tau0=tau0, confidence=0.683,
    )  # fmt: skip


def test_allan_ratio_of_a_constant_ratio_leaves_out_the_short_spans() -> None:
    # A record of T = 1000 × 0.5 s = 500 s; measured = 1.3 × theory at τ = 0.5 … 4 s
    # (T/τ = 1000 … 125 ≥ 100 spans), and 5 × theory at τ = 8 s (T/τ = 62.5 < 100): that
    # point must not count, so the result is 1.3 exactly. (Including it gives 1.5627.)
    tau = [0.5, 1.0, 2.0, 4.0, 8.0]
    theory = [2.0 / math.sqrt(t) for t in tau]
    adev = [1.3 * th for th in theory[:4]] + [5.0 * theory[4]]
    res = _curve(tau, adev, n_samples=1000, tau0=0.5)
    assert lim.allan_ratio(res, theory) == pytest.approx(1.3, rel=1e-12)
    # with a looser span rule the τ = 8 s point enters with its weight T/τ = 62.5
    w = np.array([1000.0, 500.0, 250.0, 125.0, 62.5])
    r2 = np.array([1.3**2] * 4 + [25.0])
    loose = math.sqrt(float(np.sum(w * r2) / np.sum(w)))
    assert loose == pytest.approx(1.5627, abs=1e-4)
    assert lim.allan_ratio(res, theory, min_spans=50.0) == pytest.approx(loose, rel=1e-12)


def test_allan_ratio_weights_by_spans_and_honours_the_tau_window() -> None:
    # Ratios 1.0, 1.2, 1.5, 2.0 at τ = 1, 2, 4, 8 s of a 1000 s record: weights T/τ =
    # 1000, 500, 250, 125 on the squared ratios, sqrt(2782.5/1875) = 1.2182 (the unweighted
    # root mean square would be 1.4739, the plain mean 1.425).
    tau = [1.0, 2.0, 4.0, 8.0]
    theory = [3.0, 2.0, 1.0, 0.5]
    ratios = [1.0, 1.2, 1.5, 2.0]
    res = _curve(tau, [r * t for r, t in zip(ratios, theory, strict=True)], n_samples=1000,
                 tau0=1.0)  # fmt: skip
    assert lim.allan_ratio(res, theory) == pytest.approx(math.sqrt(2782.5 / 1875.0), rel=1e-12)
    # only τ in [2, 4]: sqrt((500·1.44 + 250·2.25)/750)
    want = math.sqrt((500.0 * 1.44 + 250.0 * 2.25) / 750.0)
    assert lim.allan_ratio(res, theory, tau_min=2.0, tau_max=4.0) == pytest.approx(want, rel=1e-12)
    # a point whose theory is 0 has no ratio: left out, not an infinity
    zero = [0.0, *theory[1:]]
    want = math.sqrt((500.0 * 1.44 + 250.0 * 2.25 + 125.0 * 4.0) / 875.0)
    assert lim.allan_ratio(res, zero) == pytest.approx(want, rel=1e-12)


def test_allan_ratio_is_nan_without_a_qualifying_point() -> None:
    res = _curve([1.0, 2.0, 4.0], [1.0, 0.7, 0.5], n_samples=200, tau0=1.0)
    theory = [1.0, 0.7, 0.5]
    assert lim.allan_ratio(res, theory) == pytest.approx(1.0)  # T/τ = 200, 100, 50: two count
    # no point with T/τ ≥ 500; a τ window holding no point; no positive theory
    assert math.isnan(lim.allan_ratio(res, theory, min_spans=500.0))
    assert math.isnan(lim.allan_ratio(res, theory, tau_min=1.5, tau_max=1.9))
    assert math.isnan(lim.allan_ratio(res, [0.0, 0.0, 0.0]))
    with pytest.raises(ValueError, match="^theory:"):
        lim.allan_ratio(res, theory[:2])


# --- the Allan round trips -----------------------------------------------------------------


def _thermal_ratios(q: float, seeds: range, periods: int) -> np.ndarray:
    eps = WN / q
    exp = ForcedExperiment(
        params=ResonatorParams.isotropic(omega_n=WN, eps=eps),
        amplitude=1.0,
        rate=0.01 * eps,
        samples_per_period=8,
        periods=periods,
    )
    # kT/m = 4.1e-9 (model units): thermal motion 1e-5 of the drive amplitude.
    noise = NoiseConfig(thermal=True, temperature=300.0, mass=1e-12)
    n_theory = exp.limits(noise)["thermal_arw"]
    out = []
    for s in seeds:
        est = run_forced(exp, noise, np.random.default_rng(s))
        res = overlapping_adev(est.rate, tau0=exp.output_step * exp.dt)
        out.append(lim.allan_ratio(res, lim.adev_thermal(res.tau, arw=n_theory, eps=eps)))
    return np.asarray(out)


@pytest.mark.parametrize(("q", "periods"), [(20.0, 40000), (5000.0, 20000), (1e6, 20000)])
def test_thermal_round_trip_closes(q: float, periods: int) -> None:
    # Q = 20: the record spans ~6000 correlation times, the white ARW region N/√τ is read.
    # Q = 5000, 1e6: the record is shorter than ~13 (0.06) correlation times and the
    # curve is its √τ rise N √(τ/3)/T_c — an open-loop high-Q gyro shows its ARW only after
    # 2Q/ω — which measures the same N. Ratio = measured / derived, 99 % CI in [0.9, 1.1]:
    # the one- vs two-sided PSD trap (a ratio of √2 or 1/√2) is excluded with it.
    r = _thermal_ratios(q, range(6), periods)
    lo, hi = _ci99(r)
    assert lo > 0.9 and hi < 1.1, (r, lo, hi)


@pytest.mark.parametrize(("q", "rate_frac"), [(50.0, 0.01), (3000.0, 0.2)])
def test_pickoff_round_trip_reaches_the_cramer_rao_bound(q: float, rate_frac: float) -> None:
    eps = WN / q
    exp = ForcedExperiment(
        params=ResonatorParams.isotropic(omega_n=WN, eps=eps),
        amplitude=1.0,
        rate=rate_frac * eps,
        samples_per_period=8,
        periods=8000,
    )
    noise = NoiseConfig(pickoff=PickoffNoise(position_density=1e-4, velocity_density=1e-3))
    crb = exp.limits(noise)["crb_arw"]
    r, med = [], []
    for s in range(5):
        est = run_forced(exp, noise, np.random.default_rng(100 + s))
        res = overlapping_adev(est.rate, tau0=exp.output_step * exp.dt)
        theory = lim.adev_white(res.tau, arw=crb)
        r.append(lim.allan_ratio(res, theory))
        # The same figure written out here (τ with ≥ 100 record spans, weights T/τ on the
        # squared ratios), and the median ratio over those τ, which does not go through
        # allan_ratio at all (measured 0.98-1.00 over these seeds).
        spans = res.n_samples * res.tau0 / res.tau
        sel = spans >= 100.0
        ratio = res.adev[sel] / (crb / np.sqrt(res.tau[sel]))
        direct = math.sqrt(float(np.sum(spans[sel] * ratio**2) / np.sum(spans[sel])))
        assert r[-1] == pytest.approx(direct, rel=1e-9)
        med.append(float(np.median(ratio)))
    lo, hi = _ci99(np.asarray(r))
    assert lo > 0.9 and hi < 1.1, (r, lo, hi)
    lo, hi = _ci99(np.asarray(med))
    assert lo > 0.9 and hi < 1.1, (med, lo, hi)


def _pattern_angle_and_axes(
    state: np.ndarray, *, eps: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Inertial-frame pattern angle θ (eq. (8) with the decay-free velocity) and semi-axes.

    Written out here, independent of the estimator: u = v + (ε/2) q, ω_d² = ωn² − ε²/4,
    2θ = atan2(2(ω_d² x y + u_x u_y), ω_d²(x² − y²) + u_x² − u_y²); the semi-axes from the
    modes q = P e^{iω_d t} + N e^{−iω_d t}: a = |P| + |N|, b = ||P| − |N||.
    """
    x, y, vx, vy = state.T
    ux, uy = vx + 0.5 * eps * x, vy + 0.5 * eps * y
    wd2 = WN**2 - 0.25 * eps * eps
    th2 = np.arctan2(2 * (wd2 * x * y + ux * uy), wd2 * (x * x - y * y) + ux * ux - uy * uy)
    z, u = x + 1j * y, ux + 1j * uy
    p = np.abs(z - 1j * u / math.sqrt(wd2)) / 2
    n = np.abs(z + 1j * u / math.sqrt(wd2)) / 2
    return 0.5 * np.unwrap(th2), p + n, np.abs(p - n)


@pytest.mark.parametrize(("quality", "b"), [(2000.0, 0.0), (2000.0, 0.3), (300.0, 0.5)])
def test_free_pattern_angle_random_walk_matches_the_thermal_formula(
    quality: float, b: float
) -> None:
    # The simulator's thermal force noise makes a free pattern's angle random-walk with the
    # derived coefficient (limits.free_thermal_angle_arw) at its current semi-axes. Base at
    # rest, one increment per period; d²/N_θ²T is χ²₁ per increment (small noise: the
    # amplitude stays ≥ 9× the thermal rms of 0.010 per axis at m = 1e-18), so the pooled
    # mean of M increments has the 99 % band 2.576 √(2/M). Q = 2000: 1500 periods (a ring-
    # down to 0.09), 4 seeds, M ≈ 6000, ±4.7 %; Q = 300: 110 periods (to 0.32), 16 seeds,
    # M ≈ 1700, ±8.7 %.
    eps, spp = WN / quality, 32
    periods, seeds = (1500, 4) if quality > 1000 else (110, 16)
    n = periods * spp
    params = ResonatorParams.isotropic(omega_n=WN, eps=eps)
    noise = NoiseConfig(thermal=True, temperature=300.0, mass=1e-18)
    ratios = []
    for seed in range(seeds):
        rec = simulate_record(
            params, dt=1.0 / spp, omega_z=np.zeros(n), state0=(1.0, 0.0, 0.0, b * WN),
            noise=noise, rng=np.random.default_rng(seed),
        )  # fmt: skip
        theta, a_t, b_t = _pattern_angle_and_axes(rec.state, eps=eps)
        k = np.arange(spp - 1, n, spp)
        mid = k[:-1] + spp // 2
        kw = {"temperature": 300.0, "mass": 1e-18, "eps": eps, "omega": WN}
        rw = np.array(
            [lim.free_thermal_angle_arw(**kw, a=float(a_t[j]), b=float(b_t[j])) for j in mid]
        )
        ratios.append(np.diff(theta[k]) ** 2 / rw**2)  # increments over T = 1 s
    pooled = np.concatenate(ratios)
    band = 2.576 * math.sqrt(2.0 / pooled.size)
    assert band < 0.09
    assert abs(float(np.mean(pooled)) - 1.0) < band, (float(np.mean(pooled)), band)


def test_free_thermal_angle_arw_closed_form() -> None:
    # A line is the forced mode's N = sqrt(k_B T/(m A² ω Q)); an ellipse scales by
    # (a² + b²)a²/(a² − b²)²; a circle has no angle; bad inputs are refused by name.
    kw = {"temperature": 300.0, "mass": 2e-9, "eps": 25.0, "omega": 2e4}
    line = lim.free_thermal_angle_arw(**kw, a=1e-6)
    forced = lim.thermal_arw(temperature=300.0, mass=2e-9, amplitude=1e-6, omega=2e4,
                             quality=2e4 / 25.0)  # fmt: skip
    assert line == pytest.approx(forced, rel=1e-12)
    ell = lim.free_thermal_angle_arw(**kw, a=1e-6, b=0.5e-6)
    assert ell == pytest.approx(line * math.sqrt(1.25 / 0.75**2), rel=1e-12)
    assert lim.free_thermal_angle_arw(**kw, a=1e-6, b=1e-6) == math.inf
    with pytest.raises(ValueError, match="^mass"):
        lim.free_thermal_angle_arw(**{**kw, "mass": 0.0}, a=1e-6)


def test_free_estimator_angle_follows_the_thermal_random_walk() -> None:
    # Thermal noise only: the free estimator's angle outputs random-walk at the derived rate
    # (measured 1.05×; ≈ 1480 increments, the variance's 99 % band 2.576 √(2/1480) = ±9.5 %).
    # With angle_average each output is a window mean of the walk, whose increments have 2/3
    # of its variance (measured 0.68, 1.02× that; the same band, their correlation slight).
    eps = WN / 2000.0
    noise = NoiseConfig(thermal=True, temperature=300.0, mass=1e-12)
    n0 = lim.free_thermal_angle_arw(temperature=300.0, mass=1e-12, eps=eps, omega=WN, a=1.0)
    for average, expected in ((False, 1.0), (True, 2.0 / 3.0)):
        exp = FreeExperiment(
            params=ResonatorParams.isotropic(omega_n=WN, eps=eps),
            a=1.0,
            rate=0.05,
            periods=1500,
            angle_average=average,
        )
        est = run_free(exp, noise, np.random.default_rng(3))
        moving = est.t > exp.still_periods + 2
        t, d = est.t[moving], np.diff(est.angle[moving])
        # a line stays a line in the mean and decays as e^{−εt/2}: N_θ ∝ e^{εt/2}
        z = (d - np.mean(d)) / (n0 * np.exp(0.25 * eps * (t[1:] + t[:-1])))
        assert abs(float(np.var(z)) / expected - 1.0) < 0.095, float(np.var(z))


@pytest.mark.parametrize("b", [0.0, 0.2])
def test_averaged_free_angle_and_fused_rate_reach_their_bounds(b: float) -> None:
    # With angle_average the angle is the least-squares one over the interval: its scatter
    # is the Cramér–Rao bound's (measured 0.97–1.03× over 6 seeds, line and ellipse). With
    # rate_fusion the rate is 0.99–1.09× its bound (eq. (22) alone: 3.3×). A per-output
    # std from ~1480 outputs has a relative standard error ≈ 2.3 %, so the bands below hold
    # true ratios in [0.99, 1.03] (angle) and [0.99, 1.09] (rate) at > 99 %. Both variance
    # outputs are calibrated.
    exp = FreeExperiment(
        params=ResonatorParams.isotropic(omega_n=WN),
        a=1.0,
        b=b,
        rate=0.05,
        samples_per_period=32,
        periods=1500,
        angle_average=True,
        rate_fusion=True,
    )
    sp = 1e-4
    noise = NoiseConfig(
        pickoff=PickoffNoise(
            position_density=sp * math.sqrt(exp.dt), velocity_density=sp * WN * math.sqrt(exp.dt)
        )
    )
    est = run_free(exp, noise, np.random.default_rng(7))
    bound = exp.limits(noise)["angle_std"]
    moving = est.t > (exp.still_periods + 2) * 1.0
    ang = est.angle[moving] + exp.rate * (est.t[moving] - exp.still_periods)
    var = float(np.var(np.diff(ang))) / 2.0
    assert 0.93 < math.sqrt(var) / bound < 1.09
    assert 0.85 < var / float(np.mean(est.angle_var[moving])) < 1.15
    rate_var = float(np.var(est.rate[moving]))
    assert 0.93 < math.sqrt(rate_var) / exp.limits(noise)["rate_std"] < 1.16
    assert 0.8 < rate_var / float(np.mean(est.rate_var[moving])) < 1.1


def test_free_estimator_respects_the_free_mode_bounds() -> None:
    # The free estimator's per-output rate and angle scatter can never be below the
    # Cramér–Rao bounds of the same window; documented efficiency (docs/noise.md): the
    # rate ≈ 3–4× the bound over one period (the r⁴ weighting, no use of the pattern's
    # turning), the angle ≈ 5–10× (eq. (8) is evaluated at one sample of the window).
    exp = FreeExperiment(
        params=ResonatorParams.isotropic(omega_n=WN),
        a=1.0,
        b=0.2,
        rate=0.05,
        samples_per_period=32,
        periods=1500,
    )
    sp = 1e-4
    noise = NoiseConfig(
        pickoff=PickoffNoise(
            position_density=sp * math.sqrt(exp.dt), velocity_density=sp * WN * math.sqrt(exp.dt)
        )
    )
    est = run_free(exp, noise, np.random.default_rng(7))
    bounds = exp.limits(noise)
    moving = est.t > (exp.still_periods + 2) * 1.0
    rate = est.rate[moving]
    rate_std = float(np.std(rate))
    # Angle scatter about the true angle −Ωz (t − t_still): remove the (h0, θ0) offsets.
    ang = est.angle[moving] + exp.rate * (est.t[moving] - exp.still_periods)
    angle_std = float(np.std(np.diff(ang))) / math.sqrt(2.0)
    assert 1.0 < rate_std / bounds["rate_std"] < 6.0
    assert 1.0 < angle_std / bounds["angle_std"] < 15.0


# --- inputs each in range whose limit float64 cannot hold ----------------------------------

TINY = 5e-324  # the smallest denormal


@pytest.mark.parametrize(
    ("fn", "kw"),
    [
        # each of these divided by zero (ZeroDivisionError) or returned NaN / 0 / inf
        (lim.thermal_force_psd, {"temperature": TINY, "mass": 1.0, "eps": TINY}),
        (lim.thermal_force_psd, {"temperature": 1e308, "mass": TINY, "eps": 1.0}),
        (
            lim.thermal_arw,
            {"temperature": 300.0, "mass": TINY, "amplitude": TINY, "omega": 1.0, "quality": 1.0},
        ),
        (
            lim.thermal_arw,
            {"temperature": 1.0, "mass": 1e308, "amplitude": 1e308, "omega": 1.0, "quality": 1.0},
        ),
        (
            lim.free_thermal_angle_arw,
            {"temperature": 300.0, "mass": TINY, "eps": 1e300, "omega": 1.0, "a": 1.0},
        ),
        (
            lim.free_thermal_angle_arw,
            {"temperature": 300.0, "mass": 1.0, "eps": 1.0, "omega": 1.0, "a": 1e200},
        ),
        (lim.thermal_correlation_time, {"eps": TINY}),
        (
            lim.forced_crb_arw,
            {"omega_n": 1.0, "eps": TINY, "amplitude": TINY, "position_density": 1.0},
        ),
        (
            lim.forced_crb_arw,
            {"omega_n": 1e200, "eps": 1.0, "amplitude": 1.0, "position_density": 1e200},
        ),
        (
            lim.free_angle_crb,
            {"a": 1e200, "b": 0.0, "omega": 1.0, "n_samples": 8, "position_sigma": 1.0},
        ),
        # the Fisher information itself out of range (a ZeroDivisionError)
        (
            lim.free_angle_crb,
            {"a": 1.0, "b": 0.0, "omega": 1.0, "n_samples": 8, "position_sigma": 1e-170},
        ),
        # underflows to 0 of limits that are > 0
        (
            lim.free_thermal_angle_arw,
            {"temperature": 1e-300, "mass": 1e300, "eps": 1.0, "omega": 1.0, "a": 1.0},
        ),
        (
            lim.forced_crb_arw,
            {"omega_n": 1.0, "eps": 1.0, "amplitude": 1.0, "position_density": 1e-200},
        ),
        (
            lim.free_rate_crb,
            {
                "omega": 1.0,
                "a": 1.0,
                "b": 0.5,
                "n_samples": 8,
                "dt": 0.1,
                "position_sigma": TINY,
                "velocity_sigma": 1.0,
            },
        ),
    ],
)
def test_limits_out_of_float64_range_are_refused_by_name(fn, kw) -> None:  # type: ignore[no-untyped-def]
    first = next(iter(kw))
    with pytest.raises(
        ValueError, match=rf"^{first}(, \w+)*: the limit is outside float64.s range"
    ):
        fn(**kw)


def test_limit_curves_and_windows_check_their_arguments() -> None:
    with pytest.raises(ValueError, match="^tau:"):
        lim.adev_white([0.0, 1.0], arw=1.0)
    with pytest.raises(ValueError, match="^tau:"):
        lim.adev_thermal([math.nan], arw=1.0, eps=1.0)
    with pytest.raises(ValueError, match="^arw, eps: the limit is outside"):
        lim.adev_thermal([1e-300], arw=1e300, eps=1e300)
    # n_samples: an integer, and one window (the Fisher sums grow with it)
    kw = {"omega": 1.0, "a": 1.0, "b": 0.5, "dt": 0.1, "position_sigma": 1.0}
    for bad in (2, 8.0, 10**9, True):
        with pytest.raises(ValueError, match="^n_samples:"):
            lim.free_rate_crb(n_samples=bad, velocity_sigma=1.0, **kw)
    with pytest.raises(ValueError, match="^n_samples:"):
        lim.free_angle_crb(a=1.0, b=0.0, omega=1.0, n_samples=2.5, position_sigma=1.0)
    # the legitimately infinite answers stay: a circle's angle is undefined
    assert lim.free_angle_crb(a=1.0, b=1.0, omega=1.0, n_samples=8, position_sigma=1.0) == math.inf
    assert (
        lim.free_thermal_angle_arw(temperature=300.0, mass=1.0, eps=1.0, omega=1.0, a=1.0, b=1.0)
        == math.inf
    )


def test_free_rate_bound_of_a_long_window_sums_its_pieces() -> None:
    # a window longer than one piece of the Fisher sums: the same bound as the sums over
    # the whole window at once (and the 1/n^{3/2} scaling of a rate bound with the span)
    kw = {"omega": 2.0, "a": 1.0, "b": 0.4, "dt": 0.01, "position_sigma": 1e-3}
    n = 3 * lim._FISHER_PIECE + 5
    t = (np.arange(n) - 0.5 * (n - 1)) * kw["dt"]
    fisher = lim._fisher_free(
        omega=2.0, a=1.0, b=0.4, theta=0.0, rate=0.0, t=t, position_sigma=1e-3,
        velocity_sigma=math.inf,
    )  # fmt: skip
    whole = math.sqrt(np.linalg.inv(fisher)[0, 0])
    got = lim.free_rate_crb(n_samples=n, velocity_sigma=math.inf, **kw)
    assert got == pytest.approx(whole, rel=1e-9)
    half = lim.free_rate_crb(n_samples=n // 2, velocity_sigma=math.inf, **kw)
    assert half / got == pytest.approx(2.0**1.5, rel=0.01)
