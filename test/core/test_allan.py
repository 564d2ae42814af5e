"""Overlapping Allan deviation against a direct computation and against known noise models."""

from __future__ import annotations

import math

import numpy as np
import pytest

from vibrogyro_ros.core.allan import (
    BIAS_INSTABILITY_FACTOR,
    noise_terms,
    octave_clusters,
    overlapping_adev,
)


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
    rng = np.random.default_rng(2)
    tau0, sigma = 0.01, 0.02
    y = rng.normal(scale=sigma, size=200_000)
    res = overlapping_adev(y, tau0=tau0)
    terms = noise_terms(res)
    want = sigma * math.sqrt(tau0)  # σ(τ) = σ √(τ0/τ) → N = σ(1 s)
    assert terms.arw is not None
    assert terms.arw.value == pytest.approx(want, rel=0.03)
    assert terms.arw.lo < want < terms.arw.hi
    assert terms.rrw is None
    # Bounds bracket every point of a pure white-noise curve at 68 %: most of them at least.
    truth = sigma * np.sqrt(tau0 / res.tau)
    inside = np.mean((res.lo <= truth) & (truth <= res.hi))
    assert inside >= 0.5


def test_white_plus_rate_random_walk_gives_all_three_terms() -> None:
    rng = np.random.default_rng(3)
    tau0, n_arw, k_rrw = 0.01, 1e-3, 2e-4
    n = 400_000
    white = rng.normal(scale=n_arw / math.sqrt(tau0), size=n)
    walk = np.cumsum(rng.normal(scale=k_rrw * math.sqrt(tau0), size=n))
    terms = noise_terms(overlapping_adev(white + walk, tau0=tau0))
    assert terms.arw is not None and terms.arw.value == pytest.approx(n_arw, rel=0.1)
    assert terms.rrw is not None and terms.rrw.value == pytest.approx(k_rrw, rel=0.35)
    # σ² = N²/τ + K² τ/3 has its minimum 2 N K / √3 at τ = √3 N / K.
    assert terms.bias_instability is not None
    sigma_min = math.sqrt(2 * n_arw * k_rrw / math.sqrt(3))
    assert terms.bias_instability.value * BIAS_INSTABILITY_FACTOR == pytest.approx(
        sigma_min, rel=0.15
    )
    assert terms.bias_instability.tau_min == pytest.approx(math.sqrt(3) * n_arw / k_rrw, rel=0.7)


def test_units_in_the_json_form() -> None:
    y = np.random.default_rng(4).normal(scale=1e-3, size=20_000)
    d = noise_terms(overlapping_adev(y, tau0=0.01)).as_dict()
    assert d["arw"] is not None
    assert d["arw"]["deg_per_sqrt_h"] == pytest.approx(d["arw"]["value"] * 180 / math.pi * 60)


@pytest.mark.parametrize(
    ("kwargs", "msg"),
    [
        ({"y": [1.0, 2.0], "tau0": 1.0}, "y:"),
        ({"y": [1.0, float("nan"), 2.0, 3.0], "tau0": 1.0}, "y:"),
        ({"y": [1.0, 2.0, 3.0], "tau0": 0.0}, "tau0:"),
        ({"y": [1.0, 2.0, 3.0, 4.0], "tau0": 1.0, "m": [3]}, "m:"),
        ({"y": [1.0, 2.0, 3.0], "tau0": 1.0, "confidence": 1.0}, "confidence:"),
    ],
)
def test_bad_input_names_the_field(kwargs: dict[str, object], msg: str) -> None:
    with pytest.raises(ValueError, match=msg):
        overlapping_adev(**kwargs)  # type: ignore[arg-type]
