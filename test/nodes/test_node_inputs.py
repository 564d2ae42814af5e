"""Node level: bad input is rejected and never reaches the core; bad parameters are refused.

Every test runs real rclpy nodes in this process with their own Context (DDS on loopback,
see conftest.py) and talks to them through topics and the parameter API.
"""

from __future__ import annotations

import array
import itertools
import math
import time
from collections.abc import Callable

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
from sensor_msgs.msg import Imu
from std_msgs.msg import Float64MultiArray

from vibrogyro_ros import batch_codec
from vibrogyro_ros import contract as ct
from vibrogyro_ros import conversions as cv
from vibrogyro_ros.core.config import EstimatorNodeConfig, SimConfig
from vibrogyro_ros.core.estimator_stream import EstimatorCore
from vibrogyro_ros.core.sim_stream import SimCore
from vibrogyro_ros.nodes import estimator_node
from vibrogyro_ros.nodes.common import qos_profile
from vibrogyro_ros.nodes.estimator_node import EstimatorNode
from vibrogyro_ros.nodes.profile_node import ProfileNode
from vibrogyro_ros.nodes.sim_node import SimNode

STREAM_QOS = qos_profile(ct.STREAM)
OUTPUT_QOS = qos_profile(ct.OUTPUT)
LATCHED_QOS = qos_profile(ct.LATCHED)

pytestmark = pytest.mark.timeout(120)


def _spin_until(
    ex: SingleThreadedExecutor, pred: Callable[[], bool], timeout: float = 30.0
) -> None:
    deadline = time.monotonic() + timeout
    while not pred():
        assert time.monotonic() < deadline, "condition not reached"
        ex.spin_once(timeout_sec=0.05)


def _executor(ctx: Context, *nodes: Node) -> SingleThreadedExecutor:
    ex = SingleThreadedExecutor(context=ctx)
    for n in nodes:
        ex.add_node(n)
    return ex


def test_sim_rejects_bad_profile_samples_and_keeps_running(
    ctx: Context, capfd: pytest.CaptureFixture[str]
) -> None:
    sim = SimNode(
        context=ctx,
        parameter_overrides=[
            Parameter("duration", value=0.2),
            Parameter("wait_for_monitors", value=1),
        ],
    )
    probe = Node("probe", context=ctx)
    pub = probe.create_publisher(Vector3Stamped, "angular_rate_profile", STREAM_QOS)
    truth: list[tuple[int, float, float]] = []
    probe.create_subscription(
        Imu, "imu_truth", lambda m: truth.append(cv.imu_rate_angle(m)), OUTPUT_QOS
    )
    # the sim starts once its monitors (imu_truth and /clock readers) are there
    probe.create_subscription(Clock, "/clock", lambda m: None, OUTPUT_QOS)
    ex = _executor(ctx, sim, probe)
    _spin_until(ex, lambda: pub.get_subscription_count() >= 1)
    omega_n = SimConfig().omega_n
    knots = [
        (0.0, 0.0),
        (0.1, 0.1),
        (0.15, math.nan),  # not finite
        (0.15, math.inf),
        (0.15, 1.01 * omega_n),  # |Ωz| >= ωn: outside the model
        (0.05, 0.0),  # stamp going backwards
        (0.3, 0.2),
    ]
    for t, w in knots:
        pub.publish(cv.rate_msg(t, (0.0, 0.0, w)))
    _spin_until(ex, lambda: sim._core.done)
    _spin_until(ex, lambda: len(truth) >= 20)
    rates = np.array([w for _, w, _ in truth])
    # only the accepted knots (0,0) (0.1,0.1) (0.3,0.2) were integrated
    assert np.all(np.isfinite(rates))
    t_s = np.array([ns for ns, _, _ in truth]) * 1e-9
    assert rates == pytest.approx(np.interp(t_s, [0.0, 0.1, 0.3], [0.0, 0.1, 0.2]), abs=1e-12)
    err = capfd.readouterr().err
    n_warn = err.count("angular_rate_profile sample rejected")
    # four bad samples, one warning: rate-limited
    assert 1 <= n_warn < 4
    sim.destroy_node()
    probe.destroy_node()


