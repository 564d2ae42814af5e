"""The reading benchmark runs each variant end to end on a tiny recording (not a timed test)."""

from __future__ import annotations

from pathlib import Path

from vibrogyro_ros.bench import mcap, mcap_read


def test_every_variant_reads_the_same_recording(tmp_path: Path) -> None:
    path = tmp_path / "tiny.mcap"
    mcap._record(str(path), 0.2, "none", mcap.SAMPLES_PER_PERIOD)
    out = mcap_read.measure(path, baseline=None, rounds=1)
    assert set(out["summary"]) == {"this", "this_rosbags_imu", "this_breakup_chunk"}
    runs = [r[0] for r in out["runs"].values()]
    # every variant reads every message and computes the same analysis
    assert {r["read"]["messages"] for r in runs} == {round(0.2 * 3200)}
    assert len({r["analyze"]["rate_error_rms"] for r in runs}) == 1
    assert all(r["analyze"]["imu_samples"] > 0 for r in runs)
