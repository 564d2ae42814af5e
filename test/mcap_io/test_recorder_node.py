"""recorder_node with real publishers: SIGINT keeps everything, SIGKILL loses <= one chunk."""

from __future__ import annotations

import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

from vibrogyro_ros.conversions import clock_msg, imu_truth_msg
from vibrogyro_ros.mcap_io import cdr
from vibrogyro_ros.mcap_io.reader import McapStream
from vibrogyro_ros.mcap_io.recover import recover

pytestmark = pytest.mark.timeout(120)

STATUS_QOS_FOR_TEST = QoSProfile(
    depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL
)


def _stamps(path: Path, *, strict: bool) -> dict[str, list[int]]:
    out: dict[str, list[int]] = {}
    with McapStream(path, strict=strict) as s:
        for m in s.messages():
            out.setdefault(m.channel.topic, []).append(cdr.stamp_ns(m.data))
    return out


def test_in_process_recorder_writes_every_message(ctx: Context, tmp_path: Path) -> None:
    from sensor_msgs.msg import Imu

    from vibrogyro_ros.nodes.recorder_node import RecorderNode

    out = tmp_path / "inproc.mcap"
    ns = f"t{os.getpid()}"
    rec = RecorderNode(
        context=ctx,
        namespace=ns,
        parameter_overrides=[
            rclpy.parameter.Parameter("output", value=str(out)),
            rclpy.parameter.Parameter("topics", value=["imu_truth"]),
            rclpy.parameter.Parameter("chunk_duration", value=0.1),
        ],
    )
    pub_node = Node("pub", context=ctx, namespace=ns)
    pub = pub_node.create_publisher(Imu, "imu_truth", 10)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(rec)
    ex.add_node(pub_node)
    deadline = time.monotonic() + 10
    while pub.get_subscription_count() == 0 and time.monotonic() < deadline:
        ex.spin_once(timeout_sec=0.05)
    settle = time.monotonic() + 0.5  # let the subscription match the publisher back
    while time.monotonic() < settle:
        ex.spin_once(timeout_sec=0.05)
    n = 200
    for k in range(n):
        pub.publish(imu_truth_msg(t=0.01 * k, omega=(0, 0, 0.1), phi=0.001 * k, frame_id="g"))
        ex.spin_once(timeout_sec=0)
    while rec.message_count < n and time.monotonic() < deadline:
        ex.spin_once(timeout_sec=0.05)
    from diagnostic_msgs.msg import DiagnosticArray

    status: list[DiagnosticArray] = []
    pub_node.create_subscription(
        DiagnosticArray, "recorder_status", status.append, STATUS_QOS_FOR_TEST
    )

    def latest() -> dict[str, str]:
        return {kv.key: kv.value for kv in status[-1].status[0].values} if status else {}

    while latest().get("messages") != str(n) and time.monotonic() < deadline:
        ex.spin_once(timeout_sec=0.05)
    rec.close()
    ex.shutdown()
    values = latest()
    assert values[f"count:/{ns}/imu_truth"] == str(n)
    # the subscription's side of discovery: one writer matched (what the runner waits for)
    assert values[f"publishers:/{ns}/imu_truth"] == "1"
    assert float(values[f"last_t:/{ns}/imu_truth"]) == pytest.approx(0.01 * (n - 1))
    got = _stamps(out, strict=True)
    assert got == {f"/{ns}/imu_truth": [round(0.01 * k * 1e9) for k in range(n)]}


