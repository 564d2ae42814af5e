"""The MCAP benchmark command runs end to end on a tiny run (not a timed test)."""

from __future__ import annotations

import argparse
from pathlib import Path

from rclpy.serialization import serialize_message

from vibrogyro_ros import conversions as cv
from vibrogyro_ros.bench import mcap as bench
from vibrogyro_ros.mcap_io import cdr


def test_imu_encoder_gives_the_serializer_bytes() -> None:
    enc = bench._ImuEncoder("gyro_link")
    got = cdr.zero_padding(enc.encode(1_234_567_890, 0.7, -0.25), "sensor_msgs/msg/Imu")
    msg = cv.imu_truth_msg(t=1.23456789, omega=(0.0, 0.0, -0.25), phi=0.7, frame_id="gyro_link")
    want = cdr.zero_padding(bytes(serialize_message(msg)), "sensor_msgs/msg/Imu")
    assert got == want


def test_bench_reports_every_phase(tmp_path: Path) -> None:
    out = bench.run(argparse.Namespace(duration=0.5, record_seconds=0.2, out_dir=str(tmp_path)))
    for phase in ("record_none", "record_zstd", "record_lz4"):
        assert out[phase]["messages"] > 0 and out[phase]["msgs_per_s"] > 0
        assert out[phase]["peak_rss_MB"] > 0
    assert out["record_none"]["messages"] == round(0.5 * 3200)
    for phase in ("analyze_long", "analyze_short"):
        assert out[phase]["imu_samples"] > 0 and out[phase]["samples_per_s"] > 0
    assert not list(tmp_path.iterdir())  # files removed unless keep
