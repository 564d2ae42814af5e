"""The recorder writes the small topics as they come while the full-rate batches saturate it.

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
"""

from __future__ import annotations

import json
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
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
opts = pipeline_options(duration={duration}, batch_samples=32000, decimation=32000,
                        omega_z=1.0, timeout=150.0, out=sys.argv[1])
print(json.dumps(run(opts)))
"""


def test_small_topics_keep_pace_with_the_full_rate_batches(tmp_path: Path) -> None:
    ctx = Context()
    rclpy.init(context=ctx)
    node = Node("recorder_pace_probe", context=ctx)
    seen: list[dict[str, int]] = []

    def on_status(msg: DiagnosticArray) -> None:
        for st in msg.status:
            counts = {
                kv.key[len("count:") :]: int(kv.value)
                for kv in st.values
                if kv.key.startswith("count:")
            }
            seen.append(counts)

    # deeper than the writer's 1: every status that reaches this reader is kept
    node.create_subscription(
        DiagnosticArray,
        ct.RECORDER_STATUS.name,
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
    out = tmp_path / "run.mcap"
    try:
        t0 = time.monotonic()
        proc = subprocess.run(
            [sys.executable, "-c", RUN.format(duration=DURATION), str(out)],
            capture_output=True,
            text=True,
            timeout=170,
            check=False,
        )
        wall = time.monotonic() - t0
    finally:
        stop.set()
        spinner.join(timeout=5.0)
        executor.shutdown(timeout_sec=1.0)
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)
    assert proc.returncode == 0, proc.stderr[-3000:]
    summary = json.loads(proc.stdout)
    assert summary["recording_missing"] == {}
    during = [c for c in seen if "/mass_state_batch" in c]
    assert len(during) > 10, f"{len(seen)} recorder_status messages seen in {wall:.1f} s"
    lag = max(c["/mass_state_batch"] - min(c.get(t, 0) for t in SMALL) for c in during)
    batches = max(c["/mass_state_batch"] for c in during)
    assert batches == summary["batches"]
    assert lag <= MAX_LAG, f"small topics trailed the batches by {lag} of {batches}"
