"""Hostile profile input (issue 18, findings 1-5): rogues, floods, hidden refusals, stalls.

Each finding has a test here that failed on the main branch before the profile contract
(``vibrogyro_ros.core.knots``). A rogue is a real rclpy node with its own Context on the run's
domain (DDS on loopback, see conftest.py), publishing from a thread beside the runner or
the node under test; runs are real node processes over DDS (:mod:`vibrogyro_ros.runner`).
The core's own modules are imported inside the tests that need them, so that the tests of
the nodes and the runner run (and fail for their own reason) on a tree without them.
"""

from __future__ import annotations

import argparse
import inspect
import math
import threading
import time
from collections.abc import Callable, Iterator
from typing import Any

import numpy as np
import pytest
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import Vector3Stamped
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock

from vibrogyro_ros import contract as ct
from vibrogyro_ros import conversions as cv
from vibrogyro_ros.nodes.common import qos_profile
from vibrogyro_ros.nodes.profile_node import PROFILE_PARAMS
from vibrogyro_ros.nodes.profile_node import build_config as build_profile
from vibrogyro_ros.nodes.sim_node import SimNode
from vibrogyro_ros.runner import RunError, Runner, RunOptions

pytestmark = pytest.mark.timeout(180)

STREAM_QOS = qos_profile(ct.STREAM)


class Rogue:
    """A participant of its own on the run's domain, publishing on ``angular_rate_profile``.

    ``act(rogue)`` runs on the rogue's thread between spins until it returns True; the rogue
    then keeps spinning (its writer stays up to repair what it sent) until closed.
    """

    def __init__(self, act: Callable[[Rogue], bool]) -> None:
        self.ctx = Context()
        rclpy.init(context=self.ctx, args=[])
        self.node = rclpy.create_node("rogue", context=self.ctx)
        self.pub = self.node.create_publisher(
            Vector3Stamped, ct.ANGULAR_RATE_PROFILE.name, STREAM_QOS
        )
        self.clock = -1.0
        self.node.create_subscription(
            Clock, ct.CLOCK_TOPIC.name, self._on_clock, qos_profile(ct.CLOCK_FOLLOWER)
        )
        self.done = False
        self._act = act
        self._stop = threading.Event()
        self._ex = SingleThreadedExecutor(context=self.ctx)
        self._ex.add_node(self.node)
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _on_clock(self, m: Clock) -> None:
        self.clock = max(self.clock, cv.stamp_seconds(m.clock))

    def publish(self, t: float, wz: float) -> None:
        self.pub.publish(cv.rate_msg(t, (0.0, 0.0, wz)))

    def _spin(self) -> None:
        while not self._stop.is_set():
            if not self.done:
                self.done = self._act(self)
            self._ex.spin_once(timeout_sec=0.01)

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=10.0)
        self._ex.shutdown()
        self.node.destroy_node()
        self.ctx.try_shutdown()


@pytest.fixture
def rogue() -> Iterator[Callable[[Callable[[Rogue], bool]], Rogue]]:
    made: list[Rogue] = []

    def make(act: Callable[[Rogue], bool]) -> Rogue:
        made.append(Rogue(act))
        return made[-1]

    yield make
    for r in made:
        r.close()


# -- finding 1: a rogue knot far ahead hijacks the profile ------------------------------------
def test_a_rogue_knot_far_ahead_is_refused_counted_and_fails_the_run(rogue: Any) -> None:
    # Once the run is under way, a second participant publishes one knot 5e5 s ahead
    # (Ωz = 300). On the old main it was accepted, every later real knot refused as going
    # backwards, and the simulator followed a 1 -> 300 rad/s ramp without a word.
    def act(r: Rogue) -> bool:
        if r.clock < 1.0 or r.pub.get_subscription_count() < 1:
            return False
        r.publish(5.0e5, 300.0)
        return True

    r = rogue(act)
    # paced (2 s of wall time): the rogue's knot arrives while the run is under way
    opts = RunOptions(
        mode="rate",
        duration=4.0,
        timeout=120.0,
        overrides={"sim_node": {"max_real_time_factor": 2.0}},
    )
    runner = Runner(opts, keep_messages=True)
    s = runner.run()
    assert r.done
    # the simulation followed the real profile (its knots every 0.02 s, interpolated)
    profile = build_profile(
        {p.name: p.default for p in PROFILE_PARAMS} | opts.node_parameters("profile_node")
    ).profile
    t = np.array([ns * 1e-9 for ns, _, _ in runner.mon.truth_rows])
    w = np.array([w for _, w, _ in runner.mon.truth_rows])
    assert t.max() > 3.9
    assert np.max(np.abs(w - profile.omega_z(t))) < 2e-3
    assert s["rate_error_rms"] < 1e-9
    # the knot was refused and counted, and the run fails with its reason
    assert s["knots_refused"] == {"publisher": 1}
    assert s["input_faults"] == ["angular_rate_profile: knots refused by sim_node: publisher 1"]


