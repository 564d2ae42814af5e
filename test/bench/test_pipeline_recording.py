"""``bench pipeline --out``'s recording object: the recorded run beside the baseline (no DDS)."""

from __future__ import annotations

import pytest

from vibrogyro_ros.bench.pipeline import pipeline_options, recording_report


def _summary(**kw: object) -> dict[str, object]:
    base: dict[str, object] = {
        "samples": 100, "samples_expected": 100, "dt": 3.125e-6, "real_time_factor": 12.0,
        "wall_time": 2.0, "recording": "x.mcap", "recorded": {"/imu": 5},
        "recording_missing": {}, "exit_codes": {},
    }  # fmt: skip
    base.update(kw)
    return base


def test_the_recorded_run_is_reported_beside_the_baseline() -> None:
    opts = pipeline_options(
        duration=1.0, batch_samples=32000, decimation=32000, omega_z=1.0, timeout=60.0, out="f"
    )
    assert opts.out == "f"
    r = recording_report(_summary(), {"real_time_factor": 25.0}, file_bytes=4_000_000)
    assert r["real_time_factor"] == 12.0 and r["real_time_factor_without_recording"] == 25.0
    assert r["recorder_bytes_per_s"] == pytest.approx(2e6)
    # 7 doubles per sample at dt = 3.125 µs: 17.92 MB per simulated second
    assert r["batch_bytes_per_sim_s"] == pytest.approx(17.92e6)
    assert r["every_message_kept"] and r["target_met"]
    lost = recording_report(_summary(recording_missing={"imu": 2}), {}, file_bytes=1)
    assert not lost["every_message_kept"] and not lost["target_met"]
    slow = recording_report(_summary(real_time_factor=9.0), {}, file_bytes=1)
    assert slow["every_message_kept"] and not slow["target_met"]
    unchecked = _summary()
    del unchecked["recording_missing"]
    assert not recording_report(unchecked, {}, file_bytes=1)["every_message_kept"]
