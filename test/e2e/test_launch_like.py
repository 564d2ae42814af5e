"""``ros2 launch vibrogyro rate.launch.py duration:=...`` as a user runs it, with a recorder.

The launch file runs under a launch-like supervisor (:mod:`_launch_like`): its nodes are
processes over DDS on loopback, a ``recorder_node`` records beside them (``ros2 run``), and
two readers watch ``imu`` as users do: a ``qos_profile_sensor_data`` subscriber (best
effort, depth 5, what IMU consumers and ``ros2 topic hz`` use) and a ``ros2 topic hz``
mirror (ros2topic 0.36: the mean of the inter-arrival times over a window of messages, on the
reader's clock). At the launch file's default pace (1x wall time):

* sim_node ends the bounded run by itself with exit 0, once the estimator and the recorder
  hold it all, and the launch file's ``OnProcessExit`` → ``Shutdown`` stops the rest (every
  exit code 0) — before, sim_node idled and the launch never ended;
* the recording holds every batch to the end and every ``imu`` the estimator published;
* the sensor-data reader receives ≥ 99.9 % of the ``imu`` and the hz reading is within 1 %
  of the true rate — before, ten Imu a batch came at once: 58-60 % and ~56 Hz for 100 Hz.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import rclpy
from _launch_like import Launch
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import Imu

from vibrogyro_ros import conversions as cv
from vibrogyro_ros.mcap_io.reader import McapStream

pytestmark = [pytest.mark.e2e, pytest.mark.timeout(180)]

#: Simulated seconds of the run; the launch file's default pace makes them wall seconds.
DURATION = 6.0
#: How long the launch may take from its start to sim_node's exit (start-up, the run, the
#: drain), wall seconds; without an end by itself it never comes.
BOUND_S = 60.0
#: Messages the sensor-data reader takes before it is judged (1 s): as a user starts
#: ``ros2 topic hz`` once the data flows.
SETTLE = 100


@dataclass
class Readers:
    """The user's readers of ``imu``: stamps and arrival times (ns, the reader's clock)."""

    stamps: list[float] = field(default_factory=list)
    arrivals: list[int] = field(default_factory=list)


@dataclass
class Outcome:
    launch: Launch
    sim_exit_s: float | None
    readers: Readers
    recording: Path
    recorder_code: int


def _hz(arrivals: list[int], window: int = 10000) -> float:
    """``ros2 topic hz``: 1 / mean of the last ``window`` inter-arrival times (its default)."""
    deltas = np.diff(np.asarray(arrivals[-(window + 1) :], dtype=np.int64)) * 1e-9
    return float(1.0 / deltas.mean())


@pytest.fixture(scope="module")
def launched(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Outcome]:
    work = tmp_path_factory.mktemp("launch")
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    out = work / "run.mcap"
    recorder = subprocess.Popen(
        [
            sys.executable, "-m", "vibrogyro_ros.nodes.recorder_node",
            "--ros-args", "-p", f"output:={out}",
            # not the profile: a recorder matched first would start profile_node (it waits
            # for one reader) before sim_node subscribes, and the sim miss the first knots
            "-p", "topics:=[mass_state_batch, imu]",
        ],
        env=env,
        stdout=(work / "recorder.log").open("wb"),
        stderr=subprocess.STDOUT,
    )  # fmt: skip
    ctx = Context()
    rclpy.init(context=ctx, args=[])
    node = Node("imu_user", context=ctx)
    readers = Readers()

    def on_imu(msg: Imu) -> None:
        readers.arrivals.append(node.get_clock().now().nanoseconds)
        readers.stamps.append(cv.stamp_seconds(msg.header.stamp))

    node.create_subscription(Imu, "imu", on_imu, qos_profile_sensor_data)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    spinning = threading.Thread(target=ex.spin, daemon=True)
    spinning.start()
    launch = Launch(arguments={"mode": "rate", "duration": str(DURATION)}, env=env, workdir=work)
    try:
        t0 = time.monotonic()
        launch.start()
        while launch.running() and time.monotonic() - t0 < BOUND_S:
            launch.poll()
            time.sleep(0.05)
        launch.poll()
        sim_exit = launch.exit_times.get("sim_node")
        if launch.running():
            launch.shutdown("the test's bound")
        recorder.send_signal(signal.SIGINT)
        code = recorder.wait(timeout=60)
        yield Outcome(
            launch=launch,
            sim_exit_s=None if sim_exit is None else sim_exit - t0,
            readers=readers,
            recording=out,
            recorder_code=code,
        )
    finally:
        launch.shutdown("the test's end")
        if recorder.poll() is None:
            recorder.kill()
        ex.shutdown()
        node.destroy_node()
        ctx.try_shutdown()
        spinning.join(timeout=5)


def _recorded(path: Path) -> dict[str, list[Any]]:
    got: dict[str, list[Any]] = {"imu": [], "mass_state_batch": []}
    with McapStream(path) as stream:
        for m in stream.messages(topics=lambda t: t.lstrip("/") in got):
            got[m.channel.topic.lstrip("/")].append(m.log_time * 1e-9)
    return got


def test_a_bounded_launch_ends_by_itself_with_exit_0(launched: Outcome) -> None:
    la = launched.launch
    assert launched.sim_exit_s is not None, "sim_node did not end:\n" + la.log("sim_node")
    assert launched.sim_exit_s < BOUND_S
    assert la.shutdown_reason == "sim_node finished its run"
    assert la.codes() == {"estimator_node": 0, "sim_node": 0, "profile_node": 0}, {
        n: la.log(n)[-2000:] for n in la.procs
    }
    assert "waiting for" in la.log("sim_node")  # it says what it waits for, once
    assert la.log("sim_node").count("waiting for knots") <= 1
    assert launched.recorder_code == 0


def test_the_recording_holds_the_run_to_its_end(launched: Outcome) -> None:
    # sim_node waited for the recorder to hold the last batch and the last imu
    rec = _recorded(launched.recording)
    assert max(rec["mass_state_batch"]) == pytest.approx(DURATION, abs=1e-3)
    stamps = np.array(sorted(set(rec["imu"])))
    step = np.diff(stamps)
    assert np.allclose(step, step[0], rtol=1e-6), "a gap in the recorded imu"
    assert stamps[-1] > DURATION - 3 * step[0]
    assert max(launched.readers.stamps) == stamps[-1]


def test_a_sensor_data_reader_gets_every_imu_at_its_rate(launched: Outcome) -> None:
    rec = np.array(sorted(set(_recorded(launched.recording)["imu"])))
    interval = float(np.diff(rec).mean())  # simulation seconds between outputs
    # from its SETTLE-th message on: the reader itself is starting up before (discovery,
    # its executor's first callbacks), which is not what the publisher does
    got = np.array(launched.readers.stamps[SETTLE:])
    expected = int(np.sum(rec >= got.min()))  # every output from there to the last one
    assert expected >= 200  # (discovery on a loaded machine may take seconds)
    missing = sorted(set(np.round(rec[rec >= got.min()], 6)) - set(np.round(got, 6)))
    assert got.size >= 0.999 * expected, (got.size, expected, missing[:20])
    true_rate = 1.0 / interval  # at the launch file's default pace, 1x wall time
    assert _hz(launched.readers.arrivals[SETTLE:]) == pytest.approx(true_rate, rel=0.01)
