"""launch_scripts/*.launch.py, checked statically (``launch`` is not installable here).

Every launch file is parsed with :mod:`ast`: the nodes it starts must be the node set of
its mode in :data:`vibrogyro_ros.contract.MODE_NODES` (the description the standalone runner
uses), every executable must be a console script of the package, every parameter (in the
mode's YAML file and in inline dicts) must be declared by the node it goes to, and every
remapped topic must be one the node really uses (read from the node's source).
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
        ):
            topics.add(name)
    return topics


def _launch_nodes(path: Path) -> tuple[list[dict[str, object]], set[str], set[str]]:
    """Node(...) calls with their keywords, the declared and the used launch arguments."""
    tree = ast.parse(path.read_text())
    funcs = [n.name for n in tree.body if isinstance(n, ast.FunctionDef)]
    assert "generate_launch_description" in funcs
    # the parameter file variable: PathJoinSubstitution([FindPackageShare(pkg), "config", f])
    files: dict[str, str] = {}
    for node in ast.walk(tree):
        if isinstance(node, ast.Assign) and isinstance(node.value, ast.Call):
            call = node.value
            if getattr(call.func, "id", "") == "PathJoinSubstitution":
                parts = [e.value for e in call.args[0].elts if isinstance(e, ast.Constant)]
                files[node.targets[0].id] = "/".join(parts)  # type: ignore[attr-defined]
    nodes, declared, used = [], set(), set()
    for node in ast.walk(tree):
        if not isinstance(node, ast.Call):
            continue
        name = getattr(node.func, "id", getattr(node.func, "attr", ""))
        if name == "DeclareLaunchArgument":
            declared.add(node.args[0].value)  # type: ignore[attr-defined]
        elif name == "LaunchConfiguration":
            used.add(node.args[0].value)  # type: ignore[attr-defined]
        elif name == "Node":
            kw: dict[str, object] = {}
            for k in node.keywords:
                if k.arg == "parameters":
                    params: list[object] = []
                    for e in k.value.elts:  # type: ignore[attr-defined]
                        if isinstance(e, ast.Name):
                            params.append(files[e.id])
                        elif isinstance(e, ast.Dict):
                            params.append({ast.literal_eval(key) for key in e.keys})
                    kw["parameters"] = params
                elif k.arg == "remappings":
                    kw["remappings"] = ast.literal_eval(k.value)
                else:
                    kw[k.arg] = ast.literal_eval(k.value)  # type: ignore[arg-type]
            nodes.append(kw)
    return nodes, declared, used


def test_one_launch_file_per_mode() -> None:
    assert sorted(p.name for p in LAUNCH.glob("*.launch.py")) == sorted(
        f"{m}.launch.py" for m in MODES
    )


@pytest.mark.parametrize("mode", MODES)
def test_launch_file_matches_the_runner_and_the_package(mode: str) -> None:
    nodes, declared, used = _launch_nodes(LAUNCH / f"{mode}.launch.py")
    scripts = _console_scripts()
    # the same node set, in the same order, as `vibrogyro run --mode <mode>`
    assert [(n["executable"], n["name"]) for n in nodes] == [
        (s.executable, s.name) for s in MODE_NODES[mode]
    ]
    assert used <= declared
    for n in nodes:
        exe = str(n["executable"])
        assert n["package"] == "vibrogyro"
        assert scripts[exe] == f"vibrogyro_ros.nodes.{exe}:main"
        assert (ROOT / "vibrogyro_ros" / "nodes" / f"{exe}.py").is_file()
        for p in n.get("parameters", []):  # type: ignore[attr-defined]
            if isinstance(p, str):
                assert p == f"config/{params_file_name(mode)}"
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


def test_topic_extraction_sees_the_contract_topics() -> None:
    # guards the remapping check above against a parser that finds nothing
    assert {"mass_state_batch", "mass_state", "imu_truth", "/clock"} <= _topics_of("sim_node")
    assert {"mass_state_batch", "imu", "identification"} <= _topics_of("estimator_node")
    assert "angular_rate_profile" in _topics_of("profile_node")
