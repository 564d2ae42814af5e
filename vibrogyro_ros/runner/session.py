"""Standalone multi-process runner: the node set of a mode, over DDS on loopback, no ``launch``.

``vibrogyro run`` and ``vibrogyro bench pipeline`` use it. It

1. confines DDS to loopback for itself and the children: always discovery SYSTEM_DEFAULT and the
   package's Fast DDS profile, whatever the shell had; a ``ROS_DOMAIN_ID`` already set is
   kept, else a random one;
2. starts ``recorder_node`` (with ``--out``) and the mode's nodes (:data:`MODE_NODES`) as
   separate processes (``python -m vibrogyro_ros.nodes.<node> --ros-args --params-file
   config/<mode>.yaml [--params-file user.yaml] --params-file overrides``), consumers
   first, each after the previous one is visible on the graph (discovery is waited for,
   never slept for); the simulator itself waits for its ``mass_state_batch`` subscribers;
3. follows the run in simulation time until the estimator has processed the last sample
   (or published the identification solution), then stops the nodes with SIGINT;
4. returns a summary: rate / angle error of ``imu`` against ``imu_truth``, samples, gaps,
   real-time factor, Imu latency.

The monitor in this process is an ordinary subscriber with its own rclpy Context.
"""

from __future__ import annotations

import json
import math
import os
import socket
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import rclpy
import yaml
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor

from vibrogyro_ros.contract import (
    ANGULAR_RATE_PROFILE,
    LIVE_BRIDGE,
    LIVE_HOST,
    RECORD_TOPICS,
    RECORDER_NODE,
    NodeSpec,
    live_url,
)
from vibrogyro_ros.core.closed_loop_stats import loop_stats_for
from vibrogyro_ros.core.config import sim_config_from_parameters
from vibrogyro_ros.core.parameters import defaults
from vibrogyro_ros.runner.monitor import Monitor, stall_limit
from vibrogyro_ros.runner.options import RunOptions
from vibrogyro_ros.runner.processes import NodeProcess, loopback_env
from vibrogyro_ros.runner.recording import (
    decimated_outputs,
    imu_published,
    recording_check,
    written_all,
)
from vibrogyro_ros.runner.shm import remove_dead_segments
from vibrogyro_ros.runner.summary import knot_report, summarize

#: Flow control of runs: sim_node stays this many batches ahead of the estimator at most
#: (bounded memory in DDS, and the Imu latency then measures the pipeline, not a backlog).
LEAD_BATCHES = 8


class RunError(RuntimeError):
    """The run could not complete (a node died, or a wait timed out)."""


