"""A launch-like supervisor: runs ``launch_scripts/vibrogyro.launch.py`` as ``ros2 launch`` would.

``launch`` and ``launch_ros`` cannot be installed here. The launch file is evaluated with
stand-ins of the classes it uses (:func:`describe`), which keep their arguments; the
supervisor (:class:`Launch`) then does what launch 3.7 / launch_ros 0.28 do with such a
description: it resolves the launch arguments and substitutions, skips nodes whose
condition fails, starts each node as a process (``--ros-args -r __node:=NAME
--params-file ...``, an inline parameter dict as a temporary ``/**`` file, its values
typed as YAML like launch_ros does), and runs the registered ``OnProcessExit`` handlers:
a ``Shutdown`` sends SIGINT to every process still running, then SIGTERM after
``sigterm_timeout`` (5 s), then SIGKILL.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
import types
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

ROOT = Path(__file__).resolve().parents[2]
LAUNCH_FILE = ROOT / "launch_scripts" / "vibrogyro.launch.py"
#: What FindPackageShare("vibrogyro") is in this tree: the installed share holds config/.
SHARE = ROOT / "vibrogyro_ros"
SIGTERM_TIMEOUT_S = 5.0


class _Recorded:
    """A stand-in that keeps its arguments."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        self.args = args
        self.kwargs = kwargs


_NAMES = {
    "launch": ["LaunchDescription"],
    "launch.actions": [
        "DeclareLaunchArgument",
        "IncludeLaunchDescription",
        "RegisterEventHandler",
        "Shutdown",
    ],
    "launch.conditions": ["IfCondition", "UnlessCondition"],
    "launch.event_handlers": ["OnProcessExit"],
    "launch.launch_description_sources": ["PythonLaunchDescriptionSource"],
    "launch.substitutions": [
        "EqualsSubstitution",
        "NotEqualsSubstitution",
        "LaunchConfiguration",
        "PathJoinSubstitution",
        "ThisLaunchFileDir",
    ],
    "launch_ros.actions": ["Node"],
    "launch_ros.substitutions": ["FindPackageShare"],
}


def describe(path: Path = LAUNCH_FILE) -> _Recorded:
    """The launch file's ``generate_launch_description()``, built from stand-ins."""
    saved = {name: sys.modules.get(name) for name in _NAMES}
    try:
        for mod, names in _NAMES.items():
            m = types.ModuleType(mod)
            for n in names:
                setattr(m, n, type(n, (_Recorded,), {}))
            sys.modules[mod] = m
        code = compile(path.read_text(), str(path), "exec")
        scope: dict[str, Any] = {"__file__": str(path), "__name__": "launch_file"}
        exec(code, scope)  # the project's own launch file
        return scope["generate_launch_description"]()
    finally:
        for name, mod in saved.items():
            if mod is None:
                sys.modules.pop(name, None)
            else:
                sys.modules[name] = mod


def _kind(obj: object) -> str:
    return type(obj).__name__


