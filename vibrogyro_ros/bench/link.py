"""The pipeline on two hosts joined by a lossy, slow link, beside the same run on loopback.

Two network namespaces stand for two computers of a robot: ``vglive-a-<tag>`` runs sim_node
and profile_node, ``vglive-b-<tag>`` runs estimator_node, recorder_node and the runner that
follows the run. Each host has one interface, ``vglive0`` (10.231.0.1/30 and 10.231.0.2/30),
one end of a veth pair whose other end is in a third namespace, ``vglive-m-<tag>``, where
:mod:`vibrogyro_ros.bench.wire` joins the two pairs with 2 % frame loss and 20 ms delay in
each direction (netem's job; this kernel has no netem). DDS uses the LAN profile for
``vglive0`` (:mod:`vibrogyro_ros.runner.lan`): UDP on that interface only, no shared memory,
so every sample crosses the wire. Nothing is on the host's own interfaces, and the
namespaces (with their interfaces) are deleted afterwards, also on failure.

``python -m vibrogyro_ros.bench.link`` (root) runs a mode on loopback and across the link
and prints one JSON object: both real-time factors, what the wire dropped, and whether the
two recordings hold the same messages (estimates byte for byte).
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import uuid
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from vibrogyro_ros.contract import NodeSpec
from vibrogyro_ros.runner.lan import lan_env, write_lan_profile
from vibrogyro_ros.runner.options import RunOptions
from vibrogyro_ros.runner.session import Runner

#: Every namespace and interface this module makes starts so.
PREFIX = "vglive"
#: The hosts' interface (one name on both: one LAN profile serves both hosts).
INTERFACE = f"{PREFIX}0"
#: The hosts' addresses on the link (a /30 of their own, only inside the namespaces).
ADDRESSES = ("10.231.0.1/30", "10.231.0.2/30")
#: Per-namespace files that `ip netns exec` mounts over /etc (iproute2's convention).
ETC_NETNS = Path("/etc/netns")
#: The nodes on host A; the rest run on host B, with the runner.
HOST_A_NODES = ("sim_node", "profile_node")


def can_make_namespaces() -> str | None:
    """None if this process can make network namespaces here, else why not."""
    if os.geteuid() != 0:
        return "creating network namespaces needs root"
    if shutil.which("ip") is None:
        return "the ip command (iproute2) is not installed"
    return None


def _ip(*args: str) -> None:
    done = subprocess.run(["ip", *args], capture_output=True, text=True, timeout=30, check=False)
    if done.returncode != 0:
        raise RuntimeError(f"ip {' '.join(args)}: {done.stderr.strip()}")


@dataclass
class TwoHosts:
    """Host namespaces A and B joined through the wire in M (see the module docstring).

    A context manager: ``__enter__`` builds everything (and removes what it built if a step
    fails), ``__exit__`` stops the wire and deletes the namespaces.
    """

    loss: float = 0.02
    delay: float = 0.02
    seed: int = 1
    tag: str = field(default_factory=lambda: str(os.getpid()))
    wire_counts: dict[str, int] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.a, self.b, self.m = (f"{PREFIX}-{h}-{self.tag}" for h in "abm")
        self._made: list[str] = []
        self._made_etc = not ETC_NETNS.exists()  # then removed again when empty
        self._wire: subprocess.Popen[str] | None = None

    def __enter__(self) -> TwoHosts:
        try:
            self._build()
        except BaseException:
            self.close()
            raise
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _build(self) -> None:
        remove_stale()
        for ns in (self.a, self.b, self.m):
            _ip("netns", "add", ns)
            self._made.append(ns)
            _ip("-n", ns, "link", "set", "lo", "up")
            # A host of its own has a machine id of its own: Fast DDS derives the host part
            # of its GUIDs from /etc/machine-id, and takes participants with the same one for
            # local ones (reached over loopback). `ip netns exec` mounts /etc/netns/<ns>/*
            # over /etc/.
            etc = ETC_NETNS / ns
            etc.mkdir(parents=True, exist_ok=True)
            (etc / "machine-id").write_text(uuid.uuid4().hex + "\n", encoding="ascii")
        for host, end, addr in ((self.a, "ma", ADDRESSES[0]), (self.b, "mb", ADDRESSES[1])):
            # made inside the namespaces: the host's own namespace never holds them
            peer = ("peer", "name", f"{PREFIX}{end}", "netns", self.m)
            _ip("link", "add", INTERFACE, "netns", host, "type", "veth", *peer)
            _ip("-n", host, "link", "set", INTERFACE, "addrgenmode", "none")
            _ip("-n", host, "addr", "add", addr, "dev", INTERFACE)
            _ip("-n", host, "link", "set", INTERFACE, "up")
            # multicast discovery leaves by the one interface
            _ip("-n", host, "route", "add", "224.0.0.0/4", "dev", INTERFACE)
        for end in (f"{PREFIX}ma", f"{PREFIX}mb"):
            _ip("-n", self.m, "link", "set", end, "promisc", "on", "up")
        self._wire = subprocess.Popen(
            [*self.exec_in(self.m), sys.executable, "-m", "vibrogyro_ros.bench.wire"]
            + [f"{PREFIX}ma", f"{PREFIX}mb", "--loss", repr(self.loss), "--delay", repr(self.delay)]
            + ["--seed", str(self.seed)],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        assert self._wire.stdout is not None
        if self._wire.stdout.readline().strip() != "ready":
            raise RuntimeError(f"the wire did not start: {self._wire.communicate()[1]}")

    def exec_in(self, ns: str) -> tuple[str, ...]:
        """Command prefix that runs a program in namespace ``ns``."""
        return ("ip", "netns", "exec", ns)

    def close(self) -> None:
        """Stop the wire (keeping its counts) and delete the namespaces (idempotent)."""
        if self._wire is not None:
            if self._wire.poll() is None:
                self._wire.send_signal(signal.SIGTERM)
            try:
                out, _ = self._wire.communicate(timeout=10)
            except subprocess.TimeoutExpired:
                self._wire.kill()
                out, _ = self._wire.communicate()
            lines = out.strip().splitlines()
            if lines and lines[-1].startswith("{"):
                self.wire_counts = json.loads(lines[-1])
            self._wire = None
        while self._made:
            ns = self._made.pop()
            # deleting a namespace deletes the interfaces in it
            subprocess.run(["ip", "netns", "del", ns], capture_output=True, timeout=30, check=False)
            shutil.rmtree(ETC_NETNS / ns, ignore_errors=True)
        if self._made_etc and ETC_NETNS.is_dir() and not any(ETC_NETNS.iterdir()):
            ETC_NETNS.rmdir()


def remove_stale() -> list[str]:
    """Delete the namespaces a killed run of this module left: theirs is a process now gone.

    Only names this module makes (``vglive-{a,b,m}-<pid>``) whose process no longer exists.
    """
    listed = subprocess.run(
        ["ip", "netns", "list"], capture_output=True, text=True, timeout=30, check=False
    ).stdout
    stale = []
    for line in listed.splitlines():
        m = re.fullmatch(rf"({PREFIX}-[abm]-(\d+))(?: \(id: \d+\))?", line.strip())
        if m and not Path(f"/proc/{m.group(2)}").exists():
            cmd = ["ip", "netns", "del", m.group(1)]
            subprocess.run(cmd, capture_output=True, timeout=30, check=False)
            shutil.rmtree(ETC_NETNS / m.group(1), ignore_errors=True)
            stale.append(m.group(1))
    return stale


class LinkRunner(Runner):
    """A :class:`Runner` in host B whose sim_node and profile_node run in host A, over LAN DDS."""

    def __init__(self, options: RunOptions, *, host_a: str, profile: Path) -> None:
        super().__init__(options)
        self.env = lan_env(profile, self.env)  # the domain id the runner picked is kept
        for k in ("ROS_AUTOMATIC_DISCOVERY_RANGE", "FASTDDS_DEFAULT_PROFILES_FILE"):
            os.environ[k] = self.env[k]
        self.host_a = host_a

    def prefix(self, spec: NodeSpec) -> tuple[str, ...]:
        """Host A's nodes run in its namespace."""
        return ("ip", "netns", "exec", self.host_a) if spec.executable in HOST_A_NODES else ()


