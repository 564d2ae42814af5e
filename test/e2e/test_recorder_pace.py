"""The recorder keeps pace with the full-rate batches and with a flood of the estimator's imu.

The pipeline benchmark's run (``bench pipeline --out``: ωn = 2π·10 kHz, 32 samples per
period, 1.8 MB batches, every topic recorded) in a subprocess, real DDS; this test's own
node follows ``recorder_status``. At every status, ``/clock``, ``mass_state`` and
``imu_truth`` (one message each per batch) must be written within :data:`MAX_LAG` of the
batches. When the profile sent user data over UDP loopback rather than shared memory, a
batch was ~30 datagrams: the recorder's socket buffer overflowed, and the small messages
lost with it were repaired only at their writers' 3 s heartbeat. The recorder's counts of
them stayed at 0 until sim_node's ``/clock`` back-pressure limit of 50 held the run, and
the recorded real-time factor fell from about 15 to 2 (issue 17). On that main the lag
here is 41 of 41 batches (every one of the run); the test takes 15 s at load 4.

The same run with the estimator's outputs at 10 kHz (its ``decimation`` 32, sim_node's still
32 000) publishes 1000 ``imu`` per batch, 20 000 in all: more than the writer's history and
the recorder's queue hold (10 000). The file must hold every one the estimator reports
published (``imu_published``, followed here). Before the recorder's backlog counted the
estimator's ``imu``, the recorder fell behind without holding the run and lost some
(18 121 of 19 999 written here), and the runner failed after 60 s without progress. 23 s
at load 3 (a 1.8 MB batch and 1000 Imu per 0.1 simulated s: the estimator's own pace).
"""

from __future__ import annotations

import json
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

import pytest
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from mcap.reader import make_reader
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node

from vibrogyro_ros import contract as ct
from vibrogyro_ros.nodes.common import qos_profile

pytestmark = [pytest.mark.e2e, pytest.mark.timeout(180)]

#: Simulated seconds: 40 batches, more than a lost tick's repair takes at full speed.
DURATION = 4.0
#: Most batches the small topics' counts may trail (a message per topic per batch: a
#: recorder that takes them in turn trails by one or two).
MAX_LAG = 10
SMALL = ("/clock", "/mass_state", "/imu_truth")

RUN = """
import json, sys
from vibrogyro_ros.bench.pipeline import pipeline_options
from vibrogyro_ros.runner import run
opts = pipeline_options(duration=float(sys.argv[2]), batch_samples=32000, decimation=32000,
                        omega_z=1.0, timeout=150.0, out=sys.argv[1])
opts.overrides["estimator_node"]["decimation"] = int(sys.argv[3])
print(json.dumps(run(opts)))
"""


def _run_following(
    out: Path, topic: str, *, duration: float, estimator_decimation: int = 32000
) -> tuple[dict[str, Any], list[dict[str, str]]]:
    """The bench pipeline's recorded run (a subprocess), and every ``topic`` status seen."""
    ctx = Context()
    rclpy.init(context=ctx)
    node = Node("recorder_pace_probe", context=ctx)
    seen: list[dict[str, str]] = []

    def on_status(msg: DiagnosticArray) -> None:
        seen.extend({kv.key: kv.value for kv in st.values} for st in msg.status)

    # deeper than the writer's history: every status that reaches this reader is kept
    node.create_subscription(
        DiagnosticArray,
        topic,
        on_status,
        qos_profile(ct.QosSpec(depth=1000, durability="transient_local")),
    )
    executor = SingleThreadedExecutor(context=ctx)
    executor.add_node(node)
    stop = threading.Event()

    def spin() -> None:
        while not stop.is_set():
            executor.spin_once(timeout_sec=0.05)

    spinner = threading.Thread(target=spin, daemon=True)
    spinner.start()
    try:
        argv = [str(out), str(duration), str(estimator_decimation)]
        proc = subprocess.run(
            [sys.executable, "-c", RUN, *argv],
            capture_output=True,
            text=True,
            timeout=170,
            check=False,
        )
    finally:
        stop.set()
        spinner.join(timeout=5.0)
        executor.shutdown(timeout_sec=1.0)
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)
    assert proc.returncode == 0, proc.stderr[-3000:]
    summary = json.loads(proc.stdout)
    assert summary["recording_missing"] == {}
    return summary, seen


def test_small_topics_keep_pace_with_the_full_rate_batches(tmp_path: Path) -> None:
    t0 = time.monotonic()
    summary, seen = _run_following(
        tmp_path / "run.mcap", ct.RECORDER_STATUS.name, duration=DURATION
    )
    during = [
        {k[len("count:") :]: int(v) for k, v in c.items() if k.startswith("count:")}
        for c in seen
        if "count:/mass_state_batch" in c
    ]
    assert len(during) > 10, f"{len(seen)} statuses in {time.monotonic() - t0:.1f} s"
    lag = max(c["/mass_state_batch"] - min(c.get(t, 0) for t in SMALL) for c in during)
    batches = max(c["/mass_state_batch"] for c in during)
    assert batches == summary["batches"]
    assert lag <= MAX_LAG, f"small topics trailed the batches by {lag} of {batches}"


def test_a_flood_of_the_estimators_imu_is_recorded_whole(tmp_path: Path) -> None:
    out = tmp_path / "flood.mcap"
    _, seen = _run_following(out, ct.ESTIMATOR_STATUS.name, duration=2.0, estimator_decimation=32)
    published = max(int(c.get("imu_published", "0")) for c in seen)
    assert published > 2 * ct.RECORDER_BACKLOG  # more than the queues hold
    with out.open("rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None and summary.statistics is not None
    counts = summary.statistics.channel_message_counts
    recorded = {ch.topic: counts.get(cid, 0) for cid, ch in summary.channels.items()}
    assert recorded["/imu"] == published
