"""The nodes as the ROS 2 command-line tools see them: ``ros2 param dump/get/set``, Ctrl-C.

ros2cli cannot be installed here, so its verbs are mirrored with rclpy as ros2param 0.36
does them: ``dump`` lists the node's parameters, gets them in sorted order through the
parameter services, nests dotted names and writes ``yaml.dump(..., default_flow_style=False)``
under the node's full name; ``set`` types the user's text with rclpy's
``get_parameter_value`` (YAML: ``1`` an integer, ``5e6`` a string, ``[]`` a bool array) and
calls ``set_parameters``. Real rclpy nodes, each with its own Context; the start-up error
line and Ctrl-C are checked on node processes.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import rclpy
import yaml
from diagnostic_msgs.msg import DiagnosticArray
from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.msg import ParameterType
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import (
    PARAMETER_SEPARATOR_STRING,
    get_parameter_value,
    parameter_value_to_python,
)
from rclpy.parameter import Parameter as RclpyParameter
from rclpy.parameter_client import AsyncParameterClient
from test_node_inputs import _spin_until

from vibrogyro_ros import contract as ct
from vibrogyro_ros.core.parameters import TABLE, node_parameters
from vibrogyro_ros.nodes.common import qos_profile
from vibrogyro_ros.nodes.estimator_node import EstimatorNode
from vibrogyro_ros.nodes.profile_node import ProfileNode
from vibrogyro_ros.nodes.recorder_node import RecorderNode
from vibrogyro_ros.nodes.sim_node import SimNode

ROOT = Path(__file__).resolve().parents[2]
CONFIG = ROOT / "vibrogyro_ros" / "config"

pytestmark = pytest.mark.timeout(120)

#: The ROS type each table type is declared with (the table's own words, docs/parameters.md).
TYPES = {
    "bool": ParameterType.PARAMETER_BOOL,
    "integer": ParameterType.PARAMETER_INTEGER,
    "double": ParameterType.PARAMETER_DOUBLE,
    "string": ParameterType.PARAMETER_STRING,
    "double[]": ParameterType.PARAMETER_DOUBLE_ARRAY,
    "string[]": ParameterType.PARAMETER_STRING_ARRAY,
}


@pytest.fixture
def contexts() -> Iterator[Callable[..., Context]]:
    made: list[Context] = []

    def make(*args: str) -> Context:
        c = Context()
        rclpy.init(context=c, args=list(args))
        made.append(c)
        return c

    yield make
    for c in made:
        c.try_shutdown()


class Ros2Param:
    """``ros2 param`` against one node, as ros2param's verbs call the parameter services."""

    def __init__(self, ctx: Context, node: Node) -> None:
        self.node = node
        self.client_node = Node("ros2param_mirror", context=ctx)
        self.ex = SingleThreadedExecutor(context=ctx)
        self.ex.add_node(node)
        self.ex.add_node(self.client_node)
        self.name = node.get_fully_qualified_name()
        self.client = AsyncParameterClient(self.client_node, self.name)
        assert self.client.wait_for_services(timeout_sec=30.0)

    def _call(self, future: Any) -> Any:
        _spin_until(self.ex, future.done)
        return future.result()

    def values(self) -> dict[str, Any]:
        """``{name: ParameterValue}`` of every parameter, names sorted (as dump lists them)."""
        names = sorted(self._call(self.client.list_parameters()).result.names)
        got = self._call(self.client.get_parameters(names)).values
        return dict(zip(names, got, strict=True))

    def dump(self) -> str:
        """``ros2 param dump <node>``: its stdout."""
        params: dict[str, Any] = {}
        for name, value in self.values().items():
            _insert(params, name, parameter_value_to_python(value))
        return yaml.dump({self.name: {"ros__parameters": params}}, default_flow_style=False)

    def set(self, name: str, text: str) -> Any:
        """``ros2 param set <node> <name> <text>``: the SetParametersResult."""
        msg = ParameterMsg(name=name, value=get_parameter_value(string_value=text))
        (result,) = self._call(self.client.set_parameters([msg])).results
        return result

    def close(self) -> None:
        self.ex.shutdown()
        self.client_node.destroy_node()


def _insert(d: dict[str, Any], key: str, value: Any) -> None:
    # ros2param's DumpVerb.insert_dict: dotted names become nested mappings
    head, sep, rest = key.partition(PARAMETER_SEPARATOR_STRING)
    if sep:
        _insert(d.setdefault(head, {}), rest, value)
    else:
        d[key] = value


def _typed(values: dict[str, Any]) -> dict[str, tuple[int, Any]]:
    return {k: (v.type, parameter_value_to_python(v)) for k, v in values.items()}


NODES: dict[str, Callable[..., Node]] = {
    "sim_node": SimNode,
    "estimator_node": EstimatorNode,
    "profile_node": ProfileNode,
    "recorder_node": RecorderNode,
}


def _make(executable: str, ctx: Context, tmp_path: Path, **kw: Any) -> Node:
    if executable == "recorder_node":
        over = [RclpyParameter("output", value=str(tmp_path / "dump.mcap"))]
        return RecorderNode(context=ctx, parameter_overrides=over, **kw)
    return NODES[executable](context=ctx, **kw)


