"""Standalone multi-process runner (``vibrogyro run``, ``vibrogyro bench pipeline``), no ``launch``.

A mode's node set as child processes over DDS confined to loopback, followed by a
subscriber of its own until the estimator has processed the last sample, then stopped
with SIGINT and summarized. One concern per module:

* :mod:`~vibrogyro_ros.runner.options` — what to run: :class:`RunOptions`, parameter files;
* :mod:`~vibrogyro_ros.runner.processes` — the loopback environment, :class:`NodeProcess`;
* :mod:`~vibrogyro_ros.runner.monitor` — the runner's subscriber (:class:`Monitor`);
* :mod:`~vibrogyro_ros.runner.session` — :class:`Runner`: start in order, wait, stop;
* :mod:`~vibrogyro_ros.runner.summary` — the summary and its text form.
"""

from vibrogyro_ros.runner.monitor import Monitor
from vibrogyro_ros.runner.options import (
    CONFIG_DIR,
    RCLPY_PARAMETERS,
    RunOptions,
    declared_parameters,
    merged_parameters,
)
from vibrogyro_ros.runner.processes import FASTDDS_PROFILE, NodeProcess, loopback_env
from vibrogyro_ros.runner.session import LEAD_BATCHES, RunError, Runner, run
from vibrogyro_ros.runner.summary import (
    compare_with_truth,
    comparison_summary,
    format_summary,
    summarize,
)

__all__ = [
    "CONFIG_DIR",
    "FASTDDS_PROFILE",
    "LEAD_BATCHES",
    "RCLPY_PARAMETERS",
    "Monitor",
    "NodeProcess",
    "RunError",
    "RunOptions",
    "Runner",
    "compare_with_truth",
    "comparison_summary",
    "declared_parameters",
    "format_summary",
    "loopback_env",
    "merged_parameters",
    "run",
    "summarize",
]
