"""profile_node: publishes the base angular-rate profile Ωz(t) on ``angular_rate_profile``.

Thin ROS shell around :mod:`vibrogyro_ros.core.profile`: a generator (constant, steps,
ramp, sine, chirp or a CSV table) is sampled on the knot grid ``k · knot_spacing`` and the
knots are published (geometry_msgs/Vector3Stamped, stamp = simulation time of the knot,
reliable KEEP_ALL) *ahead* of simulation time: ``lookahead`` seconds once the simulator has
subscribed, then up to ``clock + lookahead`` on every ``/clock`` message. The simulator
integrates only what the knots cover, so the run does not depend on DDS timing; any other
publisher of the same topic (a larger stack's body rate) drives the simulator the same way.

sim_node follows one publisher only (the profile contract, :mod:`vibrogyro_ros.core.knots`):
profile_node warns when another one appears on its topic. A ``/clock`` time far beyond the
knots released (a rogue clock) releases at most :data:`MAX_KNOTS_AHEAD` knots a tick, so
no clock makes the node allocate more than that at once.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from typing import Any

from geometry_msgs.msg import Vector3Stamped
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rosgraph_msgs.msg import Clock as ClockMsg

from vibrogyro_ros import contract as ct
from vibrogyro_ros import conversions as cv
from vibrogyro_ros.core.parameters import node_parameters
from vibrogyro_ros.core.profile import KnotStream, RateProfile, make_profile
from vibrogyro_ros.nodes.common import (
    declare_all,
    frame_id_value,
    install_validator,
    main_for,
    publisher,
    qos_profile,
    read_values,
)

#: profile_node's parameters: its rows of the parameter table.
PROFILE_PARAMS = node_parameters("profile_node")


#: Most knots published ahead of the clock (``lookahead / knot_spacing``).
MAX_KNOTS_AHEAD = 100_000


@dataclass(frozen=True, kw_only=True)
class ProfileNodeConfig:
    """profile_node's parameters; building it builds (and so validates) the generator."""

    profile: RateProfile
    omega_x: float
    omega_y: float
    knot_spacing: float
    lookahead: float
    frame_id: str
    wait_for_subscribers: int

    def __post_init__(self) -> None:
        for name in ("omega_x", "omega_y"):
            if not math.isfinite(getattr(self, name)):
                raise ValueError(f"{name}: must be finite")
        if not self.knot_spacing > 0.0:
            raise ValueError(f"knot_spacing: must be > 0, got {self.knot_spacing!r}")
        if not self.lookahead > 0.0:
            raise ValueError(f"lookahead: must be > 0, got {self.lookahead!r}")
        if self.lookahead > MAX_KNOTS_AHEAD * self.knot_spacing:
            # each knot is one message, all of them allocated at once
            raise ValueError(
                f"lookahead: {self.lookahead!r} s is more than {MAX_KNOTS_AHEAD:g} knots of "
                f"knot_spacing {self.knot_spacing!r} s ahead"
            )


def build_config(values: dict[str, Any]) -> ProfileNodeConfig:
    """Build the configuration from parameter values (raises ValueError naming one)."""
    profile = make_profile(
        values["profile"],
        value=values["value"],
        amplitude=values["amplitude"],
        frequency=values["frequency"],
        offset=values["offset"],
        phase=values["phase"],
        f0=values["f0"],
        f1=values["f1"],
        duration=values["chirp_duration"],
        t_start=values["t_start"],
        t_end=values["t_end"],
        start=values["start"],
        end=values["end"],
        step_times=tuple(values["step_times"]),
        step_values=tuple(values["step_values"]),
        table_file=values["table_file"],
    )
    return ProfileNodeConfig(
        profile=profile,
        omega_x=float(values["omega_x"]),
        omega_y=float(values["omega_y"]),
        knot_spacing=float(values["knot_spacing"]),
        lookahead=float(values["lookahead"]),
        frame_id=frame_id_value(values),
        wait_for_subscribers=int(values["wait_for_subscribers"]),
    )


class ProfileNode(Node):
    """The profile publisher (see the module docstring)."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__("profile_node", **kwargs)
        declare_all(self, PROFILE_PARAMS)
        self._cfg = build_config(read_values(self, PROFILE_PARAMS))
        self._stream = KnotStream(profile=self._cfg.profile, spacing=self._cfg.knot_spacing)
        install_validator(self, PROFILE_PARAMS, build_config, self._apply)
        self._pub = publisher(
            self,
            Vector3Stamped,
            ct.ANGULAR_RATE_PROFILE.name,
            qos_profile(ct.ANGULAR_RATE_PROFILE.qos),
        )
        self._clock_t: float | None = None
        self._started = False
        # knots not yet published (after a failed publish), oldest first, bounded
        self._unsent: deque[tuple[float, float]] = deque(maxlen=MAX_KNOTS_AHEAD)
        self._writers_seen = 1  # writers on the topic last seen (ours included)
        self.create_subscription(
            ClockMsg,
            ct.CLOCK_TOPIC.name,
            self._on_clock,
            qos_profile(ct.CLOCK_FOLLOWER),
        )
        # wall-time poll only to notice the simulator's subscription (discovery)
        self.create_timer(0.05, self._poll, clock=Clock(clock_type=ClockType.STEADY_TIME))

    def _apply(self, cfg: object) -> None:
        assert isinstance(cfg, ProfileNodeConfig)
        # knots already published stay; the new generator applies to the next ones
        self._stream.profile = cfg.profile
        self._cfg = cfg

    def _on_clock(self, msg: ClockMsg) -> None:
        self._clock_t = cv.stamp_seconds(msg.clock)
        if self._started:
            self._publish_until(self._clock_t + self._cfg.lookahead)

    def _poll(self) -> None:
        n = self.count_publishers(self._pub.topic_name)
        if n != self._writers_seen:
            self._writers_seen = n
            if n > 1:
                self.get_logger().warning(
                    f"{ct.ANGULAR_RATE_PROFILE.name} has {n} publishers: sim_node follows the "
                    "first whose knot it accepted and refuses (and counts) the others' knots"
                )
        if not self._started:
            if self._pub.get_subscription_count() < self._cfg.wait_for_subscribers:
                return
            self._started = True
        base = 0.0 if self._clock_t is None else self._clock_t
        self._publish_until(base + self._cfg.lookahead)

    def _publish_until(self, horizon: float) -> None:
        released = self._stream.released_until
        if math.isfinite(released):
            # a clock far ahead (a rogue's): the knots come a bounded chunk per tick
            horizon = min(horizon, released + MAX_KNOTS_AHEAD * self._cfg.knot_spacing)
        times, values = self._stream.advance(horizon)
        self._unsent.extend(zip(times.tolist(), values.tolist(), strict=True))
        w = [self._cfg.omega_x, self._cfg.omega_y, 0.0]
        while self._unsent:
            t, v = self._unsent[0]
            w[2] = float(v)
            if not self._pub.publish(cv.rate_msg(float(t), w, self._cfg.frame_id)):
                # refused (a stopped reader filled the writer's history): the knot and the
                # ones after it wait for the next call, so none is lost or reordered
                return
            self._unsent.popleft()


def main(args: list[str] | None = None) -> int:
    """Console entry point ``profile_node``."""
    return main_for(ProfileNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