def _inside(args: argparse.Namespace) -> int:
    """One run, printed as JSON: on loopback, or (``--host-a``) as host B of the link."""
    opts = RunOptions(mode=args.mode, duration=args.duration, out=args.out, timeout=args.timeout)
    if args.host_a:
        runner: Runner = LinkRunner(opts, host_a=args.host_a, profile=Path(args.profile))
    else:
        runner = Runner(opts)
    sys.stdout.write(json.dumps(runner.run(), default=str) + "\n")
    return 0


def run_one(
    *,
    mode: str,
    duration: float,
    out: Path,
    timeout: float = 240.0,
    hosts: TwoHosts | None = None,
    profile: Path | None = None,
) -> dict[str, Any]:
    """Run one mode as a separate process (host B of ``hosts``, or on loopback); its summary."""
    cmd = [sys.executable, "-m", "vibrogyro_ros.bench.link", "inside", "--mode", mode]
    cmd += ["--duration", repr(duration), "--out", str(out), "--timeout", repr(timeout)]
    if hosts is not None:
        assert profile is not None
        cmd = [*hosts.exec_in(hosts.b), *cmd, "--host-a", hosts.a, "--profile", str(profile)]
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout + 60, check=False)
    if done.returncode != 0:
        raise RuntimeError(f"the run failed ({done.returncode}):\n{done.stderr[-3000:]}")
    summary: dict[str, Any] = json.loads(done.stdout.strip().splitlines()[-1])
    return summary


