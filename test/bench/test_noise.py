"""The noise benchmark (bench/noise.py): both throughputs and the ratios derived from them."""

from __future__ import annotations

import pytest

from vibrogyro_ros.bench.noise import bench, stream_bench


def test_bench_reports_both_throughputs() -> None:
    out = bench(n_samples=20_000, repeats=2)
    for run in ("noise_free", "all_noise", "all_noise_drive_hold_1"):
        assert out[f"{run}_samples_per_s"] > 0 and out[f"{run}_samples_per_cpu_s"] > 0
    # the ratio is of wall-clock rates (throughput), the CPU-time ones beside it
    assert out["ratio"] == pytest.approx(
        out["all_noise_samples_per_s"] / out["noise_free_samples_per_s"]
    )
    assert out["ratio_cpu"] == pytest.approx(
        out["all_noise_samples_per_cpu_s"] / out["noise_free_samples_per_cpu_s"]
    )
    assert out["ratio_one_thread"] == pytest.approx(
        out["all_noise_one_thread_samples_per_cpu_s"] / out["noise_free_samples_per_cpu_s"]
    )
    assert out["ratio_drive_hold_1"] == pytest.approx(
        out["all_noise_drive_hold_1_samples_per_s"] / out["noise_free_samples_per_s"]
    )
    assert out["worker_threads"] == (1.0 if out["available_cpus"] >= 2 else 0.0)
    # Two repeats: the medians are means, so the ratio of the mean rates is a mediant of the
    # two repeats' own ratios and lies between them.
    assert out["ratio_repeat_min"] <= out["ratio"] <= out["ratio_repeat_max"]
    # the floor: noise-free time plus the eight normals' time alone
    free_s = 1.0 / out["noise_free_samples_per_cpu_s"]
    assert out["normals_cpu_s_per_sample"] > 0
    assert out["ratio_normals_only"] == pytest.approx(
        free_s / (free_s + out["normals_cpu_s_per_sample"])
    )
    # ... and the one-thread all-noise time less the normals' time
    all_s = 1.0 / out["all_noise_one_thread_samples_per_cpu_s"]
    # (on a loaded machine the two timings can cross: the bench clamps the difference)
    assert out["ratio_without_normals"] == pytest.approx(
        free_s / max(all_s - out["normals_cpu_s_per_sample"], 1e-12)
    )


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
