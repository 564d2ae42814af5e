"""Shared wiring of the vibrogyro nodes: parameter declaration, validation, QoS and main().

Each node declares its rows of the parameter table
(:func:`vibrogyro_ros.core.parameters.node_parameters`); :func:`declare_all` declares them
with descriptors and ranges (:func:`descriptor`), :func:`read_values` reads them back, and
:func:`install_validator` refuses any runtime update whose merged parameter set does not
build the node's frozen configuration (the dataclass's own ValueError becomes the
``SetParametersResult.reason``). Nothing here computes anything about the gyroscope.
"""

from __future__ import annotations

import sys
from collections.abc import Callable, Sequence
from typing import Any

import rclpy
from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    SetParametersResult,
)
from rclpy._rclpy_pybind11 import RCLError
from rclpy.exceptions import NotInitializedException, ParameterException
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter as RclpyParameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from vibrogyro_ros.allocator import tune_allocator
from vibrogyro_ros.contract import QosSpec
from vibrogyro_ros.core.parameters import Parameter, ranges
from vibrogyro_ros.core.params import check_ranges, is_real

#: Rate limit of the warnings about rejected input (s, wall time).
WARN_THROTTLE_S = 2.0
#: Largest magnitude accepted by unbounded floating-point parameters.
BIG = 1.0e12

_HISTORY = {"keep_last": HistoryPolicy.KEEP_LAST, "keep_all": HistoryPolicy.KEEP_ALL}
_RELIABILITY = {
    "reliable": ReliabilityPolicy.RELIABLE,
    "best_effort": ReliabilityPolicy.BEST_EFFORT,
}
_DURABILITY = {
    "volatile": DurabilityPolicy.VOLATILE,
    "transient_local": DurabilityPolicy.TRANSIENT_LOCAL,
}


def qos_profile(spec: QosSpec) -> QoSProfile:
    """The rclpy profile of a contract QoS (:mod:`vibrogyro_ros.contract`)."""
    return QoSProfile(
        history=_HISTORY[spec.history],
        depth=spec.depth,
        reliability=_RELIABILITY[spec.reliability],
        durability=_DURABILITY[spec.durability],
    )


class GuardedPublisher:
    """A publisher whose ``publish`` never raises out of a callback: a failure is counted.

    A reliable KEEP_ALL writer whose reader stopped (a stopped recorder, a SIGSTOPped
    process) fills its history, and rmw's ``publish`` then fails after its blocking time
    (``RCLError: Failed to publish``); raised from a timer or subscription callback, that
    ended the node. Here the message is dropped, the failure counted per topic
    (:func:`publish_failures`) and warned about (rate-limited), and the node goes on.
    Everything else is the rclpy publisher's (attribute access falls through to it).
    """

    def __init__(self, node: Node, pub: Any) -> None:
        self._node = node
        self._pub = pub
        self._topic = str(pub.topic_name)
        counts: dict[str, int] = node.__dict__.setdefault("_vibrogyro_publish_failures", {})
        counts.setdefault(self._topic, 0)
        self._counts = counts

    def publish(self, msg: Any) -> bool:
        """Publish ``msg``; False (counted, warned) if the middleware refused it."""
        try:
            self._pub.publish(msg)
        except RCLError as exc:
            self._counts[self._topic] += 1
            n = self._counts[self._topic]
            reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            self._node.get_logger().warning(
                f"{self._topic}: publish failed ({n} so far), message dropped: {reason}",
                throttle_duration_sec=WARN_THROTTLE_S,
            )
            return False
        return True

    def __getattr__(self, name: str) -> Any:
        return getattr(self._pub, name)


def publisher(node: Node, msg_type: Any, topic: str, qos: QoSProfile) -> GuardedPublisher:
    """``node.create_publisher`` wrapped in a :class:`GuardedPublisher` (every node's one way)."""
    return GuardedPublisher(node, node.create_publisher(msg_type, topic, qos))


def publish_failures(node: Node) -> dict[str, int]:
    """Failed publishes of ``node`` so far, per topic (``{}`` before its first publisher)."""
    return dict(node.__dict__.get("_vibrogyro_publish_failures", {}))


def descriptor(spec: Parameter) -> ParameterDescriptor:
    """ParameterDescriptor of a table row, with a FloatingPointRange / IntegerRange for numbers."""
    d = ParameterDescriptor(name=spec.name, description=spec.text, read_only=spec.read_only)
    if isinstance(spec.default, (bool, str)):
        return d
    if isinstance(spec.default, int):
        lo = int(spec.lo) if spec.lo is not None else -(2**62)
        hi = int(spec.hi) if spec.hi is not None else 2**62
        d.integer_range = [IntegerRange(from_value=lo, to_value=hi, step=0)]
    elif isinstance(spec.default, float):
        lo_f = float(spec.lo) if spec.lo is not None else -BIG
        hi_f = float(spec.hi) if spec.hi is not None else BIG
        d.floating_point_range = [FloatingPointRange(from_value=lo_f, to_value=hi_f, step=0.0)]
    elif spec.lo is not None or spec.hi is not None:
        # arrays: the range is documented here and checked by read_values / the validator
        d.additional_constraints = f"each element in [{spec.lo}, {spec.hi}]"
    return d


