"""``vibrogyro bench campaign`` prints its JSON: throughputs, overhead, speedup, targets."""

from __future__ import annotations

import json

import pytest

from vibrogyro_ros.cli.main import main


def test_the_campaign_benchmark_prints_its_figures(capsys: pytest.CaptureFixture[str]) -> None:
    args = ["bench", "campaign", "--runs", "2", "--duration", "0.05", "--chunk", "0.03"]
    assert main(args) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["runs"] == 2 and out["rows_identical"] is True
    for key, workers in (("one_worker", 1), ("two_workers", 2)):
        r = out[key]
        assert r["workers"] == workers and r["tasks"] == 2 * 3
        # the runs' compute happens within the wall time of the workers
        assert 0.0 <= r["overhead"] < 1.0
        assert r["runs_per_s"] == pytest.approx(2 / r["wall_s"])
    assert out["speedup"] == pytest.approx(
        out["two_workers"]["runs_per_s"] / out["one_worker"]["runs_per_s"]
    )
    assert out["targets"]["met"] is False  # 2 runs are not the >= 20 the targets ask for
    # the machine's ceiling, from the same runs in a plain process pool
    pool = out["pool_wall_s"]
    assert pool["one_process"] > 0 and pool["two_processes"] > 0
    assert out["ceiling_speedup"] == pytest.approx(pool["one_process"] / pool["two_processes"])
    assert out["speedup_of_ceiling"] == pytest.approx(out["speedup"] / out["ceiling_speedup"])