def _close(node: Node) -> None:
    close = getattr(node, "close", None)
    if close is not None:
        close()
    node.destroy_node()


@pytest.mark.parametrize("executable", list(NODES))
def test_a_node_restarts_from_its_own_param_dump(
    executable: str, contexts: Callable[..., Context], tmp_path: Path
) -> None:
    # `ros2 param dump /profile_node > d.yaml` wrote `step_values: null` (empty arrays were
    # declared unset) and `--params-file d.yaml` then failed: exit 2.
    ctx = contexts()
    node = _make(executable, ctx, tmp_path)
    tool = Ros2Param(ctx, node)
    try:
        before = tool.values()
        dumped = tool.dump()
    finally:
        tool.close()
        _close(node)
    # every parameter of the table has its table type, a value, and is in the dump
    for spec in node_parameters(executable):
        assert before[spec.name].type == TYPES[spec.type_name], spec.name
    assert "null" not in dumped
    f = tmp_path / "d.yaml"
    f.write_text(dumped)
    again_ctx = contexts("--ros-args", "--params-file", str(f))
    again = _make(executable, again_ctx, tmp_path)
    tool = Ros2Param(again_ctx, again)
    try:
        assert _typed(tool.values()) == _typed(before)
        assert tool.dump() == dumped
    finally:
        tool.close()
        _close(again)


def test_what_users_type_keeps_the_declared_type(contexts: Callable[..., Context]) -> None:
    # `ros2 param set /profile_node amplitude 1` made the double an integer (describe said
    # integer with a float range, dump wrote `amplitude: 1`); `5e6` was refused as a string.
    ctx = contexts()
    node = ProfileNode(context=ctx)
    tool = Ros2Param(ctx, node)
    try:
        assert tool.set("amplitude", "1").successful
        assert tool.values()["amplitude"].type == ParameterType.PARAMETER_DOUBLE
        assert "amplitude: 1.0\n" in tool.dump()
        assert node._cfg.profile.omega_z(np.array([0.25])).tolist() == [1.0]
        assert tool.set("amplitude", "5e6").successful
        v = tool.values()["amplitude"]
        assert (v.type, v.double_value) == (ParameterType.PARAMETER_DOUBLE, 5e6)
        (desc,) = node.describe_parameters(["amplitude"])
        assert desc.type == ParameterType.PARAMETER_DOUBLE
        # out of range, or not a number: refused, by name; the value stays
        r = tool.set("amplitude", "5e7")
        assert not r.successful and "amplitude" in r.reason
        r = tool.set("amplitude", "fast")
        assert not r.successful and r.reason == "amplitude: must be a number, got 'fast'"
        assert tool.values()["amplitude"].double_value == 5e6
        # arrays: `[1, 2]` is an integer array, `[]` a bool array, to ros2param
        assert tool.set("step_times", "[1, 2]").successful
        v = tool.values()["step_times"]
        assert (v.type, list(v.double_array_value)) == (
            ParameterType.PARAMETER_DOUBLE_ARRAY,
            [1.0, 2.0],
        )
        assert tool.set("step_times", "[]").successful
        v = tool.values()["step_times"]
        assert (v.type, list(v.double_array_value)) == (ParameterType.PARAMETER_DOUBLE_ARRAY, [])
        # integers stay integers; a whole double is taken for one
        assert tool.set("wait_for_subscribers", "2.0").successful
        assert tool.values()["wait_for_subscribers"].type == ParameterType.PARAMETER_INTEGER
    finally:
        tool.close()
        node.destroy_node()


def test_parameter_files_as_ros_types_them_keep_the_declared_types(
    contexts: Callable[..., Context], tmp_path: Path
) -> None:
    # rcl reads `amplitude: 1` as an integer and `step_values: []` as no value
    f = tmp_path / "p.yaml"
    f.write_text("profile_node:\n  ros__parameters:\n    amplitude: 1\n    step_values: []\n")
    ctx = contexts("--ros-args", "--params-file", str(f), "-p", "frequency:=2")
    node = ProfileNode(context=ctx)
    try:
        for name, value in (("amplitude", 1.0), ("frequency", 2.0), ("step_values", [])):
            p = node.get_parameter(name)
            assert p.type_ in (RclpyParameter.Type.DOUBLE, RclpyParameter.Type.DOUBLE_ARRAY)
            assert (list(p.value) if name == "step_values" else p.value) == value
    finally:
        node.destroy_node()


def test_no_read_only_parameter_has_an_empty_default() -> None:
    # an empty array is declared unset, then set typed: impossible for a read-only one
    assert not [p.name for p in TABLE if p.read_only and p.default == ()]


def _node_process(module: str, *ros_args: str, **kw: Any) -> subprocess.Popen[str]:
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    return subprocess.Popen(
        [sys.executable, "-m", module, "--ros-args", *ros_args],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        **kw,
    )


