"""Fixtures of the MCAP tests: message builders and small recordings made with real bytes."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from vibrogyro_ros.mcap_io.writer import RecordingWriter, WriterOptions


def imu_bytes(t: float, rate: float, yaw: float) -> bytes:
    from rclpy.serialization import serialize_message

    from vibrogyro_ros.conversions import imu_truth_msg

    return bytes(
        serialize_message(imu_truth_msg(t=t, omega=(0.0, 0.0, rate), phi=yaw, frame_id="gyro"))
    )


def batch_bytes(t0: float, dt: float, n: int) -> bytes:
    from rclpy.serialization import serialize_message

    from vibrogyro_ros.conversions import batch_msg

    t = t0 + dt * np.arange(n)
    state = np.column_stack([np.cos(t), np.sin(t), -np.sin(t), np.cos(t)])
    return bytes(serialize_message(batch_msg(t, state, np.zeros((n, 2)))))


@pytest.fixture
def make_recording(tmp_path: Path) -> Callable[..., Path]:
    """Write a small recording of ``imu``, ``imu_truth`` and batches; return its path."""

    def make(
        name: str = "rec.mcap",
        *,
        seconds: float = 2.0,
        compression: str = "none",
        chunk_duration: float = 0.25,
        rate_hz: float = 50.0,
    ) -> Path:
        path = tmp_path / name
        with RecordingWriter(
            path,
            options=WriterOptions(compression=compression, chunk_duration=chunk_duration),
            config={"test": True, "resonator": {"k_xx": 4.0, "k_yy": 4.0, "k_xy": 0.0}},
        ) as w:
            for topic, type_name in (
                ("/imu", "sensor_msgs/msg/Imu"),
                ("/imu_truth", "sensor_msgs/msg/Imu"),
                ("/mass_state_batch", "std_msgs/msg/Float64MultiArray"),
            ):
                w.add_channel(topic, type_name)
            for k in range(round(seconds * rate_hz)):
                t = k / rate_hz
                w.write("/imu_truth", imu_bytes(t, 0.5, 0.5 * t))
                w.write("/imu", imu_bytes(t, 0.5 + 1e-3 * np.sin(7 * k), 0.5 * t))
                w.write("/mass_state_batch", batch_bytes(t, 1.0 / (4 * rate_hz), 4))
        return path

    return make
