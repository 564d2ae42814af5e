"""launch_scripts/*.launch.py, checked statically (``launch`` is not installable here).

``vibrogyro.launch.py`` is parsed with :mod:`ast` and evaluated per ``mode``: the nodes it
starts (its ``condition`` keywords applied) must be the node set of the mode in
:data:`vibrogyro_ros.contract.MODE_NODES` (the description the standalone runner uses), each
reading ``config/<mode>.yaml``; every executable must be a console script of the package,
every parameter (in the mode's YAML file and in inline dicts) must be declared by the node
it goes to, and every remapped topic must be one the node really uses (read from the
node's source). Each ``<mode>.launch.py`` must include ``vibrogyro.launch.py`` with
``mode:=<mode>`` and nothing else.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest
import yaml

from vibrogyro_ros import contract
from vibrogyro_ros.contract import MODE_NODES, MODES, params_file_name
from vibrogyro_ros.nodes.estimator_node import ESTIMATOR_PARAMS
from vibrogyro_ros.nodes.profile_node import PROFILE_PARAMS
from vibrogyro_ros.nodes.sim_node import ALL_PARAMS as SIM_PARAMS

ROOT = Path(__file__).resolve().parents[1]
LAUNCH = ROOT / "launch_scripts"
MAIN = LAUNCH / "vibrogyro.launch.py"
CONFIG = ROOT / "vibrogyro_ros" / "config"
DECLARED = {
    "sim_node": {p.name for p in SIM_PARAMS},
    "estimator_node": {p.name for p in ESTIMATOR_PARAMS},
    "profile_node": {p.name for p in PROFILE_PARAMS},
}


def _console_scripts() -> dict[str, str]:
    tree = ast.parse((ROOT / "setup.py").read_text())
    for node in ast.walk(tree):
        if isinstance(node, ast.Dict):
            for k, v in zip(node.keys, node.values, strict=True):
                if isinstance(k, ast.Constant) and k.value == "console_scripts":
                    items = ast.literal_eval(v)
                    return dict((s.split("=")[0].strip(), s.split("=")[1].strip()) for s in items)
    raise AssertionError("no console_scripts in setup.py")


def _topic_name(arg: ast.expr) -> str | None:
    """A topic argument: a string literal or a contract topic's name (``ct.IMU.name``)."""
    if isinstance(arg, ast.Constant):
        return str(arg.value)
    if (
        isinstance(arg, ast.Attribute)
        and arg.attr == "name"
        and isinstance(arg.value, ast.Attribute)
        and isinstance(getattr(contract, arg.value.attr, None), contract.Topic)
    ):
        return str(getattr(contract, arg.value.attr).name)
    return None


def _topics_of(executable: str) -> set[str]:
    """Topic names a node module publishes or subscribes (literals or contract topics)."""
    src = ROOT / "vibrogyro_ros" / "nodes" / f"{executable}.py"
    topics = set()
    for node in ast.walk(ast.parse(src.read_text())):
        if (
            isinstance(node, ast.Call)
            and isinstance(node.func, ast.Attribute)
            and node.func.attr in ("create_publisher", "create_subscription")
            and len(node.args) >= 2
            and (name := _topic_name(node.args[1])) is not None
        ) or (
            # nodes.common.publisher(node, Type, topic, qos): every node's publishers
            isinstance(node, ast.Call)
            and isinstance(node.func, ast.Name)
            and node.func.id == "publisher"
            and len(node.args) >= 3
            and (name := _topic_name(node.args[2])) is not None
        ):
            topics.add(name)
    return topics


def _call_name(node: ast.Call) -> str:
    return str(getattr(node.func, "id", getattr(node.func, "attr", "")))


def _calls(tree: ast.AST, name: str) -> list[ast.Call]:
    return [n for n in ast.walk(tree) if isinstance(n, ast.Call) and _call_name(n) == name]


def _keywords(call: ast.Call) -> dict[str, ast.expr]:
    return {str(k.arg): k.value for k in call.keywords}