def test_a_knot_beyond_the_window_is_refused_even_from_the_followed_publisher() -> None:
    from vibrogyro_ros.core.config import SimConfig
    from vibrogyro_ros.core.knots import KnotGate, KnotPolicy
    from vibrogyro_ros.core.sim_stream import SimCore

    sim = SimCore(config=SimConfig(duration=4.0))
    gate = KnotGate(policy=KnotPolicy(window=2.0, max_held=1000))
    me = b"\x01" * 16
    assert gate.offer(sim, 0.0, 1.0, me) is None
    assert gate.offer(sim, 5.0e5, 300.0, me) == "ahead"
    assert "ahead of the simulation time 0.0" in gate.reason()
    # the real knots after it still go on: the profile is not hijacked
    for k in range(1, 100):
        assert gate.offer(sim, 0.02 * k, 1.0, me) is None
    assert sim.follower.latest == pytest.approx(1.98)
    assert gate.refused["ahead"] == 1 and gate.accepted == 100


# -- finding 2: rogue first knots corrupt a run that reports success ---------------------------
def test_rogue_first_knots_fail_the_run_with_the_reason(
    rogue: Any, capsys: pytest.CaptureFixture[str]
) -> None:
    # Two knots at t = 0 (Ωz = 1) from a second participant, before profile_node starts:
    # the old main exited 0 with a rate error of 1.44 rad/s rms and nothing on stderr.
    from vibrogyro_ros.cli import run as run_cli

    def act(r: Rogue) -> bool:
        if r.pub.get_subscription_count() < 1:  # sim_node's subscription
            return False
        r.publish(0.0, 1.0)
        r.publish(0.0, 1.0)
        return True

    r = rogue(act)
    args = argparse.Namespace(
        mode="rate",
        duration=4.0,
        params_file=None,
        out=None,
        json=True,
        timeout=120.0,
        live=False,
        live_port=None,
    )
    t0 = time.monotonic()
    code = run_cli.handle(args)
    err = capsys.readouterr().err
    assert r.done
    assert code == 1, err
    assert "angular_rate_profile: sim_node followed publisher" in err
    assert "which this run did not start" in err
    assert time.monotonic() - t0 < 60.0  # at once, not after a stall


# -- finding 3: a flood starves the pipeline ---------------------------------------------------
def test_held_knots_are_capped() -> None:
    # A flood of valid future knots 1 µs apart grew sim_node by 12 MB/min: nothing capped them.
    from vibrogyro_ros.core.config import SimConfig
    from vibrogyro_ros.core.knots import KnotGate, KnotPolicy
    from vibrogyro_ros.core.sim_stream import SimCore

    sim = SimCore(config=SimConfig(duration=4.0))
    gate = KnotGate(policy=KnotPolicy(window=2.0, max_held=1000))
    codes = [gate.offer(sim, 1e-6 * k, 1.0) for k in range(5000)]
    assert len(sim.follower) == 1000 and codes[999] is None
    assert set(codes[1000:]) == {"held_cap"} and gate.refused["held_cap"] == 4000


