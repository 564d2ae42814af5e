"""The pipeline benchmark: the DDS run's options and its report (no DDS)."""

from __future__ import annotations

import pytest

from vibrogyro_ros.bench.pipeline import (
    BENCH_OMEGA_N,
    pipeline_options,
    pipeline_report,
)


def test_pipeline_options_run_the_sim_on_a_constant_rate_without_a_profile() -> None:
    opts = pipeline_options(
        duration=0.5, batch_samples=32000, decimation=16000, omega_z=1.5, timeout=60.0
    )
    assert opts.mode == "rate" and opts.duration == 0.5 and opts.timeout == 60.0
    assert opts.without == ("profile_node",)
    sim, est = opts.overrides["sim_node"], opts.overrides["estimator_node"]
    assert sim["rate_source"] == "parameter" and sim["omega_z"] == 1.5
    assert sim["batch_samples"] == 32000 and sim["decimation"] == est["decimation"] == 16000
    assert sim["omega_n"] == est["omega_n"] == BENCH_OMEGA_N and est["omega_z0"] == 1.5


def test_pipeline_report_meets_the_target_only_with_every_sample_and_the_rate() -> None:
    summary = {
        "samples": 100,
        "samples_expected": 100,
        "missing_samples": 0,
        "dropped_batches": 0,
        "real_time_factor": 12.0,
        "dt": 3.125e-6,
        "sim_time": 0.5,
        "batches": 4,
        "imu_messages": 5,
        "exit_codes": {},
    }
    out = pipeline_report(summary, batch_samples=32000, decimation=32000)
    assert out["every_sample_delivered"] and out["target_met"]
    assert out["samples_per_second"] == pytest.approx(12.0 / 3.125e-6)
    assert out["omega_n_hz"] == 10000.0 and out["samples_per_period"] == 32
    slow = pipeline_report({**summary, "real_time_factor": 9.0}, batch_samples=1, decimation=1)
    assert slow["every_sample_delivered"] and not slow["target_met"]
    lossy = pipeline_report({**summary, "missing_samples": 3}, batch_samples=1, decimation=1)
    assert not lossy["every_sample_delivered"] and not lossy["target_met"]
