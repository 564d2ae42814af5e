"""estimator_node: turns the full-rate proof-mass batches into angular rate, angle and Imu.

Thin ROS shell around :class:`vibrogyro_ros.core.estimator_stream.EstimatorCore`.

Subscribes
    ``mass_state_batch`` (std_msgs/Float64MultiArray, reliable KEEP_ALL); in the closed-loop
    modes also ``loop_state`` (the controller's loop states, whence the estimates come).
Publishes
    ``imu`` (sensor_msgs/Imu, REP 145; numbers from :func:`vibrogyro_ros.conversions.imu_fields`),
    ``identification`` (diagnostic_msgs/DiagnosticArray, reliable transient-local) in
    identify mode, and its ``identification/solution`` status alone on
    ``identification_solution`` (reliable transient-local, the latest only: a late
    ``ros2 topic echo --once`` gets the solution), ``estimator_status``
    (diagnostic_msgs/DiagnosticArray, transient-local: samples, batches, gaps, missing
    samples, last time, and ``pending_outputs`` / ``last_output_t``: outputs queued for
    pacing, stamp of the last one published; ``imu_published``: ``imu`` messages published,
    which sim_node holds a recorder's backlog against) after every batch and when the paced queue
    empties; in the closed-loop modes first a status ``estimator_status/loop`` (lock,
    amplitude error, updates), at level WARN with the reason while the loop is not locked.

With ``max_real_time_factor`` > 0 (a run paced to wall time) each output goes out at its own
wall time (:mod:`vibrogyro_ros.nodes.pacing`), so a sensor-data reader gets one ``imu`` at a
time; unpaced runs publish a batch's outputs at once, as the batch is processed (bursts).

A gap in the batch stream (time discontinuity) is logged as a warning and re-initializes the
estimator; a malformed batch is rejected with a rate-limited warning. The node never stops
on input.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, fields
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from sensor_msgs.msg import Imu
from std_msgs.msg import Float64MultiArray

from vibrogyro_ros import batch_codec, loop_codec
from vibrogyro_ros import contract as ct
from vibrogyro_ros import conversions as cv
from vibrogyro_ros.core.config import EstimatorNodeConfig
from vibrogyro_ros.core.estimator_stream import EstimatorCore, EstimatorStep
from vibrogyro_ros.core.identification import CandidateSet, PaperResult
from vibrogyro_ros.core.parameters import MAX_HELD_BATCHES, node_parameters
from vibrogyro_ros.nodes.common import (
    WARN_THROTTLE_S,
    declare_all,
    frame_id_value,
    install_validator,
    main_for,
    publish_failures,
    publisher,
    qos_profile,
    read_values,
)
from vibrogyro_ros.nodes.pacing import OutputPacer

#: estimator_node's parameters: its rows of the parameter table (the resonator ones are
#: the sim's: same names, one file).
ESTIMATOR_PARAMS = node_parameters("estimator_node")


@dataclass(frozen=True, kw_only=True)
class EstimatorShellConfig:
    """estimator_node's parameters: the core's configuration and the frame id."""

    core: EstimatorNodeConfig
    frame_id: str
    wait_for_imu_subscribers: int = 0
    max_real_time_factor: float = 0.0


#: Parameters of the ROS shell only (not the core's configuration).
_SHELL = tuple(
    p.name for p in ESTIMATOR_PARAMS if p.name not in {f.name for f in fields(EstimatorNodeConfig)}
)


def build_config(values: dict[str, Any]) -> EstimatorShellConfig:
    """Build the configuration from parameter values (raises ValueError naming one)."""
    kw = {k: v for k, v in values.items() if k not in _SHELL}
    for k in ("identify_omegas", "initial_state"):
        if isinstance(kw.get(k), list | tuple):
            # (anything else is left for EstimatorNodeConfig to name)
            kw[k] = tuple(kw[k])
    return EstimatorShellConfig(
        core=EstimatorNodeConfig(**kw),
        frame_id=frame_id_value(values),
        wait_for_imu_subscribers=int(values["wait_for_imu_subscribers"]),
        max_real_time_factor=float(values["max_real_time_factor"]),
    )


def identification_statuses(
    tests: tuple[CandidateSet, ...], result: PaperResult | None
) -> list[tuple[str, str, dict[str, float | int | str]]]:
    """Diagnostic statuses of identification outputs, keys after the paper's symbols."""
    out: list[tuple[str, str, dict[str, float | int | str]]] = []
    for cs in tests:
        e = cs.ellipse
        out.append(
            (
                f"identification/omega={cs.omega!r}/ellipse",
                cs.status,
                {"omega": cs.omega, "a": e.a, "b": e.b, "phi": e.phi, "status": cs.status},
            )
        )
        for i, tr in enumerate(cs.triples):
            out.append(
                (
                    f"identification/omega={cs.omega!r}/candidate{i}",
                    cs.message,
                    {
                        "omega": cs.omega,
                        "h": tr.h,
                        "omega_n_sq": tr.omega_n_sq,
                        "k_xy": tr.k_xy,
                        "k_xx": tr.k_xx,
                        "k_yy": tr.k_yy,
                        "family": tr.family,
                    },
                )
            )
    if result is not None:
        vals: dict[str, float | int | str] = {"status": result.status, "mismatch": result.mismatch}
        if result.solution is not None:
            s = result.solution
            vals.update(h=s.h, omega_n_sq=s.omega_n_sq, k_xy=s.k_xy, k_xx=s.k_xx, k_yy=s.k_yy)
        out.append(("identification/solution", result.message, vals))
    return out


