"""sim_node: integrates the proof-mass model under the rate profile and publishes its motion.

Thin ROS shell around :class:`vibrogyro_ros.core.sim_stream.SimCore`; its flow control and
/clock heartbeat are :mod:`vibrogyro_ros.nodes.flow`.

Subscribes
    ``angular_rate_profile`` (geometry_msgs/Vector3Stamped, reliable KEEP_ALL) when
    ``rate_source = "profile"``, each knot with its publisher's GID through the profile
    contract (:class:`vibrogyro_ros.core.knots.KnotGate`: one publisher, within
    ``knot_window`` of the simulation time, no conflicts, at most ``max_held_knots``);
    ``/clock`` when following an external clock
    (``use_sim_time = true`` and ``publish_clock = false``).
Publishes
    ``mass_state_batch`` (std_msgs/Float64MultiArray, every sample, reliable KEEP_ALL),
    ``loop_state`` (std_msgs/Float64MultiArray, reliable KEEP_ALL) in the closed-loop modes:
    the controller's loop states of the updates each block completed, right after its batch,
    ``mass_state`` (sensor_msgs/JointState) and ``imu_truth`` (sensor_msgs/Imu) decimated,
    the first two as the instrument measures the state (pick-off noise and ADC, when
    configured), ``imu_truth`` always the truth,
    ``sim_status`` (diagnostic_msgs/DiagnosticArray, latched): simulation time, samples,
    knots accepted and refused per reason, the followed publisher, at most every
    ``STATUS_PERIOD_S`` of wall time while they change;
    ``/clock`` (rosgraph_msgs/Clock, the time of the last sample of each block) when
    ``publish_clock = true``; while the simulation waits for profile knots the last
    tick is re-sent every ``nodes.flow.CLOCK_HEARTBEAT_S`` of wall time, so a
    subscriber that matched late or lost ticks (``/clock`` is best effort for rclpy's time
    source and for profile_node) still learns the time: otherwise a profile publisher that
    missed the first ticks would wait for a clock that waits for its knots.

Back-pressure: sim_node also follows ``recorder_status`` (the messages each recorder has
written per topic) and waits for the slowest recorder as it waits for the estimator
(:mod:`vibrogyro_ros.nodes.flow`), so a recording loses nothing however fast the run.

Work is event driven: a guard condition runs one block per trigger and re-triggers while
blocks can be computed, so the executor serves the profile subscription between blocks. A
block runs only once the profile knots covering it have arrived (never extrapolated) and,
under an external clock, once that clock has reached the block's end. Before the first block
it logs once what it waits for (readers, profile knots, the clock).

A bounded run ends by itself: with ``exit_when_done`` (the default) the node completes its
``finished`` future once the run is done and its readers hold all of it
(:mod:`vibrogyro_ros.nodes.ending`), and its ``main`` returns 0.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import Vector3Stamped
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.subscription import MessageInfo
from rclpy.task import Future
from rclpy.time import Time
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import Imu, JointState
from std_msgs.msg import Float64MultiArray

from vibrogyro_ros import batch_codec, loop_codec
from vibrogyro_ros import contract as ct
from vibrogyro_ros import conversions as cv
from vibrogyro_ros.core.config import SimConfig, sim_config_from_parameters
from vibrogyro_ros.core.knots import KnotGate, KnotPolicy, Throttle
from vibrogyro_ros.core.parameters import node_parameters
from vibrogyro_ros.core.sim_stream import SimCore, output_indices
from vibrogyro_ros.nodes.common import (
    WARN_THROTTLE_S,
    declare_all,
    frame_id_value,
    install_validator,
    main_for,
    publisher,
    qos_profile,
    read_values,
)
from vibrogyro_ros.nodes.ending import waiting_for
from vibrogyro_ros.nodes.flow import (
    FlowControl,
    RecorderProgress,
    estimator_published,
    heartbeat_due,
    recorder_backlog,
    recorder_progress,
    recorder_time,
)

#: sim_node's parameters: its rows of the parameter table, in declaration order.
ALL_PARAMS = node_parameters("sim_node")
#: Those that build its :class:`SimConfig` (names shared with estimator_node mean the same).
SIM_PARAMS = tuple(p for p in ALL_PARAMS if p.name in {f.name for f in fields(SimConfig)})
#: Those of the ROS shell only.
SHELL_PARAMS = tuple(p for p in ALL_PARAMS if p not in SIM_PARAMS)
#: Wall-clock seconds between ``sim_status`` messages at most (only when something changed).
STATUS_PERIOD_S = 0.25
#: Most profile knots taken in one executor round (then the next block's turn).
KNOT_DRAIN = 256


@dataclass(frozen=True, kw_only=True)
class SimNodeConfig:
    """sim_node's parameters, validated by :class:`SimConfig`, :class:`FlowControl` and here."""

    sim: SimConfig
    decimation: int
    publish_clock: bool
    frame_id: str
    flow: FlowControl
    knots: KnotPolicy
    exit_when_done: bool = True

    def __post_init__(self) -> None:
        if self.decimation < 1:
            raise ValueError(f"decimation: must be >= 1, got {self.decimation!r}")
        if self.sim.follows_profile:
            self.knots.check_block(self.sim.batch_samples * self.sim.dt)


