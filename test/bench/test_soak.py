"""The soak benchmark's pieces without a run: RSS of a process, growth as a slope."""

from __future__ import annotations

import os

import pytest

from vibrogyro_ros.bench.soak import WARMUP, growth, rss_mb


def test_rss_of_this_process_and_of_none() -> None:
    mb = rss_mb(os.getpid())
    assert mb is not None and 1.0 < mb < 1e5
    assert rss_mb(2**22 + 12345) is None  # no such process (above the default pid_max)


def test_growth_is_the_slope_after_the_warm_up_in_mb_per_minute() -> None:
    # 2 MB/min after a start-up jump of 50 MB in the warm-up: the jump is left out
    samples = [(float(t), 100.0 + 2.0 * t / 60.0 + (0.0 if t >= 20 else -50.0)) for t in range(100)]
    g = growth(samples)
    assert WARMUP == 0.2 and g["samples"] == 100
    assert g["rss_growth_mb_per_min"] == pytest.approx(2.0, rel=1e-9)
    assert g["rss_start_mb"] == pytest.approx(100.0 + 2.0 * 20 / 60.0)
    assert g["window_s"] == pytest.approx(79.0)
    assert growth(samples[:2])["rss_growth_mb_per_min"] is None
