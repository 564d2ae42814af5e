"""The run's node processes: the loopback DDS environment and one child per node.

Every child runs ``python -m vibrogyro_ros.nodes.<node>`` with DDS confined to loopback
(:func:`loopback_env`), its output in a log file, and gets SIGINT when the runner dies
(Linux ``PR_SET_PDEATHSIG``), so no node outlives a killed run.
"""

from __future__ import annotations

import ctypes
import os
import random
import signal
import subprocess
import sys
from pathlib import Path

from vibrogyro_ros.contract import NodeSpec
from vibrogyro_ros.runner.options import CONFIG_DIR

FASTDDS_PROFILE = CONFIG_DIR / "fastdds_localhost.xml"
#: Discovery range of every run: the middleware's (the profile's) settings, nothing added.
DISCOVERY_RANGE = "SYSTEM_DEFAULT"


def loopback_env(base: dict[str, str] | None = None) -> dict[str, str]:
    """Environment with DDS confined to loopback, whatever the caller's shell had.

    The package's Fast DDS profile (UDPv4 on 127.0.0.1 and SHM only, unicast discovery on
    127.0.0.1) with discovery range SYSTEM_DEFAULT, so that the profile alone sets the
    transports (LOCALHOST would add rmw's own UDPv4 transport, bound to every interface:
    see the profile's comment), always: the runner starts a private node set, and a shell's
    SUBNET or other profile must not take its traffic off the machine. A domain id already
    set is kept.
    """
    if not FASTDDS_PROFILE.is_file():
        # without it Fast DDS falls back to multicast on every interface: never run so
        raise FileNotFoundError(f"Fast DDS profile {FASTDDS_PROFILE} is missing")
    env = dict(os.environ if base is None else base)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = DISCOVERY_RANGE
    env["FASTDDS_DEFAULT_PROFILES_FILE"] = str(FASTDDS_PROFILE)
    env.setdefault("ROS_DOMAIN_ID", str(random.SystemRandom().randint(1, 100)))
    env.setdefault("AMENT_PREFIX_PATH", sys.prefix)
    # children print their logs unbuffered into the run's log files
    env.setdefault("PYTHONUNBUFFERED", "1")
    return env


# resolved here, in the parent: between fork and exec the child only makes this one call
_PRCTL = ctypes.CDLL(None).prctl if sys.platform.startswith("linux") else None
_PR_SET_PDEATHSIG = 1


def _die_with_parent() -> None:
    """In the child: get SIGINT when the runner dies, so no node outlives a killed run."""
    if _PRCTL is not None:
        _PRCTL(_PR_SET_PDEATHSIG, int(signal.SIGINT))


class NodeProcess:
    """One node as a child process, its output in a log file."""

    def __init__(
        self,
        spec: NodeSpec,
        argv: list[str],
        env: dict[str, str],
        log: Path,
        prefix: tuple[str, ...] = (),
    ) -> None:
        self.spec = spec
        self.log = log
        self._fh = log.open("wb")
        self.proc = subprocess.Popen(
            # prefix: a command that runs the node elsewhere (another network namespace)
            [*prefix, sys.executable, "-m", spec.module, *argv],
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

    def failure(self) -> str:
        """What to print of a node that died: its one-line error, else its log's tail.

        The error line follows a space; a tail follows a newline.
        """
        heads = (f"{self.spec.executable}: error: ", f"{self.spec.name}: error: ")
        errors = [ln for ln in self.tail().splitlines() if ln.startswith(heads)]
        return f" {errors[-1]}" if errors else "\n" + self.tail()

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