def _sim_given_knots_to(
    ctx: Context, *, duration: float, ticks: list[float] | None = None
) -> tuple[SimNode, Node, SingleThreadedExecutor, list[np.ndarray]]:
    """A sim_node (320-sample batches) fed knots at 0 and 0.25 s only, and a probe node.

    The probe records the batches (and the /clock ticks, given a list).
    """
    sim = SimNode(
        context=ctx,
        parameter_overrides=[
            Parameter("duration", value=duration),
            Parameter("batch_samples", value=320),
        ],
    )
    probe = Node("probe", context=ctx)
    pub = probe.create_publisher(Vector3Stamped, "angular_rate_profile", STREAM_QOS)
    batches: list[np.ndarray] = []
    probe.create_subscription(
        Float64MultiArray,
        "mass_state_batch",
        lambda m: batches.append(cv.batch_rows(m).copy()),
        STREAM_QOS,
    )
    if ticks is not None:
        probe.create_subscription(
            Clock, "/clock", lambda m: ticks.append(cv.stamp_seconds(m.clock)), OUTPUT_QOS
        )
    ex = _executor(ctx, sim, probe)
    _spin_until(ex, lambda: pub.get_subscription_count() >= 1)
    _spin_until(ex, lambda: sim._batch_pub.get_subscription_count() >= 1)
    for t in (0.0, 0.25):
        pub.publish(cv.rate_msg(t, (0.0, 0.0, 0.5)))
    return sim, probe, ex, batches


def test_sim_waits_for_knots_and_never_extrapolates(ctx: Context) -> None:
    sim, probe, ex, batches = _sim_given_knots_to(ctx, duration=1.0)
    _spin_until(ex, lambda: sim._core.samples > 0)
    # give the node the chance to run ahead: it must stop at the last block covered by 0.25 s
    deadline = time.monotonic() + 1.0
    while time.monotonic() < deadline:
        ex.spin_once(timeout_sec=0.05)
    dt = sim._core.config.dt
    last_t = max(float(b[-1, 0]) for b in batches) if batches else 0.0
    assert 0.0 < last_t <= 0.25 + 1e-12
    assert last_t > 0.25 - 320 * dt
    sim.destroy_node()
    probe.destroy_node()


def test_parameter_updates_refused_with_reason(ctx: Context) -> None:
    sim = SimNode(
        context=ctx,
        parameter_overrides=[Parameter("mode", value="forced"), Parameter("eps", value=10.0)],
    )
    est = EstimatorNode(context=ctx)
    prof = ProfileNode(context=ctx)
    # out of the declared range (FloatingPointRange)
    r = sim.set_parameters([Parameter("eps", value=-1.0)])[0]
    assert not r.successful and r.reason
    # in range, but the configuration's own validator refuses it: forced mode needs ε > 0
    r = sim.set_parameters([Parameter("eps", value=0.0)])[0]
    assert not r.successful and r.reason.startswith("eps:")
    # read-only: the time grid cannot change while running
    r = sim.set_parameters([Parameter("omega_n", value=100.0)])[0]
    assert not r.successful
    # a valid update is accepted and applied
    r = sim.set_parameters([Parameter("eps", value=5.0)])[0]
    assert r.successful
    assert sim._cfg.sim.eps == 5.0
    r = est.set_parameters([Parameter("decimation", value=4)])[0]
    assert not r.successful and r.reason.startswith("decimation:")
    # the free estimator's options: rate_fusion reads the averaged angle's fit
    r = est.set_parameters([Parameter("rate_fusion", value=True)])[0]
    assert not r.successful and r.reason.startswith("rate_fusion:")
    r = est.set_parameters(
        [Parameter("angle_average", value=True), Parameter("rate_fusion", value=True)]
    )
    assert all(x.successful for x in r)
    assert est._cfg.core.angle_average and est._cfg.core.rate_fusion
    r = prof.set_parameters([Parameter("profile", value="square")])[0]
    assert not r.successful and r.reason.startswith("profile:")
    r = prof.set_parameters([Parameter("frequency", value=0.0)])[0]
    assert not r.successful
    # rclpy's own parameters are not the configuration's to refuse (they were passed to
    # the configuration's constructor, which refused every use_sim_time update)
    for n in (sim, est, prof):
        r = n.set_parameters([Parameter("use_sim_time", value=True)])[0]
        assert r.successful, (n.get_name(), r.reason)
    for n in (sim, est, prof):
        n.destroy_node()


