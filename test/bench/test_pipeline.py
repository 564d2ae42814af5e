"""The pipeline benchmarks: the simulator stream bench, and the DDS run's options (no DDS)."""

from __future__ import annotations

import pytest

from vibrogyro_ros.bench.pipeline import stream_bench


def test_stream_bench_runs_both_configurations() -> None:
    out = stream_bench(n_samples=2000, repeats=1, batch_samples=500)
    assert out["stream_noise_free_samples_per_cpu_s"] > 0
    assert out["stream_all_noise_samples_per_cpu_s"] > 0
    assert out["ratio_stream"] == pytest.approx(
        out["stream_all_noise_samples_per_cpu_s"] / out["stream_noise_free_samples_per_cpu_s"]
    )
    assert out["stream_batch_samples"] == 500.0
    with pytest.raises(ValueError, match="^n_samples:"):
        stream_bench(n_samples=0)