@pytest.mark.parametrize(
    ("ros_args", "prefix"),
    [
        (("-p", "phase:=1000"), "profile_node: error: phase: must be in [-100, 100], got 1000"),
        (
            ("-r", "__node:=gyro_profile", "-p", "frequency:=fast"),
            "gyro_profile: error: frequency: must be a number, got 'fast'",
        ),
    ],
)
def test_a_start_up_error_line_starts_with_the_node_name(
    ros_args: tuple[str, ...], prefix: str
) -> None:
    p = _node_process("vibrogyro_ros.nodes.profile_node", *ros_args)
    _, err = p.communicate(timeout=60)
    assert p.returncode == 2, err
    assert err.startswith(prefix), err
    assert len(err.strip().splitlines()) == 1, err


SLOW_CLOSE = textwrap.dedent(
    """
    import sys, time
    from rclpy.node import Node
    from vibrogyro_ros.nodes.common import main_for

    class Slow(Node):
        # a node whose clean-up takes a while (a recorder finishing its file)
        def __init__(self):
            super().__init__("slow_close")
            self.create_timer(0.05, lambda: print("up", flush=True))

        def close(self):
            print("closing", flush=True)
            time.sleep(1.5)
            print("closed", flush=True)

    sys.exit(main_for(Slow))
    """
)


def _wait_line(p: subprocess.Popen[str], line: str) -> None:
    assert p.stdout is not None
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        got = p.stdout.readline()
        assert got, "the process ended"
        if got.strip() == line:
            return
    raise AssertionError(f"no {line!r}")


def test_ctrl_c_twice_during_clean_up_exits_cleanly() -> None:
    # Ctrl-C twice printed a KeyboardInterrupt traceback from the clean-up, exit 254
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    p = subprocess.Popen(
        [sys.executable, "-c", SLOW_CLOSE],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    _wait_line(p, "up")
    p.send_signal(signal.SIGINT)
    _wait_line(p, "closing")
    p.send_signal(signal.SIGINT)
    out, err = p.communicate(timeout=60)
    assert "closed" in out  # the clean-up ran to its end
    assert "Traceback" not in err and "KeyboardInterrupt" not in err, err
    assert p.returncode == 0, err


@pytest.mark.parametrize("module", ["estimator_node", "sim_node", "profile_node"])
def test_ctrl_c_twice_stops_a_node_with_exit_0(module: str) -> None:
    p = _node_process(f"vibrogyro_ros.nodes.{module}", "--log-level", "info")
    # up: its start-up line (sim_node says what it waits for) or its parameters on the graph
    ctx = Context()
    rclpy.init(context=ctx, args=[])
    try:
        probe = Node("probe", context=ctx)
        deadline = time.monotonic() + 60
        while module not in probe.get_node_names():
            assert time.monotonic() < deadline and p.poll() is None
            time.sleep(0.05)
        probe.destroy_node()
    finally:
        ctx.try_shutdown()
    p.send_signal(signal.SIGINT)
    time.sleep(0.002)
    p.send_signal(signal.SIGINT)
    _, err = p.communicate(timeout=60)
    assert "Traceback" not in err, err
    assert p.returncode == 0, err


def test_a_late_reader_of_the_identification_sees_the_solution(
    contexts: Callable[..., Context],
) -> None:
    # `ros2 topic echo --once /identification` after the run showed the first test: the
    # topic keeps the last ten messages, oldest first. The solution has its own latched
    # topic, which keeps the latest only.
    params = yaml.safe_load((CONFIG / "identify.yaml").read_text())["/**"]["ros__parameters"]
    over = [
        RclpyParameter(k, value=v)
        for k, v in {**params, "identify_periods": 5.0, "rate_source": "parameter"}.items()
    ]
    est_over = [p for p in over if p.name in {s.name for s in node_parameters("estimator_node")}]
    ctx = contexts()
    est = EstimatorNode(context=ctx, parameter_overrides=est_over)
    sim = SimNode(
        context=ctx, parameter_overrides=[*over, RclpyParameter("wait_for_subscribers", value=1)]
    )
    ex = SingleThreadedExecutor(context=ctx)
    for n in (est, sim):
        ex.add_node(n)
    try:
        _spin_until(ex, sim.finished.done, timeout=60)
        late = Node("late_reader", context=ctx)
        ex.add_node(late)
        first: dict[str, list[str]] = {}

        def on(topic: str) -> Callable[[DiagnosticArray], None]:
            return lambda m: first.setdefault(topic, [s.name for s in m.status])

        for t in (ct.IDENTIFICATION_SOLUTION, ct.IDENTIFICATION):
            # as `ros2 topic echo` matches a latched publisher: transient local
            late.create_subscription(DiagnosticArray, t.name, on(t.name), qos_profile(ct.LATCHED))
        _spin_until(ex, lambda: len(first) == 2)
        assert first[ct.IDENTIFICATION_SOLUTION.name] == ["identification/solution"]
        # (the full record stays on identification, tests first)
        assert "identification/solution" not in first[ct.IDENTIFICATION.name]
    finally:
        ex.shutdown()
        for n in (sim, est):
            n.destroy_node()