def test_parameters_as_a_user_writes_them_on_the_command_line() -> None:
    # "-p duration:=4" is an INTEGER to rclpy, which refused it for a double parameter
    # (exit 2); an empty array default was typed BYTE_ARRAY, so "step_times:=[1.0]" was
    # refused and the steps profile could not be used at all. Both arrive as ROS arguments.
    ctx = Context()
    rclpy.init(
        context=ctx,
        args=[
            "--ros-args", "-p", "duration:=4", "-p", "eps:=1", "-p", "profile:=steps",
            "-p", "step_times:=[1, 3]", "-p", "step_values:=[0.5, -0.25]",
            "-p", "identify_omegas:=[3, 5]",
        ],
    )  # fmt: skip
    try:
        sim, prof = SimNode(context=ctx), ProfileNode(context=ctx)
        assert sim._cfg.sim.duration == 4.0 and sim._cfg.sim.eps == 1.0
        assert sim._cfg.sim.identify_omegas == (3.0, 5.0)  # an INTEGER_ARRAY literal
        assert prof._cfg.profile.omega_z(np.array([0.0, 1.5, 3.0])).tolist() == [0.0, 0.5, -0.25]
        # at runtime too: an integer is a number, anything else is refused by name
        assert sim.set_parameters([Parameter("eps", value=2)])[0].successful
        assert sim._cfg.sim.eps == 2.0
        r = sim.set_parameters([Parameter("eps", value="fast")])[0]
        assert not r.successful and r.reason == "eps: must be a number, got 'fast'"
        r = sim.set_parameters([Parameter("eps", value=-3)])[0]  # the range holds for ints
        # (made a double first, so rclpy's range check names it)
        assert not r.successful and "eps out of range" in r.reason
        r = prof.set_parameters_atomically(
            [Parameter("step_times", value=[0.5]), Parameter("step_values", value=[0.1])]
        )
        assert r.successful, r.reason
        # through the parameter service an array arrives as array.array
        r = prof.set_parameters_atomically(
            [
                Parameter("step_times", value=array.array("d", [0.25])),
                Parameter("step_values", value=array.array("q", [1])),
            ]
        )
        assert r.successful, r.reason
        assert prof._cfg.profile.omega_z(np.array([0.5])).tolist() == [1.0]
        r = prof.set_parameters([Parameter("step_times", value=["1", "2"])])[0]
        assert not r.successful and r.reason.startswith("step_times: must be a list of numbers")
        # dynamic typing let a delete through: the default took over, later updates failed
        r = sim.set_parameters([Parameter("max_lead", type_=Parameter.Type.NOT_SET)])[0]
        assert not r.successful and r.reason == "max_lead: cannot be undeclared"
        assert sim.set_parameters([Parameter("eps", value=3.0)])[0].successful
        for n in (sim, prof):
            n.destroy_node()
    finally:
        ctx.try_shutdown()


def test_integer_literals_are_range_checked_at_start_up() -> None:
    # rclpy applies a floating-point range to doubles only: "-p phase:=1000" passed it
    ctx = Context()
    rclpy.init(context=ctx, args=["--ros-args", "-p", "phase:=1000"])
    try:
        with pytest.raises(ValueError, match=r"^phase: must be in \[-100, 100\], got 1000"):
            ProfileNode(context=ctx)
    finally:
        ctx.try_shutdown()


def test_estimator_holds_batches_until_imu_has_its_readers(ctx: Context) -> None:
    # An Imu published before the writer matched a reader never reaches it: a recorder
    # started first lost the first 201 estimates of a run. Held batches come out in order.
    est = EstimatorNode(
        context=ctx,
        parameter_overrides=[
            Parameter("omega_z0", value=0.5),
            Parameter("wait_for_imu_subscribers", value=1),
        ],
    )
    probe = Node("probe", context=ctx)
    pub = probe.create_publisher(Float64MultiArray, "mass_state_batch", STREAM_QOS)
    ex = _executor(ctx, est, probe)
    _spin_until(ex, lambda: pub.get_subscription_count() >= 1)
    for b in _batches(3):
        pub.publish(b)
    _spin_until(ex, lambda: est._held is not None and len(est._held) == 3)
    assert est._core.batches == 0  # nothing estimated, nothing published yet
    imu: list[tuple[int, float, float]] = []
    probe.create_subscription(Imu, "imu", lambda m: imu.append(cv.imu_rate_angle(m)), OUTPUT_QOS)
    _spin_until(ex, lambda: est._core.batches == 3)
    want = EstimatorCore(config=EstimatorNodeConfig(omega_z0=0.5))
    n = sum(
        int(np.count_nonzero(np.isfinite(want.feed(batch_codec.decode(b)).estimates.rate)))
        for b in _batches(3)
    )
    _spin_until(ex, lambda: len(imu) >= n)
    stamps = [ns for ns, _, _ in imu]
    assert len(stamps) == n > 20 and stamps == sorted(stamps)
    assert est._held is None
    for n in (est, probe):
        n.destroy_node()