class Runner:
    """Runs one mode's node set and monitors it (see the module docstring)."""

    def __init__(self, options: RunOptions, *, keep_messages: bool = False) -> None:
        self.opt = options
        self.keep_messages = keep_messages
        self.env = loopback_env()
        # the runner's own participant must use the same loopback set-up as the children
        for k in ("ROS_AUTOMATIC_DISCOVERY_RANGE", "FASTDDS_DEFAULT_PROFILES_FILE"):
            os.environ[k] = self.env[k]
        os.environ["ROS_DOMAIN_ID"] = self.env["ROS_DOMAIN_ID"]
        self.log_dir = Path(tempfile.mkdtemp(prefix=f"vibrogyro-{options.mode}-"))
        self.procs: list[NodeProcess] = []
        self.sim_params = options.node_parameters("sim_node")
        settle = sim_config_from_parameters(self.sim_params).settling_time
        self.mon = Monitor(settle=settle, keep_messages=keep_messages)
        self.mon.loop = loop_stats_for(self.sim_params, options.node_parameters("estimator_node"))
        self._imu_sub: Any = None  # the monitor's imu subscription, once open
        self._profile_ids: frozenset[str] | None = None  # its profile_node's publisher GIDs

    # -- rclpy side --------------------------------------------------------------------
    def _open(self) -> None:
        self._ctx = Context()
        rclpy.init(context=self._ctx, args=[])
        self.node = rclpy.create_node("vibrogyro_runner", context=self._ctx)
        self.exec = SingleThreadedExecutor(context=self._ctx)
        self.exec.add_node(self.node)
        self._imu_sub = self.mon.subscribe(self.node)

    def _close(self) -> None:
        self.exec.shutdown()
        self.node.destroy_node()
        self._ctx.try_shutdown()

    def _progress(self) -> tuple[float | None, str, str, str]:
        return self.mon.progress()  # simulation time, not message arrival

    def _publishers(self, node_name: str) -> frozenset[str]:
        """GIDs (hex) of the ``angular_rate_profile`` writers of the nodes named so."""
        infos = self.node.get_publishers_info_by_topic(f"/{ANGULAR_RATE_PROFILE.name}")
        return frozenset(bytes(i.endpoint_gid).hex() for i in infos if i.node_name == node_name)

    def _check_inputs(self) -> None:
        """Fail at once when sim_node follows knots of a publisher the run did not start."""
        if not self.mon.sim:
            return
        rep = knot_report(self.mon.sim, self._profile_ids)
        if rep["knot_publisher_unexpected"] or rep["publisher_handovers"]:
            # the run follows someone else's profile: nothing it computes is the run asked for
            raise RunError(f"{self._state()} (logs in {self.log_dir})")

    def _state(self) -> str:
        st = self.mon.status
        last_tick = self.mon.last_clock_t
        return (
            f"clock ticks {self.mon.clock_count} (last t={last_tick}), "
            f"estimator at t={st.get('last_t')} after {st.get('batches')} batches; "
            f"subscribers: mass_state_batch {self._count('sub', 'mass_state_batch')}, "
            f"imu_truth {self._count('sub', 'imu_truth')}, /clock {self._count('sub', '/clock')}, "
            f"angular_rate_profile {self._count('sub', 'angular_rate_profile')}; "
            f"publishers: angular_rate_profile {self._count('pub', 'angular_rate_profile')}"
            + self._recorder_state()
            + self._knot_state()
        )

    def _knot_state(self) -> str:
        if not self.mon.sim:
            return ""
        faults = knot_report(self.mon.sim, self._profile_ids)["input_faults"]
        sim_t = self.mon.sim.get("sim_t")
        return f"; sim_node at t={sim_t}" + "".join(f"; {f}" for f in faults)

    def _recorder_state(self) -> str:
        rec = self.mon.recorder
        if not self.opt.out:
            return ""
        keys = ("messages", "last_t:/mass_state_batch", "count:/mass_state_batch", "count:/imu")
        seen = ", ".join(f"{k} {rec[k]}" for k in keys if k in rec)
        return f"; recorder: {seen or 'no recorder_status yet'}, imu seen {self.mon.imu_count}"

    def _spin_until(self, pred: Callable[[], bool], what: str, timeout: float) -> None:
        deadline = time.monotonic() + timeout
        # a run that stops moving is reported long before the overall timeout
        stall = stall_limit(timeout)
        seen, moved = self._progress(), time.monotonic()
        while not pred():
            self._check_inputs()
            for p in self.procs:
                if not p.alive():
                    raise RunError(
                        f"{p.spec.name} exited ({p.proc.returncode}) while waiting for {what}:"
                        + p.failure()
                    )
            now = time.monotonic()
            if now > deadline:
                raise RunError(
                    f"timed out waiting for {what}: {self._state()} (logs in {self.log_dir})"
                )
            if self._progress() != seen:
                seen, moved = self._progress(), now
            elif now - moved > stall:
                raise RunError(
                    f"no progress in simulation time for {stall:g} s while waiting for {what}: "
                    f"{self._state()} (logs in {self.log_dir})"
                )
            self.exec.spin_once(timeout_sec=0.05)

    # -- processes -----------------------------------------------------------------------
    def _start(self, spec: NodeSpec, extra: dict[str, Any]) -> NodeProcess:
        argv = ["--ros-args", "-r", f"__node:={spec.name}"]
        for f in self.opt.files():
            argv += ["--params-file", str(f)]
        vals = dict(extra)
        vals.update(self.opt.node_overrides(spec.name))
        if vals:
            # a node-specific block in a last file: in ROS 2 a node-name key beats "/**" and
            # a later file beats an earlier one, whereas "-p" counts as "/**" and can lose
            f = self.log_dir / f"{spec.name}.overrides.yaml"
            plain = {k: list(v) if isinstance(v, tuple) else v for k, v in vals.items()}
            f.write_text(yaml.safe_dump({spec.name: {"ros__parameters": plain}}))
            argv += ["--params-file", str(f)]
        p = NodeProcess(
            spec, argv, self.env, self.log_dir / f"{spec.name}.log", prefix=self.prefix(spec)
        )
        self.procs.append(p)
        return p

    def prefix(self, spec: NodeSpec) -> tuple[str, ...]:
        """Command that runs a node's process elsewhere; none: here (a subclass's hook)."""
        del spec
        return ()

    def _count(self, kind: str, topic: str) -> int:
        if kind == "sub":
            return int(self.node.count_subscribers(topic))
        return int(self.node.count_publishers(topic))

    def run(self) -> dict[str, Any]:
        """Run to completion and return the summary (raises RunError on failure)."""
        sim_cfg = sim_config_from_parameters(self.sim_params)
        if sim_cfg.mode != self.opt.mode:
            # the node set follows --mode; a parameter file must not switch the sim's mode
            raise ValueError(
                f"mode: the parameter files set mode {sim_cfg.mode!r} but the run is "
                f"{self.opt.mode!r} (choose the mode with --mode)"
            )
        if math.isinf(sim_cfg.end_time):
            raise ValueError("duration: a run needs a finite duration (--duration)")
        self._check_window()
        # segments of earlier nodes that were killed hold 32 MiB each until reboot
        remove_dead_segments()
        self._open()
        t_wall0 = time.monotonic()
        try:
            summary = self._run(sim_cfg)
        finally:
            codes = {p.spec.name: p.stop() for p in reversed(self.procs)}
            self._close()
        summary["exit_codes"] = codes
        if self.opt.out:
            # the file is finished now that the recorder has stopped: every message there?
            summary.update(
                recording_check(
                    self.opt.out,
                    self.mon,
                    summary,
                    int(self._sim_value("decimation")),
                )
            )
        summary["wall_time_total"] = time.monotonic() - t_wall0
        summary["logs"] = str(self.log_dir)
        if self.opt.live_port is not None:
            summary["live"] = live_url(self.opt.live_port)
        return summary

    def _run(self, sim_cfg: Any) -> dict[str, Any]:
        opt = self.opt
        timeout = opt.timeout
        batch_readers = 1
        # live_bridge reads every output but the batches: each wait for readers counts it, or
        # a node could start on the bridge's match while the recorder's is still to come
        live = 0
        if opt.live_port is not None:
            self._start_live()
            live = 1
        if opt.out:
            self._start(
                RECORDER_NODE,
                {
                    # as given: the recorder starts in this directory, and a recording
                    # names no path of the machine that wrote it unless the user's does
                    "output": str(opt.out),
                    "topics": RECORD_TOPICS,
                    "config_json": json.dumps(opt.recorded_config(), sort_keys=True),
                },
            )
            self._spin_until(
                lambda: (
                    self._count("sub", "mass_state_batch") >= 1 and self._count("sub", "imu") >= 2
                ),
                "recorder_node subscriptions",
                timeout,
            )
            batch_readers = 2
        for spec in (s for s in opt.nodes() if s not in (RECORDER_NODE, LIVE_BRIDGE)):
            if spec.executable == "estimator_node":
                # imu's readers: this monitor and the recorder; none may miss the first ones
                self._start(spec, {"wait_for_imu_subscribers": batch_readers + live})
                self._spin_until(
                    lambda: (
                        self._count("sub", "mass_state_batch") >= batch_readers
                        and self._count("pub", "imu") >= 1
                        and self._imu_matched()
                    ),
                    "estimator_node on the graph",
                    timeout,
                )
            elif spec.executable == "sim_node":
                self._start(
                    spec,
                    {
                        "wait_for_subscribers": batch_readers,
                        "wait_for_monitors": batch_readers + live,
                        # mass_state's reader: the recorder (this monitor does not read it)
                        "wait_for_state_subscribers": (1 if opt.out else 0) + live,
                        # flow control: at most LEAD_BATCHES batches in flight to the estimator
                        "max_lead": LEAD_BATCHES * sim_cfg.batch_samples * sim_cfg.dt,
                        # the runner ends the run itself, once the recorder holds it all
                        "exit_when_done": False,
                    },
                )
                self._spin_until(
                    lambda: (
                        self._count("pub", "imu_truth") >= 1
                        and self._count("pub", "mass_state_batch") >= 1
                    ),
                    "sim_node on the graph",
                    timeout,
                )
            else:
                # the profile's readers: sim_node, and recorder_node with --out (it must not
                # start on the recorder alone: the sim would miss the first knots)
                self._start(spec, {"wait_for_subscribers": batch_readers + live})
                # On the graph before the run can end: a run that finishes within the
                # profile node's start-up would otherwise stop it half-initialised.
                self._spin_until(
                    lambda name=spec.name: bool(self._publishers(name)),  # its own writer
                    f"{spec.name} on the graph",
                    timeout,
                )
                self._profile_ids = self._publishers(spec.name)
        t_start = time.monotonic()
        end_t = float(sim_cfg.end_time)
        dt = float(sim_cfg.dt)
        if sim_cfg.mode == "identify":
            self._spin_until(
                lambda: "identification/solution" in self.mon.identification,
                "the identification solution",
                timeout,
            )
        else:
            self._spin_until(
                lambda: float(self.mon.status.get("last_t", "-1")) >= end_t - 0.5 * dt,
                f"the estimator to reach t={end_t:g} s",
                timeout,
            )
        t_done = time.monotonic()
        # drain: outputs still in flight on the other topics (no new message for 0.3 s)
        self.mon.last_msg_wall = time.monotonic()
        self._spin_until(
            lambda: time.monotonic() - self.mon.last_msg_wall > 0.3, "outputs to drain", timeout
        )
        if opt.out:
            # Stopping a publisher drops the reliable repairs it still owes: the producers
            # stay up until the recorder holds the last batch and every Imu the runner saw.
            self._spin_until(
                lambda: self._recorder_caught_up(end_t=end_t, dt=dt),
                "the recorder to catch up",
                timeout,
            )
        return self._summary(sim_cfg, t_start=t_start, t_done=t_done)

    def _check_window(self) -> None:
        """Refuse (ValueError naming it) a ``knot_window`` that profile_node's knots outrun."""
        if "profile_node" not in {s.name for s in self.opt.nodes()}:
            return
        prof = defaults("profile_node") | self.opt.node_parameters("profile_node")
        window = (defaults("sim_node") | self.sim_params)["knot_window"]
        lead = float(prof["lookahead"]) + float(prof["knot_spacing"])
        if not float(window) > lead:
            raise ValueError(
                f"knot_window: {window!r} s is not above profile_node's lookahead + "
                f"knot_spacing = {lead:.6g} s: sim_node would refuse its knots"
            )

    def _start_live(self) -> None:
        """Start live_bridge and wait until its server accepts connections.

        Its subscriptions exist by then, so a viewer can watch the run from its first sample.
        """
        port = int(self.opt.node_overrides(LIVE_BRIDGE.name)["port"])
        self._start(LIVE_BRIDGE, {})
        self._spin_until(
            lambda: _accepts(port), f"live_bridge on {live_url(port)}", self.opt.timeout
        )

    def _imu_matched(self) -> bool:
        """The imu readers' side of discovery: this monitor's, and the recorder's.

        The estimator waits for its writer's side (``wait_for_imu_subscribers``); a reader
        that matches the writer back later still starts from the writer's next sample, so
        the sim, which makes the first estimates possible, starts after both sides.
        """
        if self._imu_sub is None or self._imu_sub.get_publisher_count() < 1:
            return False
        if not self.opt.out:
            return True
        try:
            return int(self.mon.recorder.get("publishers:/imu", "0")) >= 1
        except ValueError:
            return False

    def _sim_value(self, name: str) -> Any:
        """sim_node's value of a parameter in this run (its default unless set)."""
        return {**defaults("sim_node"), **self.sim_params}[name]

    def _recorder_caught_up(self, *, end_t: float, dt: float) -> bool:
        rec = self.mon.recorder
        try:
            # the estimator's last sample (identify mode may stop before end_t)
            end_t = min(end_t, float(self.mon.status.get("last_t", end_t)))
            last_batch = float(rec.get("last_t:/mass_state_batch", "-inf"))
            imu_count = int(rec.get("count:/imu", "0"))
        except ValueError:
            return False
        if not (last_batch >= end_t - 0.5 * dt and imu_count >= imu_published(self.mon)):
            return False
        # every decimated output of the samples the estimator got, and every tick seen
        try:
            samples = int(self.mon.status.get("samples", "0"))
        except ValueError:
            return False
        outputs = decimated_outputs(samples, int(self._sim_value("decimation")))
        want = {"mass_state": outputs, "imu_truth": outputs, "/clock": self.mon.clock_count}
        return written_all(rec, want)

    def _summary(self, sim_cfg: Any, *, t_start: float, t_done: float) -> dict[str, Any]:
        rec = str(self.opt.out) if self.opt.out else None
        return summarize(
            self.mon,
            sim_cfg,
            t_start=t_start,
            t_done=t_done,
            recording=rec,
            expected_publishers=self._profile_ids,
        )


def _accepts(port: int) -> bool:
    """Tell whether a TCP server listens on the live view's address, ``port``."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.settimeout(0.2)
        return s.connect_ex((LIVE_HOST, port)) == 0


def run(options: RunOptions) -> dict[str, Any]:
    """Run a mode's node set (see :class:`Runner`)."""
    return Runner(options).run()
