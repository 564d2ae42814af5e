"""Thin rclpy nodes around the functional core, and the node set of each operating mode.

Importing this package does not import rclpy (the node modules do): :data:`MODE_NODES` is
the one description of which nodes run in which mode, read by the standalone runner
(:mod:`vibrogyro_ros.runner`) and checked against ``launch_scripts/<mode>.launch.py`` by
``test/test_launch_files.py``. Parameters come from ``config/<mode>.yaml`` (standard ROS 2
parameter-file format, one file for all nodes of the mode).
"""

from __future__ import annotations

from dataclasses import dataclass

#: Operating modes (sim_node's and estimator_node's ``mode`` parameter).
MODES = ("rate", "angle", "forced", "identify")


@dataclass(frozen=True, kw_only=True)
class NodeSpec:
    """One node of a mode: executable (= module under ``vibrogyro_ros.nodes``) and name."""

    executable: str
    name: str

    @property
    def module(self) -> str:
        """Python module run by ``python -m`` in the standalone runner."""
        return f"vibrogyro_ros.nodes.{self.executable}"


_PROFILE = NodeSpec(executable="profile_node", name="profile_node")
_SIM = NodeSpec(executable="sim_node", name="sim_node")
_EST = NodeSpec(executable="estimator_node", name="estimator_node")

#: Nodes per mode, in start order (consumers first, the rate source last). identify has no
#: profile: the base is at rest during the identification forcing (27)/(28).
MODE_NODES: dict[str, tuple[NodeSpec, ...]] = {
    "rate": (_EST, _SIM, _PROFILE),
    "angle": (_EST, _SIM, _PROFILE),
    "forced": (_EST, _SIM, _PROFILE),
    "identify": (_EST, _SIM),
}


def params_file_name(mode: str) -> str:
    """File name of a mode's parameter file under the package's ``config`` directory."""
    if mode not in MODES:
        raise ValueError(f"mode: must be one of {', '.join(MODES)}, got {mode!r}")
    return f"{mode}.yaml"