def test_a_refused_knot_costs_microseconds_in_the_node(ctx: Context) -> None:
    # The old sim_node logged each refusal through rclpy's throttled logger (about 300 µs
    # each, most of it spent even when the line is throttled): 1 600 refusals/s took the
    # real-time factor from 28 to 0.6. Here every kind of bad knot goes through the node's
    # own callback, as the executor calls it, with the message info DDS gives.
    sim = SimNode(context=ctx, parameter_overrides=[Parameter("duration", value=1.0)])
    followed = {"implementation_identifier": "x", "data": b"\x01" * 16}
    rogue = {"implementation_identifier": "x", "data": b"\x02" * 16}
    two = len(inspect.signature(sim._on_knot).parameters) == 2

    def call(t: float, wz: float, gid: dict[str, Any]) -> tuple[Any, ...]:
        msg = cv.rate_msg(t, (0.0, 0.0, wz))
        return (msg, {"publisher_gid": gid}) if two else (msg,)

    sim._on_knot(*call(0.0, 0.5, followed))
    sim._on_knot(*call(0.02, 0.5, followed))
    bad = [(1.0, math.nan, followed), (5e5, 1.0, followed), (0.0, 0.2, followed)]
    bad += [(0.01, 0.5, followed), (0.03, 1e4, followed), (0.05, 0.5, rogue)]
    calls = [call(*b) for b in bad] * 100
    times = []
    for _ in range(5):  # the best of five: the machine's load is not the node's cost
        t0 = time.perf_counter()
        for c in calls:
            sim._on_knot(*c)
        times.append((time.perf_counter() - t0) / len(calls))
    per_knot = min(times)
    sim.destroy_node()
    # a few µs (the gate and the message's fields); generous for a loaded 2-core CI
    assert per_knot < 60e-6, f"{per_knot * 1e6:.1f} µs per refused knot"


# -- finding 4: refusals are hidden ------------------------------------------------------------
def _spin_until(ex: SingleThreadedExecutor, pred: Callable[[], bool], timeout: float) -> None:
    deadline = time.monotonic() + timeout
    while not pred():
        assert time.monotonic() < deadline, "condition not reached"
        ex.spin_once(timeout_sec=0.02)


def test_every_refusal_reason_is_logged_and_counted_in_sim_status(
    ctx: Context, capfd: pytest.CaptureFixture[str]
) -> None:
    # The old 2 s throttle, shared by every reason, showed 4 of 11 distinct reasons, and
    # nothing counted them. Nine reasons within one throttle interval: each logged once,
    # each counted in sim_status.
    sim = SimNode(
        context=ctx,
        parameter_overrides=[
            Parameter("duration", value=1.0),
            Parameter("wait_for_subscribers", value=1),  # holds: no batch reader here
            Parameter("max_held_knots", value=4),
        ],
    )
    test = Node("fault_test", context=ctx)
    first = test.create_publisher(Vector3Stamped, ct.ANGULAR_RATE_PROFILE.name, STREAM_QOS)
    other = Node("other_publisher", context=ctx)
    second = other.create_publisher(Vector3Stamped, ct.ANGULAR_RATE_PROFILE.name, STREAM_QOS)
    status: list[dict[str, str]] = []
    test.create_subscription(
        DiagnosticArray,
        ct.SIM_STATUS.name,
        lambda m: status.extend(cv.diagnostic_values(s) for s in m.status),
        qos_profile(ct.SIM_STATUS.qos),
    )
    ex = SingleThreadedExecutor(context=ctx)
    for n in (sim, test, other):
        ex.add_node(n)
    _spin_until(
        ex,
        lambda: first.get_subscription_count() >= 1 and second.get_subscription_count() >= 1,
        30.0,
    )
    knots = [
        (first, 0.5, 0.1),  # late_start: a first stamp after t = 0
        (first, 0.0, 0.1),
        (first, 0.01, 0.1),
        (first, 0.02, 0.1),
        (first, 1.0, math.nan),  # nonfinite
        (first, 0.03, 1.0e4),  # rate_limit: above ω_min = 2π·100 Hz
        (first, 100.0, 0.1),  # ahead: beyond knot_window (2 s)
        (first, 0.005, 0.1),  # backwards
        (first, 0.01, 0.1),  # duplicate
        (first, 0.01, 0.2),  # conflict
        (second, 0.04, 0.1),  # publisher
        (first, 0.03, 0.1),  # the fourth held
        (first, 0.04, 0.1),  # held_cap
    ]
    for pub, t, w in knots:
        pub.publish(cv.rate_msg(t, (0.0, 0.0, w)))
    reasons = [
        "late_start",
        "nonfinite",
        "rate_limit",
        "ahead",
        "backwards",
        "duplicate",
        "conflict",
        "publisher",
        "held_cap",
    ]
    _spin_until(
        ex, lambda: bool(status) and status[-1].get("knots_refused") == str(len(reasons)), 30.0
    )
    last = status[-1]
    assert last["knots_accepted"] == "4" and last["held_knots"] == "4"
    assert {k: last[f"refused:{k}"] for k in reasons} == dict.fromkeys(reasons, "1")
    assert last["knot_publisher"] == bytes(first_gid(test)).hex()
    assert last["other_publishers"] == "1"
    log = capfd.readouterr().err
    for code in reasons:
        assert f"angular_rate_profile sample rejected ({code})" in log, code
    for n in (sim, test, other):
        n.destroy_node()