def frame_id_value(values: dict[str, Any]) -> str:
    """The ``frame_id`` parameter, refused by name unless a non-empty name without blanks.

    Checked here because a parameter file for an offline replay can hold anything: the value
    must be a string (not null, not a number) that tf2 can look up.
    """
    v = values["frame_id"]
    if not isinstance(v, str):
        raise ValueError(f"frame_id: must be a string, got {v!r}")
    if not v or any(c.isspace() for c in v):
        # tf2 cannot look up an empty frame, or one with blanks
        raise ValueError(f"frame_id: must be a non-empty name without blanks, got {v!r}")
    return v


def _is_float_array(spec: Parameter) -> bool:
    d = spec.default
    return isinstance(d, tuple) and all(isinstance(v, float) for v in d)  # () included


def declare_all(node: Node, specs: Sequence[Parameter]) -> None:
    """Declare every parameter with its default and descriptor.

    A floating-point parameter, or array of them, also takes integers (``-p duration:=10``,
    ``initial_state: [0, 0, 0, 0]`` in a file), which rclpy's strict typing refuses: its
    descriptor allows any type, and :func:`spec_value` admits integers as numbers and names
    anything else. An empty array default is declared without a value (rclpy would type the
    empty list as a byte array); reading it gives the default.
    """
    for s in specs:
        desc = descriptor(s)
        if isinstance(s.default, float) or _is_float_array(s):
            desc.dynamic_typing = True
        if s.default == ():
            node.declare_parameter(s.name, None, desc)
            continue
        default = list(s.default) if isinstance(s.default, tuple) else s.default
        node.declare_parameter(s.name, default, desc)


def spec_value(spec: Parameter, value: Any) -> Any:
    """A parameter's value as plain Python: arrays as tuples, numbers for float specs.

    Raises ValueError naming the parameter when a floating-point parameter or array
    (declared with dynamic typing, see :func:`declare_all`) holds something other than
    numbers.
    """
    if value is None:
        value = spec.default  # declared without a value (an empty array default), unset
    if isinstance(spec.default, float):
        if not is_real(value):
            raise ValueError(f"{spec.name}: must be a number, got {value!r}")
        return float(value)
    if _is_float_array(spec):
        if hasattr(value, "tolist"):
            value = value.tolist()  # the parameter service hands arrays as array.array
        if not isinstance(value, (list, tuple)) or not all(is_real(v) for v in value):
            raise ValueError(f"{spec.name}: must be a list of numbers, got {value!r}")
        return tuple(float(v) for v in value)
    if isinstance(spec.default, tuple):
        return tuple(value)  # a string array (rclpy's static typing holds it to strings)
    return value


def _current_values(node: Node, specs: Sequence[Parameter]) -> dict[str, Any]:
    return {s.name: spec_value(s, node.get_parameter(s.name).value) for s in specs}


def read_values(node: Node, specs: Sequence[Parameter]) -> dict[str, Any]:
    """The current parameter values as plain Python (:func:`spec_value`), range-checked.

    The check matters at start-up: rclpy applies a descriptor's floating-point range to
    doubles only, so an integer literal (admitted by dynamic typing) would pass it.
    """
    values = _current_values(node, specs)
    check_ranges(values, ranges(specs))
    return values


def install_validator(
    node: Node,
    specs: Sequence[Parameter],
    build: Callable[[dict[str, Any]], object],
    apply: Callable[[object], None],
) -> None:
    """Refuse parameter updates that do not build a valid configuration; apply the rest.

    ``build`` is the configuration's constructor on the merged values (it raises ValueError
    naming the field); ``apply`` receives the new configuration after a successful update.
    """
    pending: list[object] = []
    by_name = {s.name: s for s in specs}

    def on_set(params: list[RclpyParameter]) -> SetParametersResult:
        try:
            values = _current_values(node, specs)  # (range-checked below, once merged)
            for p in params:
                # Only this node's own parameters build its configuration (use_sim_time and
                # other rclpy parameters are rclpy's to check).
                if p.name not in by_name:
                    continue
                if p.type_ == RclpyParameter.Type.NOT_SET:
                    # dynamic typing would let a delete through: the default would take over
                    # silently, and every later update fail on the missing name
                    raise ValueError(f"{p.name}: cannot be undeclared")
                values[p.name] = spec_value(by_name[p.name], p.value)
            check_ranges(values, ranges(specs))
            cfg = build(values)
        except (ValueError, TypeError) as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        pending.append(cfg)
        return SetParametersResult(successful=True)

    def post_set(params: list[RclpyParameter]) -> None:
        del params
        if pending:
            apply(pending.pop())
            pending.clear()

    node.add_on_set_parameters_callback(on_set)
    node.add_post_set_parameters_callback(post_set)


def main_for(factory: Callable[[], Node], args: Sequence[str] | None = None) -> int:
    """Run one node until SIGINT / shutdown; return the exit code.

    A configuration error at start-up (bad parameter file) is one line on stderr and exit 2.
    """
    tune_allocator()
    rclpy.init(args=list(args) if args is not None else sys.argv)
    node: Node | None = None
    try:
        node = factory()
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (RuntimeError, NotInitializedException):
        # SIGINT shut the context down while the node was still being built (rclpy raises
        # RCLError, a RuntimeError, or NotInitializedException, depending on the moment): a
        # stop request during start-up, not a failure.
        if rclpy.ok():
            raise
    except (ValueError, ParameterException) as exc:
        sys.stderr.write(f"{getattr(node, 'get_name', lambda: 'vibrogyro')()}: error: {exc}\n")
        return 2
    finally:
        if node is not None:
            close = getattr(node, "close", None)
            if close is not None:
                close()
            node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()
    return 0