def test_recorder_parameters_are_fixed_for_the_recording(ctx: Context, tmp_path: Path) -> None:
    # What the file is and how it is written cannot change while it is open: refused, with
    # a range on the chunk duration (a start-up value outside it is refused too).
    from vibrogyro_ros.nodes.recorder_node import RecorderNode

    out = tmp_path / "fixed.mcap"
    rec = RecorderNode(
        context=ctx, parameter_overrides=[rclpy.parameter.Parameter("output", value=str(out))]
    )
    try:
        for name, value in (("chunk_duration", -1.0), ("chunk_duration", 2.0), ("output", "x")):
            r = rec.set_parameters([rclpy.parameter.Parameter(name, value=value)])[0]
            assert not r.successful, name
        assert rec.get_parameter("chunk_duration").value == 1.0
        d = rec.describe_parameter("chunk_duration")
        assert d.read_only and d.floating_point_range[0].from_value == 1e-3
    finally:
        rec.close()
        rec.destroy_node()
    # refused by name before rclpy's declaration (its error would not name the field first)
    with pytest.raises(ValueError, match=r"^chunk_duration: must be in \[0\.001, 3600\]"):
        RecorderNode(
            context=ctx,
            parameter_overrides=[
                rclpy.parameter.Parameter("output", value=str(tmp_path / "y.mcap")),
                rclpy.parameter.Parameter("chunk_duration", value=-1.0),
            ],
        )


def _start_recorder(out: Path, ns: str, chunk: float) -> subprocess.Popen[bytes]:
    cmd = [
        sys.executable, "-m", "vibrogyro_ros.nodes.recorder_node", "--ros-args",
        "-r", f"__ns:=/{ns}",
        "-p", f"output:={out}",
        "-p", "topics:=[imu_truth, /clock]",
        "-p", f"chunk_duration:={chunk}",
        "-p", "compression:=zstd",
    ]  # fmt: skip
    return subprocess.Popen(cmd, stderr=subprocess.PIPE)


def _wait_recorded(
    ctx: Context, ns: str, proc: subprocess.Popen[bytes], *, count: int, timeout: float = 30.0
) -> None:
    """Wait until the recorder's ``recorder_status`` reports ``count`` imu_truth messages."""
    from diagnostic_msgs.msg import DiagnosticArray

    node = Node("status_probe", context=ctx, namespace=ns)
    status: list[DiagnosticArray] = []
    node.create_subscription(DiagnosticArray, "recorder_status", status.append, STATUS_QOS_FOR_TEST)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    key = f"count:/{ns}/imu_truth"
    deadline = time.monotonic() + timeout
    try:
        while True:
            vals = {kv.key: kv.value for kv in status[-1].status[0].values} if status else {}
            if int(vals.get(key, "0")) >= count:
                return
            assert proc.poll() is None, proc.stderr.read() if proc.stderr else ""
            assert time.monotonic() < deadline, f"recorder reported {vals.get(key)} of {count}"
            ex.spin_once(timeout_sec=0.05)
    finally:
        ex.shutdown()
        node.destroy_node()