@dataclass
class Launch:
    """``ros2 launch vibrogyro vibrogyro.launch.py name:=value ...``, supervised."""

    arguments: dict[str, str]
    env: dict[str, str]
    workdir: Path
    procs: dict[str, subprocess.Popen[bytes]] = field(default_factory=dict)
    exit_times: dict[str, float] = field(default_factory=dict)
    shutdown_reason: str | None = None
    _handlers: list[tuple[object, list[object]]] = field(default_factory=list)
    _actions: dict[int, str] = field(default_factory=dict)

    def _text(self, sub: Any) -> str:
        """A substitution's value (launch's ``perform_substitutions``)."""
        if isinstance(sub, str):
            return sub
        if isinstance(sub, list):
            return "".join(self._text(s) for s in sub)
        kind = _kind(sub)
        if kind == "LaunchConfiguration":
            return self.arguments[sub.args[0]]
        if kind == "FindPackageShare":
            assert sub.args == ("vibrogyro",)
            return str(SHARE)
        if kind == "PathJoinSubstitution":
            return os.path.join(*(self._text(p) for p in sub.args[0]))
        if kind in ("EqualsSubstitution", "NotEqualsSubstitution"):
            same = self._text(sub.args[0]) == self._text(sub.args[1])
            return str(same if kind == "EqualsSubstitution" else not same).lower()
        raise AssertionError(f"no stand-in for {kind}")

    def _holds(self, condition: Any) -> bool:
        if condition is None:
            return True
        value = self._text(condition.args[0]) == "true"
        return value if _kind(condition) == "IfCondition" else not value

    def _argv(self, node: Any, name: str) -> list[str]:
        argv = ["--ros-args", "-r", f"__node:={name}"]
        for i, p in enumerate(node.kwargs.get("parameters", [])):
            if isinstance(p, dict):
                # launch_ros: each value's text typed as YAML, written to a temporary file
                values = {
                    k: v if isinstance(v, int | float | bool) else yaml.safe_load(self._text(v))
                    for k, v in p.items()
                }
                f = self.workdir / f"{name}.{i}.yaml"
                f.write_text(yaml.safe_dump({"/**": {"ros__parameters": values}}))
                argv += ["--params-file", str(f)]
            else:
                argv += ["--params-file", self._text(p)]
        return argv

    def start(self) -> None:
        """Run the description: declare the arguments, start the nodes, register handlers."""
        desc = describe()
        for action in desc.args[0]:
            kind = _kind(action)
            if kind == "DeclareLaunchArgument":
                name = action.args[0]
                self.arguments.setdefault(name, action.kwargs["default_value"])
                choices = action.kwargs.get("choices")
                assert choices is None or self.arguments[name] in choices
            elif kind == "Node":
                if not self._holds(action.kwargs.get("condition")):
                    continue
                name = action.kwargs["name"]
                module = f"vibrogyro_ros.nodes.{action.kwargs['executable']}"
                self._actions[id(action)] = name
                self.procs[name] = subprocess.Popen(
                    [sys.executable, "-m", module, *self._argv(action, name)],
                    env=self.env,
                    stdout=(self.workdir / f"{name}.log").open("wb"),
                    stderr=subprocess.STDOUT,
                    stdin=subprocess.DEVNULL,
                )
            elif kind == "RegisterEventHandler":
                (handler,) = action.args
                assert _kind(handler) == "OnProcessExit"
                self._handlers.append((handler.kwargs["target_action"], handler.kwargs["on_exit"]))
            else:
                raise AssertionError(f"the supervisor does not run {kind}")

    def poll(self) -> None:
        """Notice exits; run the OnProcessExit handlers of the processes that ended."""
        for name, p in self.procs.items():
            if p.poll() is not None and name not in self.exit_times:
                self.exit_times[name] = time.monotonic()
                for target, actions in self._handlers:
                    if self._actions.get(id(target)) == name:
                        for a in actions:
                            assert _kind(a) == "Shutdown"
                            self.shutdown(a.kwargs.get("reason", ""))

    def running(self) -> bool:
        return any(p.poll() is None for p in self.procs.values())

    def shutdown(self, reason: str = "") -> None:
        """Do what launch's Shutdown does: SIGINT to all, then SIGTERM, then SIGKILL."""
        if self.shutdown_reason is not None:
            return
        self.shutdown_reason = reason
        for p in self.procs.values():
            if p.poll() is None:
                p.send_signal(signal.SIGINT)
        deadline = time.monotonic() + SIGTERM_TIMEOUT_S
        while self.running() and time.monotonic() < deadline:
            time.sleep(0.05)
        for p in self.procs.values():
            if p.poll() is None:
                p.terminate()
                try:
                    p.wait(timeout=SIGTERM_TIMEOUT_S)
                except subprocess.TimeoutExpired:
                    p.kill()
                    p.wait()

    def codes(self) -> dict[str, int | None]:
        return {name: p.poll() for name, p in self.procs.items()}

    def log(self, name: str) -> str:
        return (self.workdir / f"{name}.log").read_text(errors="replace")
