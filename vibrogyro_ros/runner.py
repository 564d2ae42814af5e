"""Standalone multi-process runner: the node set of a mode, over DDS on loopback, no ``launch``.

``vibrogyro run`` and ``vibrogyro bench pipeline`` use it. It

1. confines DDS to loopback for itself and the children: always discovery LOCALHOST and the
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

import ctypes
import json
import math
import os
import random
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np
import rclpy
import yaml
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Imu

from vibrogyro_ros import __version__
from vibrogyro_ros import contract as ct
from vibrogyro_ros import conversions as cv
from vibrogyro_ros.contract import (
    MODE_NODES,
    RECORD_TOPICS,
    RECORDER_NODE,
    NodeSpec,
    params_file_name,
)
from vibrogyro_ros.core.config import sim_config_from_parameters
from vibrogyro_ros.mcap_io.runconfig import (
    applying_sections,
    load_params_file,
    unapplied_parameters,
)
from vibrogyro_ros.nodes.common import qos_profile

CONFIG_DIR = Path(__file__).resolve().parent / "config"
FASTDDS_PROFILE = CONFIG_DIR / "fastdds_localhost.xml"
#: Flow control of runs: sim_node stays this many batches ahead of the estimator at most
#: (bounded memory in DDS, and the Imu latency then measures the pipeline, not a backlog).
LEAD_BATCHES = 8


def loopback_env(base: dict[str, str] | None = None) -> dict[str, str]:
    """Environment with DDS confined to loopback, whatever the caller's shell had.

    Discovery LOCALHOST and the package's Fast DDS profile (UDPv4 on 127.0.0.1 and SHM
    only) always: the runner starts a private node set, and a shell's SUBNET or other
    profile must not take its traffic off the machine. A domain id already set is kept.
    """
    env = dict(os.environ if base is None else base)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env["FASTDDS_DEFAULT_PROFILES_FILE"] = str(FASTDDS_PROFILE)
    env.setdefault("ROS_DOMAIN_ID", str(random.SystemRandom().randint(1, 100)))
    env.setdefault("AMENT_PREFIX_PATH", sys.prefix)
    # children print their logs unbuffered into the run's log files
    env.setdefault("PYTHONUNBUFFERED", "1")
    return env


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


#: The recorder of runs with ``--out``.
#: Parameters rclpy declares on every node itself.
RCLPY_PARAMETERS = ("use_sim_time", "start_type_description_service")


def declared_parameters() -> dict[str, frozenset[str]]:
    """The parameters each node executable declares, by executable name."""
    from vibrogyro_ros.nodes import estimator_node, profile_node, recorder_node, sim_node

    specs = {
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
    """

    mode: str = "rate"
    duration: float | None = None
    params_file: str | None = None
    out: str | None = None
    overrides: dict[str, dict[str, Any]] = field(default_factory=dict)
    without: tuple[str, ...] = ()
    timeout: float = 600.0

    def __post_init__(self) -> None:
        params_file_name(self.mode)
        if self.duration is not None and not (math.isfinite(self.duration) and self.duration > 0):
            raise ValueError(f"duration: must be > 0 s, got {self.duration!r}")
        if self.params_file is not None and not Path(self.params_file).is_file():
            raise ValueError(f"params_file: {self.params_file} not found")

    def files(self) -> list[Path]:
        """Parameter files in the order they apply."""
        out = [CONFIG_DIR / params_file_name(self.mode)]
        if self.params_file:
            out.append(Path(self.params_file))
        return out

    @cached_property
    def _documents(self) -> tuple[dict[str, Any], ...]:
        # the files parsed once: every node's parameters (and omega_z0's default) read them
        return tuple(load_params_file(f) for f in self.files())

    def nodes(self) -> list[NodeSpec]:
        """The nodes this run starts (the recorder first, with ``out``)."""
        mode = [s for s in MODE_NODES[self.mode] if s.name not in self.without]
        return ([RECORDER_NODE] if self.out else []) + mode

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


