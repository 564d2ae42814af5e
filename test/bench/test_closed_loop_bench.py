"""The closed-loop figures of ``vibrogyro bench core`` are produced (values not judged)."""

from __future__ import annotations

import math

from vibrogyro_ros.bench.closed_loop import closed_loop_figures


def test_the_closed_loop_figures_are_there() -> None:
    out = closed_loop_figures(
        omega_n=2 * math.pi * 1e4, spp=32, amplitude=1e-6, periods=40, repeats=1
    )
    rates = out["samples_per_s"]
    assert min(rates.values()) > 0
    by = out["closed_loop_by_update_samples"]
    assert set(by) == {"8", "16", "32", "64", "128", "320"}
    assert min(by.values()) > 0  # (no timing order asserted: the machine is shared)
    split = out["closed_loop_us_per_update"]
    assert min(split.values()) > 0
    assert out["closed_loop_over_open_loop"] > 0
    where = out["closed_loop_where_the_time_goes"]
    assert where["budget_at_3M_samples_per_s"] == 32 / 3e6 * 1e6
    # (the differences of two timings may be 0 on a loaded machine)
    differences = {"python_arithmetic", "around_the_kernel"}
    assert min(v for k, v in where.items() if k not in differences) > 0