def estimator_outputs(
    step: EstimatorStep, *, frame_id: str, hardware_id: str, last_t: float
) -> list[tuple[str, Any, int]]:
    """``(topic, message, stamp ns)`` of one estimator step, in publication order.

    The one mapping from estimates to ``imu`` (REP 145) and ``identification`` messages:
    the node publishes these, and ``vibrogyro replay`` records them, so a replay with the
    recorded parameters reproduces the live messages exactly.
    """
    out: list[tuple[str, Any, int]] = []
    est = step.estimates
    for i in range(len(est)):
        f = cv.imu_fields(
            t=float(est.t[i]),
            rate=float(est.rate[i]),
            angle=float(est.angle[i]),
            rate_variance=float(est.rate_var[i]),
            angle_variance=float(est.angle_var[i]),
        )
        if f is not None:
            out.append(("imu", cv.imu_msg(f, frame_id=frame_id), f.stamp_ns))
    if step.identify is not None:
        msg = cv.diagnostic_array(
            t=last_t,
            statuses=identification_statuses(step.identify.tests, step.identify.result),
            hardware_id=hardware_id,
        )
        out.append(("identification", msg, cv.seconds_to_ns(last_t)))
    return out


class EstimatorNode(Node):
    """The estimator node (see the module docstring)."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__("estimator_node", **kwargs)
        declare_all(self, ESTIMATOR_PARAMS)
        self._cfg = build_config(read_values(self, ESTIMATOR_PARAMS))
        self._core = EstimatorCore(config=self._cfg.core)
        install_validator(self, ESTIMATOR_PARAMS, build_config, self._apply)
        self._imu_pub = publisher(self, Imu, ct.IMU.name, qos_profile(ct.IMU.qos))
        self._id_pub = publisher(
            self, DiagnosticArray, ct.IDENTIFICATION.name, qos_profile(ct.IDENTIFICATION.qos)
        )
        self._status_pub = publisher(
            self, DiagnosticArray, ct.ESTIMATOR_STATUS.name, qos_profile(ct.ESTIMATOR_STATUS.qos)
        )
        self._solution_pub = publisher(
            self,
            DiagnosticArray,
            ct.IDENTIFICATION_SOLUTION.name,
            qos_profile(ct.IDENTIFICATION_SOLUTION.qos),
        )
        # paced outputs: (due wall s, topic, message, stamp s), in stamp order
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._queue: deque[tuple[float, str, Any, float]] = deque()
        self._last_output_t = -1.0
        self._imu_published = 0  # for the recorders' back-pressure (sim_node)
        self._pacer: OutputPacer | None = None
        self._pace_timer = self.create_timer(
            1.0, self._release_due, clock=self._steady, autostart=False
        )
        # raw: the CDR bytes are decoded straight into a numpy view (no Python message)
        self.create_subscription(
            Float64MultiArray,
            ct.MASS_STATE_BATCH.name,
            self._on_batch,
            qos_profile(ct.MASS_STATE_BATCH.qos),
            raw=True,
        )
        if self._cfg.core.sim_config.closed_loop:
            # closed-loop modes: the estimates come from the controller's loop states
            self.create_subscription(
                Float64MultiArray,
                ct.LOOP_STATE.name,
                self._on_loop,
                qos_profile(ct.LOOP_STATE.qos),
                raw=True,
            )
        self._held_loops: list[bytes] = []
        # Batches that arrive before imu has its readers are held, in order: an Imu sample
        # published before the writer has matched a reader never reaches it (volatile).
        self._held: list[bytes] | None = None
        if self._cfg.wait_for_imu_subscribers > 0:
            self._held = []
            self._release_timer = self.create_timer(
                0.02, self._release, clock=Clock(clock_type=ClockType.STEADY_TIME)
            )

    def _apply(self, cfg: object) -> None:
        assert isinstance(cfg, EstimatorShellConfig)
        if cfg.max_real_time_factor != self._cfg.max_real_time_factor:
            self._pacer = None  # a new pace, a new schedule
        self._cfg = cfg
        self._core.reconfigure(cfg.core)

    def _on_batch(self, raw: bytes) -> None:
        if self._held is not None:
            self._held.append(raw)
            self._release()
            return
        self._process(raw)

    def _release(self) -> None:
        if self._held is None:
            return
        readers = self._imu_pub.get_subscription_count()
        if readers < self._cfg.wait_for_imu_subscribers:
            if len(self._held) < MAX_HELD_BATCHES:
                return
            # The wait is a start-up aid, not a reason to hold a run in memory for good.
            self.get_logger().warning(
                f"imu has {readers} of wait_for_imu_subscribers="
                f"{self._cfg.wait_for_imu_subscribers} subscribers after {len(self._held)} "
                "held batches: publishing without them"
            )
        held, self._held = self._held, None  # from now on, batch by batch
        self.destroy_timer(self._release_timer)
        for raw in held:
            self._process(raw)
        loops, self._held_loops = self._held_loops, []
        for raw in loops:
            self._process_loop(raw)

    def _on_loop(self, raw: bytes) -> None:
        if self._held is not None:
            self._held_loops.append(raw)
            self._release()
            return
        self._process_loop(raw)

    def _process_loop(self, raw: bytes) -> None:
        try:
            step = self._core.feed_loop(loop_codec.decode(raw))
        except ValueError as exc:
            self.get_logger().warning(
                f"loop_state rejected: {exc}", throttle_duration_sec=WARN_THROTTLE_S
            )
            return
        self._publish(step)

    def _process(self, raw: bytes) -> None:
        try:
            step = self._core.feed(batch_codec.decode(raw))
        except ValueError as exc:
            self.get_logger().warning(
                f"mass_state_batch rejected: {exc}", throttle_duration_sec=WARN_THROTTLE_S
            )
            return
        self._publish(step)

    def _publish(self, step: EstimatorStep) -> None:
        if step.gap is not None:
            self.get_logger().warning(step.gap.describe())
        c = self._core
        rtf = self._cfg.max_real_time_factor
        now = self._now()
        if rtf <= 0.0:
            # pacing switched off: what it still holds goes first, in order
            while self._queue:
                _, topic, msg, stamp = self._queue.popleft()
                self._send(topic, msg, stamp)
        for topic, msg, stamp_ns in estimator_outputs(
            step, frame_id=self._cfg.frame_id, hardware_id=self.get_name(), last_t=c.last_t
        ):
            if rtf <= 0.0:
                self._send(topic, msg, stamp_ns * 1e-9)
                continue
            if self._pacer is None:
                self._pacer = OutputPacer(rtf=rtf)
            self._queue.append(
                (self._pacer.deadline(stamp_ns * 1e-9, now), topic, msg, stamp_ns * 1e-9)
            )
        self._release_due(status=False)
        self._publish_status()

    def _now(self) -> float:
        return self._steady.now().nanoseconds * 1e-9

    def _send(self, topic: str, msg: Any, stamp: float) -> None:
        if topic == "imu":
            self._imu_published += bool(self._imu_pub.publish(msg))
        else:
            self._id_pub.publish(msg)
            solution = [st for st in msg.status if st.name == "identification/solution"]
            if solution:
                # latched on its own (depth 1): a late reader sees the solution first
                self._solution_pub.publish(DiagnosticArray(header=msg.header, status=solution))
        self._last_output_t = max(self._last_output_t, stamp)

    def _release_due(self, *, status: bool = True) -> None:
        """Publish the paced outputs that are due; set the timer to the next one."""
        released = False
        now = self._now()
        at = now
        while self._queue:
            due, topic, msg, stamp = self._queue[0]
            at = due if self._pacer is None else self._pacer.send_time(due, stamp)
            if at > now:
                break
            self._queue.popleft()
            self._send(topic, msg, stamp)
            if self._pacer is not None:
                self._pacer.sent(stamp, at)
            released = True
        if self._queue:
            self._pace_timer.timer_period_ns = max(int((at - now) * 1e9), 100_000)
            self._pace_timer.reset()
        else:
            self._pace_timer.cancel()
            if released and status:
                self._publish_status()  # the queue is empty: the run's end may see it

    def _publish_status(self) -> None:
        c = self._core
        values = {
            **c.counters(),
            "pending_outputs": len(self._queue),
            "last_output_t": self._last_output_t,
            "imu_published": self._imu_published,
        }
        # failed publishes (GuardedPublisher): dropped, counted, reported here
        values["publish_failures"] = sum(publish_failures(self).values())
        # WARN (with the cause and the remedy) while outputs cannot be provided
        level, message = c.health()
        statuses = [("estimator_status", message, values)]
        levels = {"estimator_status": level}
        loop = c.loop_status()
        if loop is not None:
            # first: readers that keep the last status take the stream counters
            statuses.insert(0, ("estimator_status/loop", loop[1], loop[2]))
            # WARN (1) while the loop is not locked: the message says why
            levels["estimator_status/loop"] = 0 if loop[0] else 1
        self._status_pub.publish(
            cv.diagnostic_array(
                t=c.last_t, statuses=statuses, hardware_id=self.get_name(), levels=levels
            )
        )


def main(args: list[str] | None = None) -> int:
    """Console entry point ``estimator_node``."""
    return main_for(EstimatorNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
