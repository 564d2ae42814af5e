"""``vibrogyro run --out``'s check of its recording: what each topic must hold, what it misses."""

from __future__ import annotations

from pathlib import Path

from vibrogyro_ros.mcap_io.writer import RecordingWriter
from vibrogyro_ros.runner.monitor import Monitor
from vibrogyro_ros.runner.recording import (
    expected_counts,
    imu_published,
    recorded_counts,
    recording_check,
)

TOPICS = {
    "/mass_state_batch": "std_msgs/msg/Float64MultiArray",
    "/mass_state": "sensor_msgs/msg/JointState",
    "/imu_truth": "sensor_msgs/msg/Imu",
    "/imu": "sensor_msgs/msg/Imu",
    "/clock": "rosgraph_msgs/msg/Clock",
    "/identification": "diagnostic_msgs/msg/DiagnosticArray",
}


def _recording(path: Path, counts: dict[str, int]) -> Path:
    with RecordingWriter(path) as w:
        for topic, type_name in TOPICS.items():
            w.add_channel(topic, type_name)
        for topic, n in counts.items():
            for k in range(n):
                w.write(topic, b"\0" * 8, log_time=k)
    return path


def _monitor(imu: int, truth: int, clock: int) -> Monitor:
    mon = Monitor()
    mon.imu_count = imu
    mon.truth_count = truth
    mon.clock_count = clock
    return mon


def test_expected_counts_come_from_the_run_not_the_recorder() -> None:
    # 100 samples, decimation 8: outputs at k = 4, 12, …, 100 > 96 → 12
    mon = _monitor(imu=11, truth=12, clock=5)
    want = expected_counts(mon, {"samples": 100, "batches": 5}, decimation=8)
    assert want == {"mass_state_batch": 5, "mass_state": 12, "imu_truth": 12, "imu": 11,
                    "/clock": 5}  # fmt: skip


def test_the_imu_expected_is_what_the_estimator_published_not_what_the_runner_saw() -> None:
    # the runner's reader lost some (a viewer's QoS): the estimator's count is the run's
    mon = _monitor(imu=11, truth=12, clock=5)
    mon.status = {"imu_published": "20"}
    assert imu_published(mon) == 20
    assert expected_counts(mon, {"samples": 100, "batches": 5}, decimation=8)["imu"] == 20
    mon.status = {"imu_published": "x"}  # an unreadable count: what the runner saw
    assert imu_published(mon) == 11


def test_a_complete_recording_misses_nothing_and_a_short_one_says_what(tmp_path: Path) -> None:
    mon = _monitor(imu=11, truth=12, clock=5)
    run = {"samples": 100, "batches": 5}
    full = {"/mass_state_batch": 5, "/mass_state": 12, "/imu_truth": 12, "/imu": 11, "/clock": 5}
    ok = recording_check(_recording(tmp_path / "ok.mcap", full), mon, run, 8)
    assert ok["recording_missing"] == {}
    # the summary counts every topic, the one without messages too
    assert ok["recorded"] == {**full, "/identification": 0}
    short = {**full, "/mass_state": 9, "/imu": 10}
    bad = recording_check(_recording(tmp_path / "short.mcap", short), mon, run, 8)
    assert bad["recording_missing"] == {"mass_state": 3, "imu": 1}


def test_a_file_without_a_summary_misses_everything(tmp_path: Path) -> None:
    broken = tmp_path / "broken.mcap"
    broken.write_bytes(b"\x89MCAP0\r\n")
    assert recorded_counts(broken) == {}
    mon = _monitor(imu=1, truth=1, clock=1)
    res = recording_check(broken, mon, {"samples": 10, "batches": 1}, 8)
    assert res["recording_missing"]["mass_state_batch"] == 1