def build_config(values: dict[str, Any]) -> SimNodeConfig:
    """Build the node configuration from parameter values (raises ValueError naming one)."""
    sim_kwargs = {p.name: values[p.name] for p in SIM_PARAMS}
    # ROS integer / bool parameters arrive as such; keep them exact for the validators
    sim_kwargs["noise_seed"] = int(sim_kwargs["noise_seed"])
    sim_kwargs["drive_noise_hold"] = int(sim_kwargs["drive_noise_hold"])
    return SimNodeConfig(
        sim=sim_config_from_parameters(sim_kwargs),
        decimation=int(values["decimation"]),
        publish_clock=bool(values["publish_clock"]),
        frame_id=frame_id_value(values),
        flow=FlowControl(
            wait_for_subscribers=int(values["wait_for_subscribers"]),
            wait_for_monitors=int(values["wait_for_monitors"]),
            wait_for_state_subscribers=int(values["wait_for_state_subscribers"]),
            max_real_time_factor=float(values["max_real_time_factor"]),
            max_lead=float(values["max_lead"]),
        ),
        knots=KnotPolicy(
            window=float(values["knot_window"]), max_held=int(values["max_held_knots"])
        ),
        exit_when_done=bool(values["exit_when_done"]),
    )


class SimNode(Node):
    """The simulator node (see the module docstring)."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__("sim_node", **kwargs)
        declare_all(self, ALL_PARAMS)
        self._cfg = build_config(read_values(self, ALL_PARAMS))
        self._core = SimCore(config=self._cfg.sim)
        self._gate = KnotGate(policy=self._cfg.knots)
        self._throttle = Throttle(interval=WARN_THROTTLE_S)
        install_validator(self, ALL_PARAMS, self._checked, self._apply)
        self._batch_pub = publisher(
            self, Float64MultiArray, ct.MASS_STATE_BATCH.name, qos_profile(ct.MASS_STATE_BATCH.qos)
        )
        self._state_pub = publisher(
            self, JointState, ct.MASS_STATE.name, qos_profile(ct.MASS_STATE.qos)
        )
        self._truth_pub = publisher(self, Imu, ct.IMU_TRUTH.name, qos_profile(ct.IMU_TRUTH.qos))
        self._status_pub = publisher(
            self, DiagnosticArray, ct.SIM_STATUS.name, qos_profile(ct.SIM_STATUS.qos)
        )
        # closed-loop modes: the controller's loop states (core.closed_loop_sim.LOOP_FIELDS)
        self._loop_pub = (
            self.create_publisher(
                Float64MultiArray, ct.LOOP_STATE.name, qos_profile(ct.LOOP_STATE.qos)
            )
            if self._cfg.sim.closed_loop
            else None
        )
        self._clock_pub = (
            publisher(self, ClockMsg, ct.CLOCK_TOPIC.name, qos_profile(ct.CLOCK_TOPIC.qos))
            if self._cfg.publish_clock
            else None
        )
        self._knot_sub = None
        self._publisher_refusals = 0  # refused "publisher" knots at the last graph check
        self._absent = 0  # consecutive graph checks without the followed publisher
        if self._cfg.sim.follows_profile:
            self._knot_sub = self.create_subscription(
                Vector3Stamped,
                ct.ANGULAR_RATE_PROFILE.name,
                self._on_knot,
                qos_profile(ct.ANGULAR_RATE_PROFILE.qos),
            )
        if self.get_parameter("use_sim_time").value and not self._cfg.publish_clock:
            self._core.clock_limit = -math.inf
            self.create_subscription(
                ClockMsg,
                ct.CLOCK_TOPIC.name,
                self._on_clock,
                qos_profile(ct.CLOCK_FOLLOWER),
            )
        # flow control: the consumer's progress, from its status (DiagnosticArray key last_t)
        self._consumer_t: float | None = None
        self.create_subscription(
            DiagnosticArray,
            ct.ESTIMATOR_STATUS.name,
            self._on_consumer,
            qos_profile(ct.ESTIMATOR_STATUS.qos),
        )
        # back-pressure: what each recorder has written (by its hardware id), against the
        # messages published per resolved topic
        self._recorders: dict[str, RecorderProgress] = {}
        self._published: dict[str, int] = {}
        self._imu_topic = self.resolve_topic_name(ct.IMU.name)
        self._recorders_seen: set[str] = set()
        self._recorder_sub = self.create_subscription(
            DiagnosticArray,
            ct.RECORDER_STATUS.name,
            self._on_recorder,
            # deeper than the status's own 1: one sample per recorder may be waiting
            qos_profile(ct.LATCHED),
        )
        self._guard = self.create_guard_condition(self._work)
        # wall clock: a poll that notices new subscribers and the pacing (never in the data)
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._wall0: Time | None = None
        self.create_timer(0.02, self._kick, clock=self._steady)
        self._finished_logged = False
        #: done when a bounded run has ended and its readers hold all of it (exit_when_done)
        self.finished = Future()
        self._said: set[str] = set()
        self._estimator: dict[str, str] | None = None
        # last /clock tick: simulation time and the steady time it was sent
        self._last_tick: tuple[float, Time] | None = None
        self._status_sent: tuple[Any, ...] | None = None
        self.create_timer(STATUS_PERIOD_S, self._publish_status, clock=self._steady)

    # -- callbacks: hand the data to the core, then let _work run ----------------------
    def _on_knot(self, msg: Vector3Stamped, info: MessageInfo) -> None:
        # The knots waiting are taken here, up to KNOT_DRAIN, rather than one per executor
        # round: a flood then costs its refusals (microseconds each), not a wait-set round
        # each, and the next block still comes after at most KNOT_DRAIN knots.
        accepted = self._knot(msg, info)
        sub = self._knot_sub
        assert sub is not None
        for _ in range(KNOT_DRAIN - 1):
            with sub.handle:
                got = sub.handle.take_message(sub.msg_type, sub.raw)
            if got is None:
                break
            accepted |= self._knot(*got)
        if accepted:
            self._guard.trigger()

    def _knot(self, msg: Vector3Stamped, info: MessageInfo) -> bool:
        """Offer one knot to the gate; True if accepted."""
        t, wx, wy, wz = cv.rate_from_msg(msg)
        gid = info.get("publisher_gid")
        code = self._gate.offer(self._core, t, wz, gid["data"] if gid else None)
        if code is not None:
            # the refusal path: counted by the gate, one line per reason per interval
            self._warn(code, f"angular_rate_profile sample rejected ({code}): ")
            return False
        if wx != 0.0 or wy != 0.0:
            self._warn("omega_xy", "Ωx, Ωy of the profile are ignored (single-axis model, eq. 2)")
        return True

    def _warn(self, code: str, text: str) -> None:
        """Log ``text`` (and the gate's reason for a refusal) when ``code`` is due (Throttle)."""
        n = self._throttle.due(code, self._steady.now().nanoseconds * 1e-9)
        if n is None:
            return
        reason = self._gate.reason() if code in self._gate.refused else ""
        more = f" ({n} since the last such line)" if n > 1 else ""
        self.get_logger().warning(text + reason + more)

    def _check_publisher(self) -> None:
        """Release the followed publisher once it has left the graph (then another may follow).

        A graph query, made only when another publisher's knots were refused or the topic
        has no publisher: never on the path of a knot. Absent from two checks in a row (a
        status period apart), so that a graph cache a moment behind the data releases nothing.
        """
        gate, sub = self._gate, self._knot_sub
        if sub is None or gate.publisher is None:
            return
        refusals = gate.refused["publisher"]
        if refusals == self._publisher_refusals and sub.get_publisher_count() > 0:
            self._absent = 0
            return
        self._publisher_refusals = refusals
        infos = self.get_publishers_info_by_topic(sub.topic_name)
        if gate.publisher in {bytes(i.endpoint_gid) for i in infos}:
            self._absent = 0
            return
        self._absent += 1
        if self._absent >= 2:
            self._absent = 0
            gate.release_publisher()
            self.get_logger().warning(
                "angular_rate_profile: the publisher followed so far left the graph; the next "
                "one may take over (a hand-over, counted in sim_status)"
            )

    def _publish_status(self) -> None:
        """``sim_status`` when anything it reports changed (see the module docstring)."""
        self._check_publisher()
        core, gate = self._core, self._gate
        key = (core.samples, gate.accepted, gate.refused_total, gate.handovers, core.done)
        if key == self._status_sent:
            return
        self._status_sent = key
        values: dict[str, float | int | str] = {
            "sim_t": core.t,
            "samples": core.samples,
            "done": int(core.done),
            "held_knots": len(core.follower),
        }
        values.update(gate.counters())
        self._status_pub.publish(
            cv.diagnostic_array(
                t=core.t,
                statuses=[("sim_status", core.config.mode, values)],
                hardware_id=self.get_name(),
            )
        )

    def _on_consumer(self, msg: DiagnosticArray) -> None:
        for st in msg.status:
            try:
                t = cv.status_time(st)
            except ValueError as exc:
                self.get_logger().warning(
                    f"estimator_status ignored: {exc}", throttle_duration_sec=WARN_THROTTLE_S
                )
                continue
            if t is not None:
                self._consumer_t = t
                self._estimator = cv.diagnostic_values(st)
        self._guard.trigger()

    def _on_recorder(self, msg: DiagnosticArray) -> None:
        for st in msg.status:
            values = cv.diagnostic_values(st)
            try:
                self._recorders[st.hardware_id] = recorder_progress(values)
            except ValueError as exc:
                self.get_logger().warning(
                    f"recorder_status ignored: {exc}", throttle_duration_sec=WARN_THROTTLE_S
                )
        self._guard.trigger()

    def _say_once(self, text: str) -> None:
        if text not in self._said:
            self._said.add(text)
            self.get_logger().info(text)

    def _sent(self, pub: Any, n: int = 1) -> None:
        self._published[pub.topic_name] = self._published.get(pub.topic_name, 0) + n

    def _recorder_limits(self) -> tuple[float | None, int]:
        """The slowest recorder's last batch time and the backlog with the next block."""
        if not self._recorders:
            return None, 0
        recs = self._recorders.values()
        n = len(
            output_indices(
                k0=self._core.samples,
                n=self._cfg.sim.batch_samples,
                decimation=self._cfg.decimation,
            )
        )
        nxt = {self._state_pub.topic_name: n, self._truth_pub.topic_name: n}
        nxt[self._batch_pub.topic_name] = 1
        if self._loop_pub is not None:
            nxt[self._loop_pub.topic_name] = 1
        limits = {}
        if self._clock_pub is not None:
            nxt[self._clock_pub.topic_name] = 1
            # its KEEP_LAST history is short: a stalled recorder must not fall out of it
            limits[self._clock_pub.topic_name] = ct.CLOCK_TOPIC.qos.depth // 2
        # the estimator's imu too: a recorder that lags on it must hold the run as well
        published = {
            **self._published,
            **estimator_published(self._estimator, self._imu_topic),
        }
        backlog = recorder_backlog(published, recs, nxt, limits)
        return recorder_time(self._batch_pub.topic_name, recs), backlog

    def _on_clock(self, msg: ClockMsg) -> None:
        self._core.clock_limit = cv.stamp_seconds(msg.clock)
        self._guard.trigger()

    def _kick(self) -> None:
        if self._recorders:
            # A recorder that is gone (its node seen publishing its status, now no longer)
            # holds nothing. Seen first: the graph may learn a node's name after its status.
            live = {
                info.node_name
                for info in self.get_publishers_info_by_topic(self._recorder_sub.topic_name)
            }
            self._recorders_seen |= live & self._recorders.keys()
            for name in [n for n in self._recorders if n in self._recorders_seen - live]:
                del self._recorders[name]
                self._recorders_seen.discard(name)
        self._guard.trigger()

    def _checked(self, values: dict[str, Any]) -> SimNodeConfig:
        # refused here, with its reason, rather than in the post-set callback
        cfg = build_config(values)
        self._core.check_reconfigure(cfg.sim)
        return cfg

    def _apply(self, cfg: object) -> None:
        assert isinstance(cfg, SimNodeConfig)
        self._core.reconfigure(cfg.sim)
        self._gate.policy = cfg.knots
        self._cfg = cfg

    # -- the work: one block per trigger ------------------------------------------------
    def _ready(self) -> bool:
        wall = (
            None if self._wall0 is None else (self._steady.now() - self._wall0).nanoseconds * 1e-9
        )
        monitors = [self._truth_pub.get_subscription_count()]
        if self._clock_pub is not None:
            monitors.append(self._clock_pub.get_subscription_count())
        recorder_t, backlog = self._recorder_limits()
        return self._cfg.flow.may_publish(
            sim_t=self._core.t,
            wall_elapsed=wall,
            consumer_t=self._consumer_t,
            batch_readers=min(
                p.get_subscription_count()
                for p in (self._batch_pub, self._loop_pub)
                if p is not None
            ),
            monitor_readers=min(monitors),
            state_readers=self._state_pub.get_subscription_count(),
            recorder_t=recorder_t,
            backlog=backlog,
        )

    def _work(self) -> None:
        if not self._ready():
            if self._wall0 is None:
                f = self._cfg.flow
                wanted = (
                    (f.wait_for_subscribers, ct.MASS_STATE_BATCH.name),
                    (f.wait_for_monitors, f"{ct.IMU_TRUTH.name} (and /clock)"),
                    (f.wait_for_state_subscribers, ct.MASS_STATE.name),
                )
                self._say_once(
                    "waiting for readers: "
                    + ", ".join(f"{n} of {topic}" for n, topic in wanted if n > 0)
                )
            return
        try:
            blk = self._core.next_block()
        except ValueError as exc:
            # what the core refuses to integrate (it says why) stops the stream, not the
            # node: it holds, keeps its publishers, and says so
            self.get_logger().warning(
                f"simulation holds at t={self._core.t!r}: {exc}",
                throttle_duration_sec=WARN_THROTTLE_S,
            )
            return
        if blk is None:
            if self._core.done and not self._finished_logged:
                self._finished_logged = True
                self.get_logger().info(
                    f"simulation finished at t={self._core.t!r} s ({self._core.samples} samples)"
                )
            if self._core.done:
                self._end()
            elif self._wall0 is None:
                self._say_once(self._first_input())
            self._heartbeat()
            return
        if self._wall0 is None:
            self._wall0 = self._steady.now()
        self._batch_pub.publish(batch_codec.encode(blk.t, blk.state, blk.force))
        self._sent(self._batch_pub)
        if self._loop_pub is not None and blk.loop is not None and blk.loop.shape[0]:
            self._loop_pub.publish(loop_codec.loop_state_msg(blk.loop))
            self._sent(self._loop_pub)
        if self._clock_pub is not None:
            # right after the batch: the tick marks when these states were published
            self._clock_pub.publish(cv.clock_msg(float(blk.t[-1])))
            self._sent(self._clock_pub)
            self._last_tick = (float(blk.t[-1]), self._steady.now())
        k0 = self._core.samples - blk.t.size
        cfg = self._cfg
        outputs = output_indices(k0=k0, n=blk.t.size, decimation=cfg.decimation)
        for i in outputs:
            t = float(blk.t[i])
            self._state_pub.publish(
                cv.joint_state_msg(t, blk.state[i], blk.force[i], frame_id=cfg.frame_id)
            )
            self._truth_pub.publish(
                cv.imu_truth_msg(
                    t=t, omega=blk.omega[i], phi=float(blk.phi[i]), frame_id=cfg.frame_id
                )
            )
        self._sent(self._state_pub, outputs.size)
        self._sent(self._truth_pub, outputs.size)
        self._guard.trigger()

    def _first_input(self) -> str:
        """What the first block waits for, in words (logged once)."""
        needs = []
        if self._cfg.sim.follows_profile:
            needs.append(f"knots on {ct.ANGULAR_RATE_PROFILE.name} (profile_node, or a publisher)")
        limit = self._core.clock_limit
        if limit is not None and limit < self._core.t + self._cfg.sim.dt:
            needs.append(f"{ct.CLOCK_TOPIC.name} (use_sim_time, publish_clock false)")
        return "waiting for " + " and ".join(needs or ["input"])

    def _end(self) -> None:
        """Complete ``finished`` once the readers hold the whole run (exit_when_done)."""
        if not self._cfg.exit_when_done or self.finished.done():
            return
        # a reader waited for is one on the graph now (one that left holds nothing more)
        estimator = (
            (self._estimator or {}) if self.count_publishers(ct.ESTIMATOR_STATUS.name) else None
        )
        # every recorder on the graph; one not heard from yet holds nothing
        recorders = list(self._recorders.values()) or [RecorderProgress()]
        if not self.count_publishers(ct.RECORDER_STATUS.name):
            recorders = []
        waits = waiting_for(
            end_t=self._core.t,
            dt=self._cfg.sim.dt,
            estimator=estimator,
            recorders=recorders,
            batch_topic=self._batch_pub.topic_name,
            output_topics=tuple(
                self.resolve_topic_name(t.name) for t in (ct.IMU, ct.IDENTIFICATION)
            ),
        )
        if waits is not None:
            self._say_once(f"run done; waiting for {waits} before exiting")
            return
        self.get_logger().info("run done and its readers hold all of it: exiting")
        self.finished.set_result(True)

    def _heartbeat(self) -> None:
        """Re-send the last /clock tick while waiting (see the module docstring)."""
        if self._clock_pub is None or self._last_tick is None or self._core.done:
            return
        t, sent = self._last_tick
        now = self._steady.now()
        if heartbeat_due(last_sent=sent.nanoseconds * 1e-9, now=now.nanoseconds * 1e-9):
            self._clock_pub.publish(cv.clock_msg(t))
            self._sent(self._clock_pub)
            self._last_tick = (t, now)


def main(args: list[str] | None = None) -> int:
    """Console entry point ``sim_node``."""
    return main_for(SimNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
