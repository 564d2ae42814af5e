"""Overlapping Allan deviation against a direct computation and against known noise models."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats

from vibrogyro_ros.core.allan import (
    BIAS_INSTABILITY_FACTOR,
    AllanResult,
    noise_terms,
    octave_clusters,
    overlapping_adev,
)

#: σ_min of flicker rate noise over its bias-instability coefficient B (IEEE Std 952-1997,
#: Annex C: the flicker floor of the Allan deviation is B·sqrt(2 ln 2 / π)), written out
#: here rather than taken from the module under test.
FLICKER_FLOOR = 0.6642824702679601


def _naive_oadev(y: np.ndarray, m: int) -> float:
    # Definition: all overlapping pairs of adjacent m-sample averages, no cumulative sums.
    avgs = np.array([y[i : i + m].mean() for i in range(len(y) - m + 1)])
    d = avgs[m:] - avgs[:-m]
    return math.sqrt(0.5 * float(np.mean(d**2)))


def test_matches_the_definition_on_a_small_record() -> None:
    y = np.random.default_rng(1).normal(size=101) + 3.0
    res = overlapping_adev(y, tau0=0.5, m=[1, 2, 3, 7, 25, 50])
    for m, a in zip([1, 2, 3, 7, 25, 50], res.adev, strict=True):
        assert a == pytest.approx(_naive_oadev(y, m), rel=1e-10)
    assert res.tau.tolist() == [0.5, 1.0, 1.5, 3.5, 12.5, 25.0]


def test_octave_clusters_leave_two_clusters() -> None:
    assert octave_clusters(2).tolist() == []
    assert octave_clusters(5).tolist() == [1, 2]
    assert octave_clusters(1025).tolist() == [1 << k for k in range(10)]


def test_white_rate_noise_gives_arw_and_no_rrw() -> None:
    # Eight records (one record's ARW scatters by 1.6 %, measured over 40 seeds): the 99 %
    # Student-t interval of the mean ratio must hold 1 and be narrower than ±3 %, so a
    # bias of a few per cent (let alone √2) fails.
    tau0, sigma = 0.01, 0.02
    want = sigma * math.sqrt(tau0)  # σ(τ) = σ √(τ0/τ) → N = σ(1 s)
    ratios, inside, no_rrw = [], [], 0
    for seed in range(8):
        y = np.random.default_rng(seed).normal(scale=sigma, size=200_000)
        res = overlapping_adev(y, tau0=tau0)
        terms = noise_terms(res)
        assert terms.arw is not None
        assert terms.arw.lo < terms.arw.value < terms.arw.hi
        ratios.append(terms.arw.value / want)
        no_rrw += terms.rrw is None
        # Share of the curve's points whose 68 % bounds bracket the truth (the coverage
        # itself is tested on independent trials in test_confidence_bounds_cover_...).
        truth = sigma * np.sqrt(tau0 / res.tau)
        inside.append(np.mean((res.lo <= truth) & (truth <= res.hi)))
    r = np.asarray(ratios)
    half = stats.t.ppf(0.995, r.size - 1) * float(np.std(r, ddof=1)) / math.sqrt(r.size)
    assert abs(float(np.mean(r)) - 1.0) < half < 0.03, (r, half)
    # About 68 % inside on average (0.67 over 40 seeds; one record's share, correlated
    # across τ, ranges 0.24-1); the mean of eight below 0.5 is far outside its scatter.
    assert np.mean(inside) > 0.5
    # No random-walk term on white noise: 95 % of records (40 seeds); three or more of
    # eight with one has a probability of 0.5 %.
    assert no_rrw >= 6


def test_white_plus_rate_random_walk_gives_all_three_terms() -> None:
    # Scatter of one 400 000-sample record's terms over 40 seeds (measured): ARW 0.9 %,
    # bias instability 3.3 %, RRW 10 % (0.68-1.13), so the RRW is judged on eight records
    # pooled: the 99 % Student-t interval of the mean ratio holds 1 and is narrower than
    # ±20 %, which a factor √2 cannot pass.
    tau0, n_arw, k_rrw = 0.01, 1e-3, 2e-4
    n = 400_000
    # σ² = N²/τ + K² τ/3 has its minimum 2 N K / √3 at τ = √3 N / K.
    sigma_min = math.sqrt(2 * n_arw * k_rrw / math.sqrt(3))
    rrw = []
    for seed in range(8):
        rng = np.random.default_rng(seed)
        white = rng.normal(scale=n_arw / math.sqrt(tau0), size=n)
        walk = np.cumsum(rng.normal(scale=k_rrw * math.sqrt(tau0), size=n))
        terms = noise_terms(overlapping_adev(white + walk, tau0=tau0))
        assert terms.arw is not None and terms.arw.value == pytest.approx(n_arw, rel=0.04)
        assert terms.rrw is not None
        rrw.append(terms.rrw.value / k_rrw)
        assert terms.bias_instability is not None
        assert terms.bias_instability.value * FLICKER_FLOOR == pytest.approx(sigma_min, rel=0.15)
        # (the minimum is read on the octave grid of τ: within a factor of about 2)
        assert terms.bias_instability.tau_min == pytest.approx(
            math.sqrt(3) * n_arw / k_rrw, rel=0.7
        )
    r = np.asarray(rrw)
    half = stats.t.ppf(0.995, r.size - 1) * float(np.std(r, ddof=1)) / math.sqrt(r.size)
    assert abs(float(np.mean(r)) - 1.0) < half < 0.2, (r, half)


def test_bias_instability_is_the_minimum_over_the_flicker_floor() -> None:
    # The constant against its closed form, and B (with its bounds) read at the curve's
    # interior minimum as σ_min / 0.66428, on a hand-made curve.
    assert abs(math.sqrt(2.0 * math.log(2.0) / math.pi) / FLICKER_FLOOR - 1.0) < 1e-15
    assert abs(BIAS_INSTABILITY_FACTOR / FLICKER_FLOOR - 1.0) < 1e-12
    adev = np.array([4.0, 2.0, 1.0, 0.5, 0.8, 1.6])
    res = AllanResult(
        tau=np.array([1.0, 2.0, 4.0, 8.0, 16.0, 32.0]), adev=adev, lo=0.8 * adev,
        hi=1.3 * adev, edf=np.full(6, 20.0), n_samples=10_000, tau0=1.0, confidence=0.683,
    )  # fmt: skip
    b = noise_terms(res).bias_instability
    assert b is not None
    assert b.value == pytest.approx(0.5 / FLICKER_FLOOR, rel=1e-12)  # 0.7527
    assert (b.lo, b.hi) == pytest.approx((0.4 / FLICKER_FLOOR, 0.65 / FLICKER_FLOOR), rel=1e-12)
    assert b.tau_min == b.tau_max == 8.0
    # and on a simulated curve: the value is the curve's own minimum over the floor
    rng = np.random.default_rng(4)
    y = rng.normal(scale=1e-2, size=400_000) + np.cumsum(rng.normal(scale=2e-5, size=400_000))
    res = overlapping_adev(y, tau0=0.01)
    b = noise_terms(res).bias_instability
    assert b is not None
    assert b.value == pytest.approx(float(np.min(res.adev)) / FLICKER_FLOOR, rel=1e-12)


def test_confidence_bounds_cover_the_truth_at_their_level() -> None:
    # Independent trials: 4000 white-noise records (one generator, fixed seed), each read at
    # the single cluster size m = 16 (EDF 93, where the χ² approximation holds: 0.686 and
    # 0.952 over 20 000 trials). If the bounds are right, the number of records whose
    # bounds bracket the true σ(τ) = √(τ0/τ) is binomial(4000, p): the 99.9 % band
    # ±3.29 sqrt(p(1 − p)/4000) is ±0.024 at p = 0.683 and ±0.011 at p = 0.95, so 95 % or
    # 99 % bounds sold as 68.3 % ones (or 68.3 % ones as 95 %) fail.
    trials, tau0 = 4000, 0.5
    ys = np.random.default_rng(2024).normal(size=(trials, 1024))
    for level in (0.683, 0.95):
        hits = 0
        for y in ys:
            res = overlapping_adev(y, tau0=tau0, m=[16], confidence=level)
            truth = math.sqrt(tau0 / res.tau[0])
            hits += bool(res.lo[0] <= truth <= res.hi[0])
        band = 3.29 * math.sqrt(level * (1.0 - level) / trials)
        assert abs(hits / trials - level) < band, (level, hits / trials, band)


def test_wider_confidence_gives_the_chi2_bounds_of_the_edf() -> None:
    # σ̂² edf/σ² ~ χ²(edf): the bounds at level c are σ̂ sqrt(edf / χ²_{(1 ± c)/2}(edf)),
    # here from scipy's χ² quantiles (the code uses the inverse incomplete gamma).
    y = np.random.default_rng(8).normal(size=5000)
    narrow = overlapping_adev(y, tau0=0.1)
    wide = overlapping_adev(y, tau0=0.1, confidence=0.95)
    assert narrow.confidence == 0.683 and wide.confidence == 0.95
    assert np.array_equal(narrow.adev, wide.adev) and np.array_equal(narrow.edf, wide.edf)
    for res, c in ((narrow, 0.683), (wide, 0.95)):
        k = res.edf
        lo = res.adev * np.sqrt(k / stats.chi2.ppf(0.5 + c / 2.0, k))
        hi = res.adev * np.sqrt(k / stats.chi2.ppf(0.5 - c / 2.0, k))
        np.testing.assert_allclose(res.lo, lo, rtol=1e-9)
        np.testing.assert_allclose(res.hi, hi, rtol=1e-9)
    assert np.all(wide.lo < narrow.lo) and np.all(narrow.lo < narrow.adev)
    assert np.all(wide.hi > narrow.hi) and np.all(narrow.hi > narrow.adev)


def test_units_in_the_json_form() -> None:
    # White noise plus a rate random walk: all three terms, each in its customary unit
    # (1 rad/√s = 60·180/π °/√h; 1 rad/s = 3600·180/π °/h; 1 rad/s/√s = 216000·180/π °/h/√h).
    rng = np.random.default_rng(4)
    y = rng.normal(scale=1e-2, size=400_000) + np.cumsum(rng.normal(scale=2e-5, size=400_000))
    d = noise_terms(overlapping_adev(y, tau0=0.01)).as_dict()
    deg = 180 / math.pi
    for name, unit, factor in (
        ("arw", "deg_per_sqrt_h", 60.0),
        ("bias_instability", "deg_per_h", 3600.0),
        ("rrw", "deg_per_h_sqrt_h", 216000.0),
    ):
        term = d[name]
        assert term is not None, name
        assert term[unit] == pytest.approx(term["value"] * deg * factor, rel=1e-12)


@pytest.mark.parametrize(
    ("kwargs", "msg"),
    [
        ({"y": [1.0, 2.0], "tau0": 1.0}, "y:"),
        ({"y": [1.0, float("nan"), 2.0, 3.0], "tau0": 1.0}, "y:"),
        ({"y": [1.0, 2.0, 3.0], "tau0": 0.0}, "tau0:"),
        ({"y": [1.0, 2.0, 3.0, 4.0], "tau0": 1.0, "m": [3]}, "m:"),
        # a fractional size (was truncated to 1), decreasing or repeated sizes (an ARW term
        # read with tau_min > tau_max, a division by zero in the slopes)
        ({"y": list(range(20)), "tau0": 1.0, "m": [1.7]}, "m: cluster sizes must be whole"),
        ({"y": list(range(20)), "tau0": 1.0, "m": [8, 4, 2, 1]}, "m: .*strictly increasing"),
        ({"y": list(range(20)), "tau0": 1.0, "m": [1, 4, 4, 8]}, "m: .*strictly increasing"),
        ({"y": [1.0, 2.0, 3.0], "tau0": 1.0, "confidence": 1.0}, "confidence:"),
        # allantools reads a level below 1/2 as its complement, and drops a cluster size
        # with a single second difference (2m = n)
        ({"y": [1.0, 2.0, 3.0], "tau0": 1.0, "confidence": 0.3}, "confidence:"),
        ({"y": list(range(20)), "tau0": 1.0, "m": [1, 10]}, r"m: .*\[1, 9\]"),
    ],
)
def test_bad_input_names_the_field(kwargs: dict[str, object], msg: str) -> None:
    with pytest.raises(ValueError, match=msg):
        overlapping_adev(**kwargs)  # type: ignore[arg-type]
