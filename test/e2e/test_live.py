"""``vibrogyro run --live``: a Foxglove WebSocket client watches a run as it happens.

The client speaks the Foxglove WebSocket protocol itself (the ``websockets`` package, the
``foxglove.sdk.v1`` subprotocol): it reads the server's channel advertisements, subscribes
to ``/imu`` and collects the binary message frames until the run ends and the server
closes. Each frame's CDR payload is decoded with rosbags (independent of the project's
code) and compared with the run's own recording: the same bytes, in the same order, with
the simulation time as the frame's timestamp.
"""

from __future__ import annotations

import asyncio
import json
import socket
import struct
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest

websockets = pytest.importorskip("websockets")
from mcap.reader import make_reader  # noqa: E402
from rosbags.typesys import Stores, get_typestore  # noqa: E402

pytestmark = [pytest.mark.e2e, pytest.mark.timeout(180)]

VIBROGYRO = [sys.executable, "-m", "vibrogyro_ros.cli.main"]
DURATION = 1.5  # simulated s; the live run is paced to 1x, so about as much wall time
SUBPROTOCOL = "foxglove.sdk.v1"
OP_MESSAGE_DATA, OP_TIME = 0x01, 0x02


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


async def _watch(
    port: int, topic: str, run: subprocess.Popen[str], deadline: float
) -> dict[str, Any]:
    """Connect (retrying until the run serves), subscribe to ``topic``, collect until closed."""
    while True:
        try:
            ws = await websockets.connect(
                f"ws://127.0.0.1:{port}", subprotocols=[SUBPROTOCOL], max_size=None
            )
            break
        except OSError:
            if time.monotonic() > deadline or run.poll() is not None:
                raise
            await asyncio.sleep(0.05)
    out: dict[str, Any] = {"channels": {}, "messages": [], "times": [], "server": None}
    async with ws:
        try:
            async for frame in ws:
                if isinstance(frame, str):
                    msg = json.loads(frame)
                    if msg["op"] == "serverInfo":
                        out["server"] = msg
                    elif msg["op"] == "advertise":
                        for ch in msg["channels"]:
                            out["channels"][ch["topic"]] = ch
                            if ch["topic"] == topic:
                                sub = {"id": 7, "channelId": ch["id"]}
                                await ws.send(
                                    json.dumps({"op": "subscribe", "subscriptions": [sub]})
                                )
                elif frame[0] == OP_MESSAGE_DATA:
                    sub_id, stamp = struct.unpack_from("<IQ", frame, 1)
                    assert sub_id == 7
                    out["messages"].append((stamp, bytes(frame[13:])))
                elif frame[0] == OP_TIME:
                    out["times"].append(struct.unpack_from("<Q", frame, 1)[0])
        except websockets.ConnectionClosed:
            pass  # the run ended and stopped its server
    return out


def _recorded(path: Path, topic: str) -> list[tuple[int, bytes]]:
    with path.open("rb") as f:
        return [(m.log_time, m.data) for _, ch, m in make_reader(f).iter_messages(topics=[topic])]


def test_a_client_subscribes_to_imu_and_decodes_the_run(tmp_path: Path) -> None:
    port = _free_port()
    rec = tmp_path / "run.mcap"
    run = subprocess.Popen(
        [*VIBROGYRO, "run", "--duration", str(DURATION), "--live-port", str(port)]
        + ["--out", str(rec), "--json"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        seen = asyncio.run(_watch(port, "/imu", run, time.monotonic() + 120))
        stdout, stderr = run.communicate(timeout=120)
    finally:
        if run.poll() is None:
            run.kill()
            run.wait()
    assert run.returncode == 0, stderr
    summary = json.loads(stdout)
    assert summary["live"] == f"ws://127.0.0.1:{port}"
    assert summary["exit_codes"]["live_bridge"] == 0

    assert seen["server"]["capabilities"] == ["time"]
    imu = seen["channels"]["/imu"]
    assert (imu["encoding"], imu["schemaName"], imu["schemaEncoding"]) == (
        "cdr",
        "sensor_msgs/msg/Imu",
        "ros2msg",
    )
    assert "geometry_msgs/Quaternion orientation" in imu["schema"]
    assert "/mass_state_batch" not in seen["channels"]  # the full-rate blocks are not served

    # every Imu from the moment the client subscribed: a contiguous tail of the recording
    recorded = _recorded(rec, "/imu")
    got = seen["messages"]
    assert len(recorded) == summary["imu_messages"] > 100
    assert len(got) >= len(recorded) // 2, (len(got), len(recorded))
    tail = recorded[len(recorded) - len(got) :]
    assert got == tail, [i for i, (a, b) in enumerate(zip(got, tail, strict=True)) if a != b][:5]

    store = get_typestore(Stores.ROS2_KILTED)
    prev = -1
    for stamp, raw in got:
        m = store.deserialize_cdr(raw, "sensor_msgs/msg/Imu")
        assert m.header.frame_id == "gyro_link"
        assert m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec == stamp > prev
        prev = stamp
    # the last estimate is the end of the run; the server's clock is the simulation's (it
    # follows /clock, which is read best effort as clock followers read it: the last tick or
    # two may be lost on a loaded machine, a block being 0.1 s)
    assert got[-1][0] == pytest.approx(DURATION * 1e9, abs=0.02e9)
    times = seen["times"]
    assert times == sorted(times) and round((DURATION - 0.25) * 1e9) <= times[-1], times
    assert times[-1] <= round(DURATION * 1e9)


def test_a_busy_port_is_one_line_and_exit_2() -> None:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        port = s.getsockname()[1]
        p = subprocess.run(
            [sys.executable, "-m", "vibrogyro_ros.nodes.live_bridge", "--ros-args"]
            + ["-p", f"port:={port}"],
            capture_output=True,
            text=True,
            timeout=60,
            check=False,
        )
    assert p.returncode == 2, p.stderr
    lines = [ln for ln in p.stderr.splitlines() if "error" in ln]
    # (the node's name starting the line is issue 19's finding 1, fixed in nodes/common.py)
    assert len(lines) == 1 and ": error: port: cannot serve on 127.0.0.1" in lines[0], p.stderr
    assert "Traceback" not in p.stderr


@pytest.mark.parametrize("port", ["0", "65536", "http"])
def test_a_bad_live_port_is_one_line_and_exit_2(port: str) -> None:
    cmd = [*VIBROGYRO, "run", "--live-port", port]
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=60, check=False)
    assert p.returncode == 2 and "--live-port" in p.stderr and "Traceback" not in p.stderr