def test_the_estimator_holds_a_bounded_number_of_batches(
    ctx: Context, monkeypatch: pytest.MonkeyPatch
) -> None:
    # A reader that never comes (wait_for_imu_subscribers set by hand) held every batch of
    # the run in memory, for good. Past the cap the held batches go out, in order, and the
    # later ones batch by batch.
    monkeypatch.setattr(estimator_node, "MAX_HELD_BATCHES", 3)
    est = EstimatorNode(
        context=ctx,
        parameter_overrides=[
            Parameter("omega_z0", value=0.5),
            Parameter("wait_for_imu_subscribers", value=2),
        ],
    )
    probe = Node("probe", context=ctx)
    pub = probe.create_publisher(Float64MultiArray, "mass_state_batch", STREAM_QOS)
    imu: list[int] = []
    probe.create_subscription(Imu, "imu", lambda m: imu.append(cv.imu_rate_angle(m)[0]), OUTPUT_QOS)
    ex = _executor(ctx, est, probe)
    _spin_until(ex, lambda: pub.get_subscription_count() >= 1)
    batches = _batches(4)
    for b in batches[:2]:
        pub.publish(b)
    _spin_until(ex, lambda: est._held is not None and len(est._held) == 2)
    assert est._core.batches == 0  # one reader of two: still held
    for b in batches[2:]:
        pub.publish(b)
    _spin_until(ex, lambda: est._core.batches == 4)
    assert est._held is None
    _spin_until(ex, lambda: len(imu) > 20)
    assert imu == sorted(imu)
    for n in (est, probe):
        n.destroy_node()


def test_a_temperature_change_that_held_knots_forbid_is_refused_and_the_sim_lives(
    ctx: Context,
) -> None:
    # Knots at 440 rad/s held, then temperature set so that ω_min falls to 314 rad/s: the
    # post-set callback raised and sim_node exited with the client left without an answer.
    sim = SimNode(
        context=ctx,
        parameter_overrides=[
            Parameter("temperature_coeff_omega_n", value=-0.5),
            Parameter("wait_for_subscribers", value=0),
        ],
    )
    feeder = Node("feeder", context=ctx)
    pub = feeder.create_publisher(Vector3Stamped, "angular_rate_profile", STREAM_QOS)
    ex = _executor(ctx, sim, feeder)
    _spin_until(ex, lambda: pub.get_subscription_count() > 0)
    for t in (0.0, 1.0):
        pub.publish(cv.rate_msg(t, (0.0, 0.0, 440.0)))
    _spin_until(ex, lambda: sim._core.samples > 0)
    r = sim.set_parameters([Parameter("temperature", value=301.0)])[0]
    assert not r.successful and r.reason.startswith("temperature: would bring")
    assert sim._cfg.sim.temperature == 300.0
    n = sim._core.samples
    _spin_until(ex, lambda: sim._core.samples > n)  # still simulating
    for node in (sim, feeder):
        node.destroy_node()


def _batches(n_batches: int) -> list[bytes]:
    core = SimCore(
        config=SimConfig(
            rate_source="parameter",
            omega_z=0.5,
            duration=1.0,
            initial_state=(1e-6, 0.0, 0.0, 3e-4),
        )
    )
    out = []
    for _ in range(n_batches):
        b = core.next_block()
        assert b is not None
        out.append(batch_codec.encode(b.t, b.state, b.force))
    return out