def first_gid(node: Node) -> list[int]:
    """The endpoint GID of ``node``'s angular_rate_profile writer, from the graph."""
    infos = node.get_publishers_info_by_topic("/angular_rate_profile")
    return next(i.endpoint_gid for i in infos if i.node_name == node.get_name())


def test_the_throttle_is_per_reason() -> None:
    from vibrogyro_ros.core.knots import Throttle

    th = Throttle(interval=2.0)
    assert th.due("ahead", 0.0) == 1
    assert th.due("ahead", 0.5) is None
    assert th.due("conflict", 0.6) == 1  # another reason is not hidden by the first
    assert th.due("ahead", 1.0) is None
    assert th.due("ahead", 2.1) == 3  # this line stands for three


# -- finding 5: stall detection fooled by heartbeats -------------------------------------------
def test_a_held_run_is_reported_stalled_though_clock_heartbeats_arrive(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    # The profile jumps to 1000 rad/s (above ω_min) at t = 1 s: sim_node refuses those
    # knots and holds, re-sending its last /clock tick every 0.25 s. The old runner took the
    # re-sent ticks for progress and waited for the overall timeout; it must report the
    # stall after max(STALL_MIN_S, timeout/10) without simulation time advancing (the
    # minimum is lowered here from 60 s to keep the test short: about 15 s).
    from vibrogyro_ros.runner import monitor

    # 8 s: longer than a node's start-up on a loaded machine (no simulation time passes then)
    monkeypatch.setattr(monitor, "STALL_MIN_S", 8.0, raising=False)
    opts = RunOptions(
        mode="rate",
        duration=4.0,
        timeout=60.0,  # a stall is due after max(8 s, 6 s)
        overrides={
            "profile_node": {"profile": "steps", "step_times": [1.0], "step_values": [1000.0]}
        },
    )
    t0 = time.monotonic()
    with pytest.raises(RunError) as err:
        Runner(opts).run()
    msg = str(err.value)
    assert "no progress in simulation time for 8 s while waiting for the estimator" in msg, msg
    assert "rate_limit" in msg  # the refusals behind the hold are in the report
    assert time.monotonic() - t0 < 45.0


# -- profile_node under a rogue /clock ---------------------------------------------------------
def test_a_rogue_clock_far_ahead_releases_a_bounded_chunk_of_knots(ctx: Context) -> None:
    # A /clock 10⁴ s ahead made profile_node build and publish every knot up to it at once
    # (500 000 here; a clock at 10⁹ s would exhaust the memory). Now a tick releases at most
    # MAX_KNOTS_AHEAD knots (sim_node would refuse them anyway: beyond its knot_window).
    from vibrogyro_ros.nodes.profile_node import MAX_KNOTS_AHEAD, ProfileNode

    node = ProfileNode(
        context=ctx, parameter_overrides=[Parameter("wait_for_subscribers", value=0)]
    )
    spacing = node._cfg.knot_spacing
    node._publish_until(0.5)
    node._publish_until(1.0e4)
    released = node._stream.released_until
    node.destroy_node()
    assert 0.5 < released <= 0.5 + (MAX_KNOTS_AHEAD + 1) * spacing + 1e-9


def test_a_window_the_knots_could_never_fill_is_refused_by_name() -> None:
    from vibrogyro_ros.core.parameters import defaults
    from vibrogyro_ros.nodes.sim_node import build_config

    values = defaults("sim_node") | {"batch_samples": 3200, "knot_window": 0.5}  # block 1 s
    with pytest.raises(ValueError, match=r"^knot_window: 0.5 s is not above the block length"):
        build_config(values)
    # a profile node publishing further ahead than the window: refused before any node starts
    opts = RunOptions(
        mode="rate", duration=1.0, overrides={"profile_node": {"lookahead": 2.5}}, timeout=30.0
    )
    with pytest.raises(ValueError, match=r"^knot_window: 2.0 s is not above profile_node's"):
        Runner(opts).run()