def _publish_until(
    ctx: Context,
    ns: str,
    proc: subprocess.Popen[bytes],
    *,
    count: int,
    period: float,
    stop: Any = None,
) -> list[float]:
    """Publish imu_truth + /clock at sim step 0.01 s; return the wall time of each send.

    ``stop`` (a threading.Event) ends the sending early, and so does the recorder's exit.
    """
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import Imu

    node = Node("pub", context=ctx, namespace=ns)
    pub = node.create_publisher(Imu, "imu_truth", 10)
    clk = node.create_publisher(
        Clock, "/clock", QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT)
    )
    deadline = time.monotonic() + 30
    while pub.get_subscription_count() == 0 or clk.get_subscription_count() == 0:
        assert proc.poll() is None, proc.stderr.read() if proc.stderr else ""
        assert time.monotonic() < deadline, "recorder never subscribed"
        time.sleep(0.05)
    # A matched publisher does not mean the subscriber has matched it back yet.
    time.sleep(1.0)
    sent = []
    for k in range(count):
        if stop is not None and (stop.is_set() or proc.poll() is not None):
            break
        pub.publish(imu_truth_msg(t=0.01 * k, omega=(0, 0, 0.2), phi=0.002 * k, frame_id="g"))
        clk.publish(clock_msg(0.01 * k))
        sent.append(time.monotonic())
        time.sleep(period)
    node.destroy_node()
    return sent


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_signal_finishes_the_file_with_every_message(
    ctx: Context, tmp_path: Path, sig: signal.Signals
) -> None:
    out = tmp_path / "sig.mcap"
    ns = f"s{os.getpid()}{int(sig)}"
    proc = _start_recorder(out, ns, 0.1)
    try:
        n = 150
        _publish_until(ctx, ns, proc, count=n, period=0.002)
        _wait_recorded(ctx, ns, proc, count=n)  # every message written before the signal
        proc.send_signal(sig)
        assert proc.wait(timeout=20) == 0
    finally:
        if proc.poll() is None:
            proc.kill()
    got = _stamps(out, strict=True)
    want = [round(0.01 * k * 1e9) for k in range(n)]
    assert got[f"/{ns}/imu_truth"] == want
    # /clock is best effort; on loopback nothing is dropped, but order is what matters
    assert got["/clock"] == sorted(got["/clock"]) and len(got["/clock"]) >= 0.9 * n
    from mcap.reader import make_reader

    with open(out, "rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None and summary.statistics is not None
    assert summary.statistics.message_count == n + len(got["/clock"])
    assert summary.chunk_indexes, "file must be indexed"


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_a_signal_amid_traffic_drains_and_exits_cleanly(
    ctx: Context, tmp_path: Path, sig: signal.Signals
) -> None:
    # With messages still arriving, the stop timer raised again inside the drain: exit 1
    # with a traceback, the drain cut short. The stop now ends in a complete file, exit 0.
    import threading

    out = tmp_path / "busy.mcap"
    ns = f"b{os.getpid()}{int(sig)}"
    proc = _start_recorder(out, ns, 0.1)
    stop = threading.Event()
    sender = threading.Thread(
        target=lambda: _publish_until(ctx, ns, proc, count=4000, period=0.001, stop=stop)
    )
    sender.start()
    try:
        _wait_recorded(ctx, ns, proc, count=200)
        proc.send_signal(sig)  # while the sender goes on
        rc = proc.wait(timeout=30)
        err = proc.stderr.read().decode() if proc.stderr else ""
        assert rc == 0, err
        assert "Traceback" not in err
    finally:
        stop.set()
        sender.join(timeout=30)
        if proc.poll() is None:
            proc.kill()
    got = _stamps(out, strict=True)[f"/{ns}/imu_truth"]
    assert len(got) >= 200 and got == sorted(got)


def test_sigkill_at_random_points_loses_at_most_the_open_chunk(
    ctx: Context, tmp_path: Path
) -> None:
    rng = random.Random(4)
    chunk = 0.1  # simulation seconds; sim step 0.01 s: 10 messages per topic per chunk
    for trial in range(3):
        out = tmp_path / f"kill{trial}.mcap"
        ns = f"k{os.getpid()}x{trial}"
        proc = _start_recorder(out, ns, chunk)
        count = rng.randint(60, 240)
        try:
            _publish_until(ctx, ns, proc, count=count, period=0.004)
            # The recorder has every message (its status says so); the kill comes at a
            # random moment of its chunk timer after that.
            _wait_recorded(ctx, ns, proc, count=count)
            time.sleep(rng.uniform(0.0, 0.3))
            proc.send_signal(signal.SIGKILL)
            proc.wait(timeout=10)
        finally:
            if proc.poll() is None:
                proc.kill()
        with pytest.raises(ValueError, match=r"truncated|interrupted|footer"):
            _stamps(out, strict=True)
        got = _stamps(out, strict=False).get(f"/{ns}/imu_truth", [])
        want = [round(0.01 * k * 1e9) for k in range(count)]
        # What survives is an exact prefix of what was sent ...
        assert got == want[: len(got)]
        # ... and all of it but the open chunk (10 messages a chunk, plus one on its edge).
        assert len(got) >= count - round(chunk / 0.01) - 1
        fixed = tmp_path / f"fixed{trial}.mcap"
        report = recover(out, fixed)
        assert not report.source_complete
        again = _stamps(fixed, strict=True)
        assert again.get(f"/{ns}/imu_truth", []) == got