def test_estimator_detects_gap_and_rejects_malformed_batches(
    ctx: Context, capfd: pytest.CaptureFixture[str]
) -> None:
    est = EstimatorNode(context=ctx, parameter_overrides=[Parameter("omega_z0", value=0.5)])
    probe = Node("probe", context=ctx)
    pub = probe.create_publisher(Float64MultiArray, "mass_state_batch", STREAM_QOS)
    status: list[dict[str, str]] = []
    probe.create_subscription(
        DiagnosticArray,
        "estimator_status",
        lambda m: status.append(cv.diagnostic_values(m.status[0])),
        LATCHED_QOS,
    )
    imu: list[tuple[int, float, float]] = []
    probe.create_subscription(Imu, "imu", lambda m: imu.append(cv.imu_rate_angle(m)), OUTPUT_QOS)
    ex = _executor(ctx, est, probe)
    _spin_until(ex, lambda: pub.get_subscription_count() >= 1)
    b = _batches(4)
    pub.publish(b[0])
    pub.publish(b[1])
    _spin_until(ex, lambda: len(status) >= 2)
    assert status[-1]["gaps"] == "0"
    pub.publish(b[3])  # batch 2 lost
    _spin_until(ex, lambda: len(status) >= 3)
    assert status[-1]["gaps"] == "1"
    assert status[-1]["missing_samples"] == "320"
    # malformed: wrong layout label, and a NaN inside
    bad = Float64MultiArray()
    bad.data = [1.0, 2.0]
    pub.publish(bad)
    rows = cv.batch_rows(cv.batch_msg(np.array([2.0]), np.full((1, 4), math.nan)))
    pub.publish(batch_codec.encode(rows[:, 0], rows[:, 1:5], rows[:, 5:7]))
    # ... negative times (they used to stop the node: exit 2), times beyond ROS's int32
    # seconds, and times out of order
    good = batch_codec.decode(_batches(5)[4])
    for shift in (-100.0, 3e9):
        pub.publish(batch_codec.encode(good[:, 0] + shift, good[:, 1:5], good[:, 5:7]))
    swapped = good[[1, 0, *range(2, len(good))]]
    pub.publish(batch_codec.encode(swapped[:, 0], swapped[:, 1:5], swapped[:, 5:7]))
    # one more good batch after the bad ones: the node is alive and processed it
    pub.publish(_batches(5)[4])
    _spin_until(ex, lambda: len(status) >= 4)
    err = capfd.readouterr().err
    assert "gap in mass_state_batch" in err
    assert "mass_state_batch rejected" in err
    # the malformed batches changed nothing: only the good one counted
    assert status[-1]["batches"] == "4" and status[-1]["gaps"] == "1"
    # the estimates after the gap are still right (re-initialized from the last rate)
    # 640 samples before the gap, 640 after: 19 outputs of 32 samples each side
    _spin_until(ex, lambda: len(imu) >= 38)
    rates = np.array([w for _, w, _ in imu])
    assert np.all(np.abs(rates - 0.5) < 1e-6)
    est.destroy_node()
    probe.destroy_node()


def test_sim_follows_an_external_clock(ctx: Context) -> None:
    # inside a larger stack (e.g. Gazebo) the simulator never runs ahead of its /clock
    sim = SimNode(
        context=ctx,
        parameter_overrides=[
            Parameter("use_sim_time", value=True),
            Parameter("publish_clock", value=False),
            Parameter("rate_source", value="parameter"),
            Parameter("omega_z", value=0.2),
            Parameter("batch_samples", value=32),
        ],
    )
    probe = Node("probe", context=ctx)
    clock_pub = probe.create_publisher(Clock, "/clock", 10)
    last: list[float] = []
    probe.create_subscription(
        Float64MultiArray,
        "mass_state_batch",
        lambda m: last.append(float(cv.batch_rows(m)[-1, 0])),
        STREAM_QOS,
    )
    ex = _executor(ctx, sim, probe)
    # two /clock readers: rclpy's TimeSource (use_sim_time) and the sim's own
    _spin_until(
        ex,
        lambda: (
            clock_pub.get_subscription_count() >= 2 and sim._batch_pub.get_subscription_count() >= 1
        ),
    )
    dt = sim._core.config.dt
    for horizon in (0.05, 0.2):
        clock_pub.publish(cv.clock_msg(horizon))
        # it reaches the last whole block before the clock, and no further
        _spin_until(ex, lambda h=horizon: bool(last) and last[-1] > h - 32 * dt)
        deadline = time.monotonic() + 0.5
        while time.monotonic() < deadline:
            ex.spin_once(timeout_sec=0.05)
        assert last[-1] <= horizon
    sim.destroy_node()
    probe.destroy_node()


