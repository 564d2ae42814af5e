"""What a run starts and with which parameters: :class:`RunOptions`, parameter-file merging.

The parameters a node gets are merged as ROS 2 applies them: ``config/<mode>.yaml``, the
user's file, then the runner's own per-node values as a last node-specific file
(:meth:`RunOptions.node_overrides`). :func:`declared_parameters` is the table of what each
node executable declares, against which a user file's names are checked.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np

from vibrogyro_ros.contract import (
    LIVE_BRIDGE,
    MODE_NODES,
    RECORDER_NODE,
    NodeSpec,
    params_file_name,
)
from vibrogyro_ros.core.config import sim_config_from_parameters
from vibrogyro_ros.core.files import MAX_PARAMS_BYTES, check_input, check_output
from vibrogyro_ros.core.parameters import node_parameters, value_range
from vibrogyro_ros.mcap_io.runconfig import (
    applying_sections,
    load_params_file,
    unapplied_parameters,
)

#: The package's parameter files and Fast DDS profile.
CONFIG_DIR = Path(__file__).resolve().parents[1] / "config"
#: How a recording names the package's own files: ``package://vibrogyro/config/...``.
CONFIG_URL = "package://vibrogyro/config"
#: Parameters rclpy declares on every node itself.
RCLPY_PARAMETERS = ("use_sim_time", "start_type_description_service")


def _file_name(path: Path) -> str:
    try:
        return f"{CONFIG_URL}/{path.resolve().relative_to(CONFIG_DIR).as_posix()}"
    except ValueError:
        return str(path)


def merged_parameters(files: list[Path], node: str) -> dict[str, Any]:
    """Parameters a node gets from ROS 2 parameter files (``/**`` then its name; later wins)."""
    # each file's structure checked as rcl would
    return _merged([load_params_file(f) for f in files], node)


def _merged(documents: Sequence[dict[str, Any]], node: str) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for data in documents:
        for key in applying_sections(data, node):  # the sections rcl applies to the node
            out.update(data[key].get("ros__parameters", {}))
    return out


def declared_parameters() -> dict[str, frozenset[str]]:
    """The parameters each node executable declares, by executable name."""
    from vibrogyro_ros.nodes import estimator_node, profile_node, recorder_node, sim_node

    specs = {
        # (its rows, not its module: that imports the WebSocket server)
        "live_bridge": node_parameters("live_bridge"),
        "estimator_node": estimator_node.ESTIMATOR_PARAMS,
        "profile_node": profile_node.PROFILE_PARAMS,
        "recorder_node": recorder_node.RECORDER_PARAMS,
        "sim_node": sim_node.ALL_PARAMS,
    }
    return {k: frozenset((*RCLPY_PARAMETERS, *(s.name for s in v))) for k, v in specs.items()}


@dataclass(frozen=True, kw_only=True)
class RunOptions:
    """What to run.

    Parameters
    ----------
    mode
        One of :data:`vibrogyro_ros.contract.MODES`.
    duration
        Simulated seconds (overrides the parameter files); None keeps them.
    params_file
        Extra ROS 2 parameter file applied after ``config/<mode>.yaml``.
    out
        MCAP path: also run recorder_node.
    overrides
        ``{node name: {parameter: value}}`` applied last (a node-specific parameter file).
    without
        Node names of the mode not to start (e.g. the profile for a constant-rate bench).
    timeout
        Wall-clock limit of the whole run (s).
    live_port
        Serve the run on a Foxglove WebSocket at 127.0.0.1:``live_port`` (live_bridge); the
        simulation is then paced to wall-clock time (``max_real_time_factor`` 1) unless the
        parameter files pace it otherwise, so that a viewer watches it as it happens.
    """

    mode: str = "rate"
    duration: float | None = None
    params_file: str | None = None
    out: str | None = None
    overrides: dict[str, dict[str, Any]] = field(default_factory=dict)
    without: tuple[str, ...] = ()
    timeout: float = 600.0
    live_port: int | None = None

    def __post_init__(self) -> None:
        params_file_name(self.mode)
        if self.duration is not None and not (math.isfinite(self.duration) and self.duration > 0):
            raise ValueError(f"duration: must be > 0 s, got {self.duration!r}")
        if self.params_file is not None:
            check_input(self.params_file, what="params_file", cap=MAX_PARAMS_BYTES)
        if self.out is not None:
            # refused here, before any node starts (the recorder opens it much later)
            check_output(self.out, what="out")
        if self.live_port is not None:
            lo, hi = value_range(LIVE_BRIDGE.name, "port")
            if not lo <= self.live_port <= hi:
                raise ValueError(f"live_port: must be in {lo:g}..{hi:g}, got {self.live_port!r}")

    def files(self) -> list[Path]:
        """Parameter files in the order they apply."""
        out = [CONFIG_DIR / params_file_name(self.mode)]
        if self.params_file:
            out.append(Path(self.params_file))
        return out

    def file_names(self) -> list[str]:
        """:meth:`files` as a recording names them, with no path of the writing machine.

        The package's own files by package URL (``package://vibrogyro/config/rate.yaml``),
        the user's as given.
        """
        return [_file_name(f) for f in self.files()]

    @cached_property
    def _documents(self) -> tuple[dict[str, Any], ...]:
        # the files parsed once: every node's parameters (and omega_z0's default) read them
        return tuple(load_params_file(f) for f in self.files())

    def nodes(self) -> list[NodeSpec]:
        """The nodes this run starts (live_bridge, then the recorder with ``out``, first)."""
        mode = [s for s in MODE_NODES[self.mode] if s.name not in self.without]
        live = [LIVE_BRIDGE] if self.live_port is not None else []
        return live + ([RECORDER_NODE] if self.out else []) + mode

    def unapplied_parameters(self) -> list[str]:
        """What of ``params_file`` none of the run's nodes takes, one line per finding.

        See :func:`~vibrogyro_ros.mcap_io.runconfig.unapplied_parameters`.
        """
        if not self.params_file:
            return []
        declared = declared_parameters()
        by_name = {s.name: declared[s.executable] for s in self.nodes()}
        return unapplied_parameters(self._documents[-1], by_name)

    def node_overrides(self, name: str) -> dict[str, Any]:
        """``-p`` values for one node (duration included).

        The estimator's ``omega_z0``, when no file sets it, is the rate the simulation
        starts at: eq. (22)'s h0 needs Ωz(0), and a wrong one biases every later estimate
        (a profile offset of 1 rad/s read as −0.4 rad/s with the default 0).
        """
        vals: dict[str, Any] = {}
        if self.duration is not None and name in ("sim_node",):
            vals["duration"] = float(self.duration)
        if name == "estimator_node" and "omega_z0" not in _merged(self._documents, name):
            vals["omega_z0"] = self.initial_rate()
        if self.live_port is not None:
            if name == LIVE_BRIDGE.name:
                vals["port"] = self.live_port
            elif name == "sim_node" and "max_real_time_factor" not in _merged(
                self._documents, name
            ):
                vals["max_real_time_factor"] = 1.0
        vals.update(self.overrides.get(name, {}))
        return vals

    def initial_rate(self) -> float:
        """Ωz at t = 0 of the run: the profile's first value, or sim_node's ``omega_z``."""
        sim = sim_config_from_parameters(self.node_parameters("sim_node"))
        if sim.mode == "identify":
            return 0.0
        if not sim.follows_profile or "profile_node" in self.without:
            return float(sim.omega_z)
        from vibrogyro_ros.nodes.profile_node import PROFILE_PARAMS
        from vibrogyro_ros.nodes.profile_node import build_config as profile_config

        values = {s.name: s.default for s in PROFILE_PARAMS}
        values.update(self.node_parameters("profile_node"))
        return float(profile_config(values).profile.omega_z(np.zeros(1))[0])

    def node_parameters(self, name: str) -> dict[str, Any]:
        """What one node runs with: its merged parameter files, then the runner's overrides."""
        merged = _merged(self._documents, name)
        merged.update(self.node_overrides(name))
        return merged

    def recorded_config(self) -> dict[str, Any]:
        """The run's full configuration, in parameter-file form, for a recording's metadata.

        Every node's merged parameters (mode file, user file, runner overrides) under its
        name, so ``vibrogyro replay`` and ``vibrogyro analyze`` can rebuild the estimator and
        the true resonator, and a recording documents how to reproduce itself.
        """
        from vibrogyro_ros import __version__

        out: dict[str, Any] = {
            "mode": self.mode,
            "params_files": self.file_names(),
            "package_version": __version__,
        }
        for spec in MODE_NODES[self.mode]:
            out[spec.name] = {"ros__parameters": self.node_parameters(spec.name)}
        return out