def _is_launch_configuration(e: ast.expr, name: str) -> bool:
    return (
        isinstance(e, ast.Call)
        and _call_name(e) == "LaunchConfiguration"
        and [ast.literal_eval(a) for a in e.args] == [name]
    )


class _MainLaunch:
    """vibrogyro.launch.py as the AST gives it."""

    def __init__(self, path: Path) -> None:
        tree = ast.parse(path.read_text())
        funcs = [n for n in tree.body if isinstance(n, ast.FunctionDef)]
        assert [f.name for f in funcs] == ["generate_launch_description"]
        # local names bound to a substitution: the mode, the parameter file
        self.names: dict[str, ast.expr] = {}
        for node in ast.walk(funcs[0]):
            if isinstance(node, ast.Assign) and isinstance(node.targets[0], ast.Name):
                self.names[node.targets[0].id] = node.value
        self.arguments: dict[str, dict[str, object]] = {}
        for call in _calls(tree, "DeclareLaunchArgument"):
            kw = {k: ast.literal_eval(v) for k, v in _keywords(call).items()}
            self.arguments[ast.literal_eval(call.args[0])] = kw
        self.used = {
            ast.literal_eval(c.args[0]) for c in _calls(tree, "LaunchConfiguration") if c.args
        }
        self.nodes = _calls(tree, "Node")

    def _resolve(self, e: ast.expr) -> ast.expr:
        while isinstance(e, ast.Name):
            e = self.names[e.id]
        return e

    def _is_mode(self, e: ast.expr) -> bool:
        return _is_launch_configuration(self._resolve(e), "mode")

    def params_file(self, e: ast.expr, mode: str) -> str:
        """The path a parameter entry stands for in ``mode``, relative to the package share."""
        call = self._resolve(e)
        assert isinstance(call, ast.Call) and _call_name(call) == "PathJoinSubstitution"
        parts = call.args[0]
        assert isinstance(parts, ast.List)
        first, *rest = parts.elts
        assert isinstance(first, ast.Call) and _call_name(first) == "FindPackageShare"
        assert [ast.literal_eval(a) for a in first.args] == ["vibrogyro"]
        out = []
        for part in rest:
            pieces = part.elts if isinstance(part, ast.List) else [part]
            text = ""
            for piece in pieces:
                text += mode if self._is_mode(piece) else str(ast.literal_eval(piece))
            out.append(text)
        return "/".join(out)

    def starts(self, node: ast.Call, mode: str) -> bool:
        """Whether the node's ``condition`` holds in ``mode``."""
        cond = _keywords(node).get("condition")
        if cond is None:
            return True
        assert isinstance(cond, ast.Call) and _call_name(cond) in ("IfCondition", "UnlessCondition")
        (test,) = cond.args
        assert isinstance(test, ast.Call) and _call_name(test) in (
            "EqualsSubstitution",
            "NotEqualsSubstitution",
        )
        left, right = test.args
        assert self._is_mode(left), "a condition on the mode only"
        equal = mode == ast.literal_eval(right)
        holds = equal if _call_name(test) == "EqualsSubstitution" else not equal
        return holds if _call_name(cond) == "IfCondition" else not holds

    def nodes_of(self, mode: str) -> list[dict[str, object]]:
        """The started nodes' keywords in ``mode``: parameters as file paths or dict keys."""
        out = []
        for node in self.nodes:
            if not self.starts(node, mode):
                continue
            kw: dict[str, object] = {}
            for k, v in _keywords(node).items():
                if k == "parameters":
                    assert isinstance(v, ast.List)
                    kw[k] = [
                        {ast.literal_eval(key) for key in e.keys if key is not None}
                        if isinstance(e, ast.Dict)
                        else self.params_file(e, mode)
                        for e in v.elts
                    ]
                elif k != "condition":
                    kw[k] = ast.literal_eval(v)
            out.append(kw)
        return out


def test_one_launch_file_and_one_include_per_mode() -> None:
    assert sorted(p.name for p in LAUNCH.glob("*.launch.py")) == sorted(
        [MAIN.name, *(f"{m}.launch.py" for m in MODES)]
    )