def recorded(path: Path) -> dict[str, list[tuple[int, bytes]]]:
    """``{topic: [(log time, CDR bytes), ...]}`` of a recording, in log-time order."""
    from mcap.reader import make_reader

    out: dict[str, list[tuple[int, bytes]]] = {}
    with path.open("rb") as f:
        for _, channel, message in make_reader(f).iter_messages(log_time_order=True):
            out.setdefault(channel.topic, []).append((message.log_time, bytes(message.data)))
    return out


def compare(loopback: Path, link: Path) -> dict[str, Any]:
    """Per topic: messages in each recording and whether they are the same, byte for byte."""
    a, b = recorded(loopback), recorded(link)
    return {
        topic: {
            "loopback": len(a.get(topic, [])),
            "link": len(b.get(topic, [])),
            "identical": a.get(topic) == b.get(topic),
        }
        for topic in sorted(set(a) | set(b))
    }


def bench(*, mode: str, duration: float, loss: float, delay: float) -> dict[str, Any]:
    """Run ``mode`` on loopback, then across the link; the figures beside each other."""
    with tempfile.TemporaryDirectory(prefix="vibrogyro-link-") as tmp:
        d = Path(tmp)
        local = run_one(mode=mode, duration=duration, out=d / "loopback.mcap")
        with TwoHosts(loss=loss, delay=delay) as hosts:
            profile = write_lan_profile(INTERFACE, d / "fastdds_lan.xml")
            remote = run_one(
                mode=mode, duration=duration, out=d / "link.mcap", hosts=hosts, profile=profile
            )
        topics = compare(d / "loopback.mcap", d / "link.mcap")
    keys = ("real_time_factor", "wall_time", "samples", "dropped_batches", "imu_latency_median_s")
    return {
        "mode": mode,
        "sim_time": duration,
        "link": {"loss": loss, "delay_s": delay, "wire": hosts.wire_counts},
        "loopback": {k: local.get(k) for k in keys},
        "across_link": {k: remote.get(k) for k in keys},
        "topics": topics,
    }


def main(argv: list[str] | None = None) -> int:
    """``python -m vibrogyro_ros.bench.link [--mode M --duration S --loss P --delay S]``."""
    p = argparse.ArgumentParser(prog="python -m vibrogyro_ros.bench.link", description=__doc__)
    sub = p.add_subparsers(dest="command")
    inside = sub.add_parser("inside", help="(internal) one run as JSON")
    inside.add_argument("--mode", default="rate")
    inside.add_argument("--duration", type=float, required=True)
    inside.add_argument("--out", required=True)
    inside.add_argument("--timeout", type=float, default=240.0)
    inside.add_argument("--host-a", default=None)
    inside.add_argument("--profile", default=None)
    p.add_argument("--mode", default="rate")
    p.add_argument("--duration", type=float, default=10.0, help="simulated seconds (10)")
    p.add_argument("--loss", type=float, default=0.02, help="frame loss per direction (0.02)")
    p.add_argument("--delay", type=float, default=0.02, help="one-way delay, s (0.02)")
    args = p.parse_args(argv)
    if args.command == "inside":
        return _inside(args)
    why = can_make_namespaces()
    if why is not None:
        sys.stderr.write(f"link: error: {why}\n")
        return 2
    result = bench(mode=args.mode, duration=args.duration, loss=args.loss, delay=args.delay)
    sys.stdout.write(json.dumps(result, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
