"""The flood benchmark on a short run: both runs complete and its JSON says what was refused.

About 15 s: two rate runs of 1 s simulated (node start-up is most of it), one under a flood
from a separate process. The only test of the benchmark's flood process and its JSON.
"""

from __future__ import annotations

import argparse

import pytest

from vibrogyro_ros.bench.flood import TARGET_RATIO, run

pytestmark = pytest.mark.timeout(240)


def test_the_flood_benchmark_reports_both_runs_and_the_refusals() -> None:
    out = run(argparse.Namespace(duration=1.0, rate=500.0, repeats=1, timeout=120.0))
    assert out["benchmark"] == "flood" and out["target_ratio"] == TARGET_RATIO
    clean, flood = out["clean_runs"][0], out["flood_runs"][0]
    assert clean["knots_refused"] == {} and clean["dropped_batches"] == 0
    # the flood's knots were refused, counted, and changed nothing of the data
    assert sum(flood["knots_refused"].values()) > 0
    assert set(flood["knots_refused"]) <= {"publisher", "ahead", "nonfinite"}
    assert flood["dropped_batches"] == 0
    assert flood["flood_sent"] >= sum(flood["knots_refused"].values())
    assert flood["flood_rate_sent"] > 0.0
    assert flood["rate_error_rms"] == clean["rate_error_rms"]
    assert out["ratio"] == pytest.approx(
        out["real_time_factor_flood"] / out["real_time_factor_clean"]
    )
