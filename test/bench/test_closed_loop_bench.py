"""The closed-loop figures of ``vibrogyro bench core`` are produced and consistent."""

from __future__ import annotations

import math

from vibrogyro_ros.bench.closed_loop import closed_loop_figures


def test_the_closed_loop_figures_are_there_and_scale_with_the_update_interval() -> None:
    out = closed_loop_figures(
        omega_n=2 * math.pi * 1e4, spp=32, amplitude=1e-6, periods=40, repeats=1
    )
    rates = out["samples_per_s"]
    assert rates["closed_loop"] > 0 and rates["open_loop_forced"] > rates["closed_loop"]
    by = out["closed_loop_by_update_samples"]
    assert set(by) == {"8", "16", "32", "64", "128", "320"}
    # the per-update cost is fixed: ten times the interval is clearly faster
    assert by["320"] > 2.0 * by["32"]
    split = out["closed_loop_us_per_update"]
    assert split["propagator"] > 0 and split["controller"] > 0