def test_the_launch_arguments() -> None:
    main = _MainLaunch(MAIN)
    assert main.arguments == {
        "mode": {"default_value": "rate", "choices": list(MODES)},
        "duration": {"default_value": "0.0"},
        "max_real_time_factor": {"default_value": "1.0"},
    }
    assert main.used == set(main.arguments)


@pytest.mark.parametrize("mode", MODES)
def test_launch_file_matches_the_runner_and_the_package(mode: str) -> None:
    main = _MainLaunch(MAIN)
    nodes = main.nodes_of(mode)
    scripts = _console_scripts()
    # the same node set, in the same order, as `vibrogyro run --mode <mode>`
    assert [(n["executable"], n["name"]) for n in nodes] == [
        (s.executable, s.name) for s in MODE_NODES[mode]
    ]
    for n in nodes:
        exe = str(n["executable"])
        assert n["package"] == "vibrogyro"
        assert scripts[exe] == f"vibrogyro_ros.nodes.{exe}:main"
        assert (ROOT / "vibrogyro_ros" / "nodes" / f"{exe}.py").is_file()
        files = [p for p in n["parameters"] if isinstance(p, str)]  # type: ignore[attr-defined]
        assert files == [f"config/{params_file_name(mode)}"]
        for p in n.get("parameters", []):  # type: ignore[attr-defined]
            if isinstance(p, str):
                data = yaml.safe_load((CONFIG / params_file_name(mode)).read_text())
                keys = set()
                for block in data.values():
                    keys |= set(block["ros__parameters"])
                # every key of the shared file is declared by some node of the mode
                mode_declared = set().union(*(DECLARED[s.executable] for s in MODE_NODES[mode]))
                assert keys <= mode_declared, keys - mode_declared
            else:
                assert p <= DECLARED[exe], p - DECLARED[exe]
        for src, _dst in n.get("remappings", []):  # type: ignore[attr-defined]
            assert src in _topics_of(exe)


def test_every_node_of_the_launch_file_starts_in_some_mode() -> None:
    main = _MainLaunch(MAIN)
    started = {str(n["name"]) for m in MODES for n in main.nodes_of(m)}
    assert len(main.nodes) == len(started)


@pytest.mark.parametrize("mode", MODES)
def test_the_mode_launch_file_includes_the_launch_file_with_its_mode(mode: str) -> None:
    tree = ast.parse((LAUNCH / f"{mode}.launch.py").read_text())
    funcs = [n.name for n in tree.body if isinstance(n, ast.FunctionDef)]
    assert funcs == ["generate_launch_description"]
    assert not _calls(tree, "Node") and not _calls(tree, "DeclareLaunchArgument")
    (include,) = _calls(tree, "IncludeLaunchDescription")
    (source,) = include.args
    assert isinstance(source, ast.Call) and _call_name(source) == "PythonLaunchDescriptionSource"
    (path,) = source.args
    assert isinstance(path, ast.Call) and _call_name(path) == "PathJoinSubstitution"
    assert isinstance(path.args[0], ast.List)
    here, *rest = path.args[0].elts
    assert isinstance(here, ast.Call) and _call_name(here) == "ThisLaunchFileDir"
    assert [ast.literal_eval(e) for e in rest] == [MAIN.name]
    # launch_arguments={"mode": "<mode>"}.items()
    args = _keywords(include)["launch_arguments"]
    assert isinstance(args, ast.Call) and isinstance(args.func, ast.Attribute)
    assert args.func.attr == "items"
    assert ast.literal_eval(args.func.value) == {"mode": mode}


def test_topic_extraction_sees_the_contract_topics() -> None:
    # guards the remapping check above against a parser that finds nothing
    assert {"mass_state_batch", "mass_state", "imu_truth", "/clock"} <= _topics_of("sim_node")
    assert {"mass_state_batch", "imu", "identification"} <= _topics_of("estimator_node")
    assert "angular_rate_profile" in _topics_of("profile_node")