def test_sim_flow_control_stays_within_max_lead(ctx: Context) -> None:
    sim = SimNode(
        context=ctx,
        parameter_overrides=[
            Parameter("rate_source", value="parameter"),
            Parameter("batch_samples", value=32),
            Parameter("max_lead", value=0.05),
            # no batch before the probe's reader has matched
            Parameter("wait_for_subscribers", value=1),
        ],
    )
    probe = Node("probe", context=ctx)
    status_pub = probe.create_publisher(DiagnosticArray, "estimator_status", LATCHED_QOS)
    last: list[float] = []
    probe.create_subscription(
        Float64MultiArray,
        "mass_state_batch",
        lambda m: last.append(float(cv.batch_rows(m)[-1, 0])),
        STREAM_QOS,
    )
    ex = _executor(ctx, sim, probe)
    _spin_until(ex, lambda: status_pub.get_subscription_count() >= 1)
    dt = sim._core.config.dt
    for consumer_t in (None, 0.2, 0.4):
        if consumer_t == 0.4:
            # malformed times first: ignored with a warning (a word used to raise out of the
            # callback, "nan" to stall the lead check for good)
            for bad in ("soon", "nan"):
                status_pub.publish(
                    cv.diagnostic_array(
                        t=0.3,
                        statuses=[("estimator_status", "rate", {"last_t": bad})],
                        hardware_id="probe",
                    )
                )
                deadline = time.monotonic() + 0.2
                while time.monotonic() < deadline:
                    ex.spin_once(timeout_sec=0.05)
        if consumer_t is not None:
            status_pub.publish(
                cv.diagnostic_array(
                    t=consumer_t,
                    statuses=[("estimator_status", "rate", {"last_t": consumer_t})],
                    hardware_id="probe",
                )
            )
        limit = (0.0 if consumer_t is None else consumer_t) + 0.05
        # it runs up to the lead (one block beyond at most) and waits there
        _spin_until(ex, lambda lim=limit: bool(last) and last[-1] > lim)
        deadline = time.monotonic() + 0.5
        while time.monotonic() < deadline:
            ex.spin_once(timeout_sec=0.05)
        assert last[-1] <= limit + 32 * dt
    sim.destroy_node()
    probe.destroy_node()


def test_stalled_sim_repeats_its_clock_so_a_late_profile_node_catches_up(ctx: Context) -> None:
    # The race that once deadlocked a standalone run: the sim covered the first knots and
    # ticked /clock before profile_node's best-effort /clock subscription had matched, so
    # the profile never learnt the time and the sim waited for knots forever.
    ticks: list[float] = []
    sim, probe, ex, _ = _sim_given_knots_to(ctx, duration=2.0, ticks=ticks)
    # Stalled at the last covered block: the same tick comes again, every 0.25 s.
    _spin_until(ex, lambda: len(ticks) >= 2 and ticks[-1] == ticks[-2], timeout=10.0)
    stalled = ticks[-1]
    assert 0.0 < stalled <= 0.25 + 1e-12
    # The probe's publisher leaves: only then may another publisher's knots be followed.
    for p in [p for p in probe.publishers if p.topic_name == "/angular_rate_profile"]:
        probe.destroy_publisher(p)
    _spin_until(ex, lambda: sim._gate.publisher is None, timeout=10.0)
    # A profile node that starts only now, having missed every tick, still drives the run
    # to its end.
    profile = ProfileNode(
        context=ctx,
        parameter_overrides=[
            Parameter("profile", value="constant"),
            Parameter("value", value=0.5),
        ],
    )
    ex.add_node(profile)
    _spin_until(ex, lambda: sim._core.done, timeout=60.0)
    _spin_until(ex, lambda: ticks[-1] >= sim._core.t)  # the last tick, delivered
    assert ticks[-1] == sim._core.t > 2.0 - 2 * sim._core.config.dt
    assert all(b >= a for a, b in itertools.pairwise(ticks))  # never backwards
    for n in (profile, sim, probe):
        n.destroy_node()