@dataclass
class _Monitor:
    """What the runner's subscriber saw (wall times from ``time.monotonic``)."""

    imu: list[tuple[int, float, float, float]] = field(default_factory=list)
    truth: list[tuple[int, float, float]] = field(default_factory=list)
    clock: list[tuple[float, float]] = field(default_factory=list)
    status: dict[str, str] = field(default_factory=dict)
    identification: dict[str, dict[str, str]] = field(default_factory=dict)
    recorder: dict[str, str] = field(default_factory=dict)  # latest recorder_status values
    last_msg_wall: float = 0.0
    imu_msgs: list[Any] = field(default_factory=list)  # raw Imu, when keep_messages


# resolved here, in the parent: between fork and exec the child only makes this one call
_PRCTL = ctypes.CDLL(None).prctl if sys.platform.startswith("linux") else None
_PR_SET_PDEATHSIG = 1


def _die_with_parent() -> None:
    """In the child: get SIGINT when the runner dies, so no node outlives a killed run."""
    if _PRCTL is not None:
        _PRCTL(_PR_SET_PDEATHSIG, int(signal.SIGINT))


class NodeProcess:
    """One node as a child process, its output in a log file."""

    def __init__(self, spec: NodeSpec, argv: list[str], env: dict[str, str], log: Path) -> None:
        self.spec = spec
        self.log = log
        self._fh = log.open("wb")
        self.proc = subprocess.Popen(
            [sys.executable, "-m", spec.module, *argv],
            env=env,
            stdout=self._fh,
            stderr=subprocess.STDOUT,
            stdin=subprocess.DEVNULL,
            # one pre-resolved prctl call, no lock taken: safe although rclpy has threads
            preexec_fn=_die_with_parent,  # noqa: PLW1509
        )

    def alive(self) -> bool:
        """Tell whether the process still runs."""
        return self.proc.poll() is None

    def tail(self, n: int = 15) -> str:
        """Last lines of its log."""
        self._fh.flush()
        lines = self.log.read_text(errors="replace").splitlines()
        return "\n".join(lines[-n:])

    def stop(self, timeout: float = 15.0) -> int:
        """SIGINT, wait; SIGKILL if it does not stop. Returns the exit code."""
        if self.alive():
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(timeout=timeout)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        self._fh.close()
        return int(self.proc.returncode)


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
        self.mon = _Monitor()
        self.sim_params = options.node_parameters("sim_node")
        self._imu_sub: Any = None  # the monitor's imu subscription, once open

    # -- rclpy side --------------------------------------------------------------------
    def _open(self) -> None:
        self._ctx = Context()
        rclpy.init(context=self._ctx, args=[])
        self.node = rclpy.create_node("vibrogyro_runner", context=self._ctx)
        self.exec = SingleThreadedExecutor(context=self._ctx)
        self.exec.add_node(self.node)
        mon = self.mon

        def on_imu(m: Imu) -> None:
            ns, w, a = cv.imu_rate_angle(m)
            mon.last_msg_wall = time.monotonic()
            mon.imu.append((ns, w, a, mon.last_msg_wall))
            if self.keep_messages:
                mon.imu_msgs.append(m)

        def on_truth(m: Imu) -> None:
            ns, w, a = cv.imu_rate_angle(m)
            mon.truth.append((ns, w, a))

        def on_clock(m: Clock) -> None:
            mon.clock.append((cv.stamp_seconds(m.clock), time.monotonic()))

        def on_status(m: DiagnosticArray) -> None:
            for st in m.status:
                mon.status = cv.diagnostic_values(st)

        def on_ident(m: DiagnosticArray) -> None:
            for st in m.status:
                mon.identification[st.name] = cv.diagnostic_values(st)

        def on_recorder(m: DiagnosticArray) -> None:
            for st in m.status:
                mon.recorder = cv.diagnostic_values(st)

        # Reliable and deep: every tick counts for the real-time factor and the latency.
        # Created first: the executor takes ready subscriptions in creation order, so a
        # tick waiting beside the Imu of its block is stamped before it (created after,
        # under load an Imu's callback ran first and the latency read negative).
        every = qos_profile(ct.OUTPUT)
        latched = qos_profile(ct.LATCHED)
        self.node.create_subscription(Clock, ct.CLOCK_TOPIC.name, on_clock, every)
        self._imu_sub = self.node.create_subscription(Imu, ct.IMU.name, on_imu, every)
        self.node.create_subscription(Imu, ct.IMU_TRUTH.name, on_truth, every)
        self.node.create_subscription(DiagnosticArray, ct.ESTIMATOR_STATUS.name, on_status, latched)
        self.node.create_subscription(DiagnosticArray, ct.IDENTIFICATION.name, on_ident, latched)
        self.node.create_subscription(
            DiagnosticArray, ct.RECORDER_STATUS.name, on_recorder, latched
        )

    def _close(self) -> None:
        self.exec.shutdown()
        self.node.destroy_node()
        self._ctx.try_shutdown()

    def _progress(self) -> tuple[int, int, int]:
        return (len(self.mon.clock), len(self.mon.imu), len(self.mon.truth))

    def _state(self) -> str:
        st = self.mon.status
        last_tick = self.mon.clock[-1][0] if self.mon.clock else None
        return (
            f"clock ticks {len(self.mon.clock)} (last t={last_tick}), "
            f"estimator at t={st.get('last_t')} after {st.get('batches')} batches; "
            f"subscribers: mass_state_batch {self._count('sub', 'mass_state_batch')}, "
            f"imu_truth {self._count('sub', 'imu_truth')}, /clock {self._count('sub', '/clock')}, "
            f"angular_rate_profile {self._count('sub', 'angular_rate_profile')}; "
            f"publishers: angular_rate_profile {self._count('pub', 'angular_rate_profile')}"
            + self._recorder_state()
        )

    def _recorder_state(self) -> str:
        rec = self.mon.recorder
        if not self.opt.out:
            return ""
        keys = ("messages", "last_t:/mass_state_batch", "count:/mass_state_batch", "count:/imu")
        seen = ", ".join(f"{k} {rec[k]}" for k in keys if k in rec)
        return f"; recorder: {seen or 'no recorder_status yet'}, imu seen {len(self.mon.imu)}"

    def _spin_until(self, pred: Callable[[], bool], what: str, timeout: float) -> None:
        deadline = time.monotonic() + timeout
        # a run that stops moving is reported long before the overall timeout
        stall_limit = max(60.0, 0.1 * timeout)
        seen, moved = self._progress(), time.monotonic()
        while not pred():
            for p in self.procs:
                if not p.alive():
                    raise RunError(
                        f"{p.spec.name} exited ({p.proc.returncode}) while waiting for {what}:\n"
                        + p.tail()
                    )
            now = time.monotonic()
            if now > deadline:
                raise RunError(
                    f"timed out waiting for {what}: {self._state()} (logs in {self.log_dir})"
                )
            if self._progress() != seen:
                seen, moved = self._progress(), now
            elif now - moved > stall_limit:
                raise RunError(
                    f"no progress for {stall_limit:g} s while waiting for {what}: "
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
        p = NodeProcess(spec, argv, self.env, self.log_dir / f"{spec.name}.log")
        self.procs.append(p)
        return p

    def run_config(self) -> dict[str, Any]:
        """The run's full configuration, in parameter-file form, for the recording's metadata.

        Every node's merged parameters (mode file, user file, runner overrides) under its
        name, so ``vibrogyro replay`` and ``vibrogyro analyze`` can rebuild the estimator and
        the true resonator, and a recording documents how to reproduce itself.
        """
        opt = self.opt
        nodes = {}
        for spec in MODE_NODES[opt.mode]:
            nodes[spec.name] = {"ros__parameters": opt.node_parameters(spec.name)}
        return {
            "mode": opt.mode,
            "params_files": [str(f) for f in opt.files()],
            "package_version": __version__,
            **nodes,
        }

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
        self._open()
        t_wall0 = time.monotonic()
        try:
            summary = self._run(sim_cfg)
        finally:
            codes = {p.spec.name: p.stop() for p in reversed(self.procs)}
            self._close()
        summary["exit_codes"] = codes
        summary["wall_time_total"] = time.monotonic() - t_wall0
        summary["logs"] = str(self.log_dir)
        return summary

    def _run(self, sim_cfg: Any) -> dict[str, Any]:
        opt = self.opt
        timeout = opt.timeout
        batch_readers = 1
        if opt.out:
            self._start(
                RECORDER_NODE,
                {
                    "output": str(Path(opt.out).resolve()),
                    "topics": RECORD_TOPICS,
                    "config_json": json.dumps(self.run_config(), sort_keys=True),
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
        for spec in (s for s in opt.nodes() if s != RECORDER_NODE):
            if spec.executable == "estimator_node":
                # imu's readers: this monitor and the recorder; none may miss the first ones
                self._start(spec, {"wait_for_imu_subscribers": batch_readers})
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
                        "wait_for_monitors": batch_readers,
                        # mass_state's reader: the recorder (this monitor does not read it)
                        "wait_for_state_subscribers": 1 if opt.out else 0,
                        # flow control: at most LEAD_BATCHES batches in flight to the estimator
                        "max_lead": LEAD_BATCHES * sim_cfg.batch_samples * sim_cfg.dt,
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
                self._start(spec, {"wait_for_subscribers": batch_readers})
                # On the graph before the run can end: a run that finishes within the
                # profile node's start-up would otherwise stop it half-initialised.
                self._spin_until(
                    lambda: self._count("pub", "angular_rate_profile") >= 1,
                    f"{spec.name} on the graph",
                    timeout,
                )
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

    def _recorder_caught_up(self, *, end_t: float, dt: float) -> bool:
        rec = self.mon.recorder
        try:
            # the estimator's last sample (identify mode may stop before end_t)
            end_t = min(end_t, float(self.mon.status.get("last_t", end_t)))
            last_batch = float(rec.get("last_t:/mass_state_batch", "-inf"))
            imu_count = int(rec.get("count:/imu", "0"))
        except ValueError:
            return False
        return last_batch >= end_t - 0.5 * dt and imu_count >= len(self.mon.imu)

    # -- summary -------------------------------------------------------------------------
    def _summary(self, sim_cfg: Any, *, t_start: float, t_done: float) -> dict[str, Any]:
        mon = self.mon
        st = mon.status
        dt = float(sim_cfg.dt)
        end_t = float(sim_cfg.end_time)
        out: dict[str, Any] = {
            "mode": sim_cfg.mode,
            "sim_time": end_t,
            "dt": dt,
            "samples": int(st.get("samples", "0")),
            "samples_expected": round(end_t / dt) + 1,
            "batches": int(st.get("batches", "0")),
            "dropped_batches": int(st.get("gaps", "0")),
            "missing_samples": int(st.get("missing_samples", "0")),
            "imu_messages": len(mon.imu),
            "imu_truth_messages": len(mon.truth),
        }
        if mon.clock:
            t0_sim, t0_wall = mon.clock[0]
            wall = max(t_done - t0_wall, 1e-9)
            out["wall_time"] = wall
            out["real_time_factor"] = (end_t - t0_sim) / wall
        else:
            out["wall_time"] = t_done - t_start
            out["real_time_factor"] = end_t / max(t_done - t_start, 1e-9)
        out.update(compare_with_truth(mon.imu, mon.truth, settle=sim_cfg.settling_time))
        out.update(imu_latency(mon.imu, mon.clock))
        if mon.identification:
            out["identification"] = mon.identification
        if self.opt.out:
            out["recording"] = str(Path(self.opt.out).resolve())
        return out


def compare_with_truth(
    imu: list[tuple[int, float, float, float]],
    truth: list[tuple[int, float, float]],
    *,
    settle: float,
) -> dict[str, Any]:
    """Rate and angle errors of the estimates against the truth (interpolated to the stamps)."""
    if not imu or len(truth) < 2:
        return {"matched": 0}
    tr = np.array(sorted(truth))
    tt = tr[:, 0] * 1e-9
    ang_true = np.unwrap(tr[:, 2])
    est = np.array([(ns * 1e-9, w, a) for ns, w, a, _ in imu])
    keep = (est[:, 0] >= tt[0]) & (est[:, 0] <= tt[-1]) & (est[:, 0] >= settle)
    est = est[keep]
    if est.size == 0:
        return {"matched": 0}
    w_true = np.interp(est[:, 0], tt, tr[:, 1])
    a_true = np.interp(est[:, 0], tt, ang_true)
    ew = est[:, 1] - w_true
    ea = np.angle(np.exp(1j * (est[:, 2] - a_true)))
    return {
        "matched": int(est.shape[0]),
        "error_from_t": settle,
        "rate_error_rms": float(np.sqrt(np.mean(ew * ew))),
        "rate_error_max": float(np.max(np.abs(ew))),
        "angle_error_rms": float(np.sqrt(np.mean(ea * ea))),
        "angle_error_max": float(np.max(np.abs(ea))),
        "rate_true_max": float(np.max(np.abs(tr[:, 1]))),
    }


def imu_latency(
    imu: list[tuple[int, float, float, float]], clock: list[tuple[float, float]]
) -> dict[str, Any]:
    """Latency from the publication of a state (its block's /clock tick) to its Imu's arrival."""
    if not imu or not clock:
        return {}
    ck = np.array(clock)
    order = np.argsort(ck[:, 0], kind="stable")
    ck = ck[order]
    st = np.array([ns * 1e-9 for ns, *_ in imu])
    recv = np.array([r for *_, r in imu])
    idx = np.searchsorted(ck[:, 0], st - 1e-12, side="left")
    ok = idx < ck.shape[0]
    lat = recv[ok] - ck[idx[ok], 1]
    if lat.size == 0:
        return {}
    return {
        "imu_latency_median_s": float(np.median(lat)),
        "imu_latency_p99_s": float(np.percentile(lat, 99)),
        "imu_latency_samples": int(lat.size),
    }


def run(options: RunOptions) -> dict[str, Any]:
    """Run a mode's node set (see :class:`Runner`)."""
    return Runner(options).run()


def format_summary(s: dict[str, Any]) -> str:
    """Human-readable summary of :func:`run`."""
    lines = [
        f"vibrogyro run: mode {s['mode']}, {s['sim_time']:.6g} s simulated "
        f"(dt = {s['dt']:.6g} s) in {s.get('wall_time', float('nan')):.3g} s wall "
        f"-> real-time factor {s.get('real_time_factor', float('nan')):.3g}",
        f"  samples: {s['samples']} received by the estimator of {s['samples_expected']} "
        f"simulated, {s['batches']} batches, dropped batches: {s['dropped_batches']} "
        f"(missing samples: {s['missing_samples']})",
    ]
    if s.get("matched"):
        lines.append(
            f"  rate  error vs imu_truth over {s['matched']} Imu samples"
            + (f" (t >= {s['error_from_t']:.3g} s)" if s["error_from_t"] else "")
            + f": rms {s['rate_error_rms']:.3e} rad/s, max {s['rate_error_max']:.3e} rad/s"
            + f" (|true rate| up to {s['rate_true_max']:.3g} rad/s)"
        )
        lines.append(
            f"  angle error vs imu_truth: rms {s['angle_error_rms']:.3e} rad, "
            f"max {s['angle_error_max']:.3e} rad"
        )
    if "imu_latency_median_s" in s:
        lines.append(
            f"  imu latency (state published -> Imu received): median "
            f"{1e3 * s['imu_latency_median_s']:.3g} ms, p99 {1e3 * s['imu_latency_p99_s']:.3g} ms"
        )
    sol = s.get("identification", {}).get("identification/solution")
    if sol:
        lines.append(
            f"  identification: {sol.get('status')}: h = {sol.get('h')}, "
            f"omega_n^2 = {sol.get('omega_n_sq')}, k_xy = {sol.get('k_xy')} "
            f"(k_xx = {sol.get('k_xx')}, k_yy = {sol.get('k_yy')})"
        )
    if "recording" in s:
        lines.append(f"  recording: {s['recording']}")
    lines.append(f"  node logs: {s['logs']}; exit codes {s['exit_codes']}")
    return "\n".join(lines)
