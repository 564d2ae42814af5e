"""Shared wiring of the vibrogyro nodes: parameter declaration, validation, QoS and main().

Each node declares its rows of the parameter table
(:func:`vibrogyro_ros.core.parameters.node_parameters`); :func:`declare_all` declares them
with descriptors and ranges (:func:`descriptor`) and keeps each one's table type (a pre-set
callback reads what users type as that type), :func:`read_values` reads them back, and
:func:`install_validator` refuses any runtime update whose merged parameter set does not
build the node's frozen configuration (the dataclass's own ValueError becomes the
``SetParametersResult.reason``). Nothing here computes anything about the gyroscope.
"""

from __future__ import annotations

import contextlib
import signal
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
from vibrogyro_ros.core.param_values import typed_value
from vibrogyro_ros.core.parameters import Parameter, ranges
from vibrogyro_ros.core.params import check_ranges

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


#: The rclpy type of each table type (:attr:`Parameter.type_name`).
_ROS_TYPES = {
    "bool": RclpyParameter.Type.BOOL,
    "integer": RclpyParameter.Type.INTEGER,
    "double": RclpyParameter.Type.DOUBLE,
    "string": RclpyParameter.Type.STRING,
    "double[]": RclpyParameter.Type.DOUBLE_ARRAY,
    "string[]": RclpyParameter.Type.STRING_ARRAY,
}

#: The node whose start-up runs in this process: a constructor that raises leaves no node
#: behind, and :func:`main_for`'s error line names it all the same.
_starting: list[Node] = []


def ros_parameter(spec: Parameter, value: Any) -> RclpyParameter:
    """An rclpy parameter of ``spec``'s declared type holding ``value`` (ValueError naming it)."""
    v = typed_value(spec, value)
    return RclpyParameter(
        spec.name, _ROS_TYPES[spec.type_name], list(v) if isinstance(v, tuple) else v
    )


def declare_all(node: Node, specs: Sequence[Parameter]) -> None:
    """Declare every parameter with its default, descriptor and table type.

    What a file, the command line or ``ros2 param set`` gives is read as the declared type
    first (:func:`vibrogyro_ros.core.param_values.typed_value`: ``1`` and ``'5e6'`` for a
    double, ``[0, 0]`` for a double array): at start-up here, range-checked by name, and
    at runtime by a pre-set callback. So ``describe``, ``get`` and ``dump`` show the
    table's type, whatever the user typed, and a node restarts from its own dump. The
    descriptors allow dynamic typing only so that a value of another type reaches the
    validator (:func:`install_validator`), which refuses it by name. An empty array is
    declared unset, then set typed (rclpy would type an empty list as a byte array); a
    read-only parameter cannot be set after its declaration, so no read-only row has an
    empty default (test/nodes/test_ros_tools.py).
    """
    _starting[:] = [node]
    by_name = {s.name: s for s in specs}
    # rclpy holds the files' and command line's values there; declared as they come,
    # ``amplitude: 1`` would make an integer parameter
    overrides = getattr(node, "_parameter_overrides", {})
    for s in specs:
        desc = descriptor(s)
        desc.dynamic_typing = True
        p = ros_parameter(s, overrides[s.name].value if s.name in overrides else None)
        check_ranges({s.name: p.value}, ranges([s]))
        if p.value == []:
            node.declare_parameter(s.name, None, desc, ignore_override=True)
            node.set_parameters([p])
        else:
            node.declare_parameter(s.name, p.value, desc, ignore_override=True)

    def pre_set(params: list[RclpyParameter]) -> list[RclpyParameter]:
        out = []
        for p in params:
            spec = by_name.get(p.name)
            if spec is not None and p.type_ != RclpyParameter.Type.NOT_SET:
                # what does not convert goes on as it came: the validator refuses it by name
                with contextlib.suppress(ValueError):
                    p = ros_parameter(spec, p.value)
            out.append(p)
        return out

    node.add_pre_set_parameters_callback(pre_set)


def spec_value(spec: Parameter, value: Any) -> Any:
    """A parameter's value as plain Python of its table type: arrays as tuples.

    Raises ValueError naming the parameter for a value of another type
    (:func:`vibrogyro_ros.core.param_values.typed_value`); no value is the default.
    """
    return typed_value(spec, value)


def _current_values(node: Node, specs: Sequence[Parameter]) -> dict[str, Any]:
    return {s.name: spec_value(s, node.get_parameter(s.name).value) for s in specs}


def read_values(node: Node, specs: Sequence[Parameter]) -> dict[str, Any]:
    """The current parameter values as plain Python (:func:`spec_value`), range-checked.

    The check matters for arrays: rclpy applies a descriptor's range to scalars only.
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


def _stop_once(signum: int, frame: object) -> None:
    """The first SIGINT stops (KeyboardInterrupt); any later one is ignored."""
    del signum, frame
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    raise KeyboardInterrupt


def main_for(factory: Callable[[], Node], args: Sequence[str] | None = None) -> int:
    """Run one node until SIGINT / shutdown, or until its work is done; return the exit code.

    A node with a ``finished`` future (sim_node with a duration) ends when it completes:
    exit 0. A configuration error at start-up (bad parameter file) is one line on stderr,
    starting with the node's name, and exit 2. Once a stop is under way, further SIGINTs
    are ignored: a second Ctrl-C neither cuts the clean-up short (a recorder finishing its
    file) nor prints a traceback. Called with ``args`` (in a test), it leaves the caller's
    SIGINT handler as it found it.
    """
    tune_allocator()
    # rclpy's handler shuts the context down, then calls this one: the first SIGINT stops
    # the node, the next ones are ignored from that moment, before the clean-up begins
    caller_handler = signal.signal(signal.SIGINT, _stop_once)
    rclpy.init(args=list(args) if args is not None else sys.argv)
    node: Node | None = None
    _starting.clear()
    try:
        node = factory()
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        finished = getattr(node, "finished", None)
        if finished is None:
            executor.spin()
        else:
            executor.spin_until_future_complete(finished)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (RuntimeError, NotInitializedException):
        # SIGINT shut the context down while the node was still being built (rclpy raises
        # RCLError, a RuntimeError, or NotInitializedException, depending on the moment): a
        # stop request during start-up, not a failure.
        if rclpy.ok():
            raise
    except (ValueError, ParameterException) as exc:
        named = node if node is not None else (_starting[0] if _starting else None)
        name = named.get_name() if named is not None else "vibrogyro"
        sys.stderr.write(f"{name}: error: {exc}\n")
        return 2
    finally:
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        if node is not None:
            close = getattr(node, "close", None)
            if close is not None:
                close()
            node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()
        # rclpy.shutdown puts the handler it found back: the process is still stopping, so
        # still ignored; a caller that passed its own args (tests) gets its handler back
        signal.signal(signal.SIGINT, signal.SIG_IGN if args is None else caller_handler)
    return 0
