"""The flood benchmark: a rate run's real-time factor with and without a flood of bad knots.

``vibrogyro bench flood`` runs ``vibrogyro run --mode rate`` twice, alternately when
repeated: once clean, once while a second process (a rogue participant on the same domain,
:func:`flood_main`) publishes ``--rate`` bad knots a second on ``angular_rate_profile``:
non-finite values, stamps far ahead and, once the simulation runs, stamps at t = 0. The
profile contract refuses every one (they come from a second publisher, or are bad on their
own) and counts it; the JSON gives both real-time factors, their ratio (the target: at least
0.9, a flood costs at most 10 %), the knots refused per reason and the flood's rate as
sim_node counted it.

Run as ``python -m vibrogyro_ros.bench.flood --publish RATE`` it is the flood itself.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import signal
import statistics
import subprocess
import sys
import time
from typing import Any

#: The contract's target: the flooded run keeps at least this share of the clean run's speed.
TARGET_RATIO = 0.9
#: Knots a flood publishes per burst interval (s): bursts keep the publisher's own cost low.
BURST_S = 0.01


def add_arguments(parser: Any) -> None:
    """Options of ``vibrogyro bench flood``."""
    parser.add_argument("--duration", type=float, default=60.0, help="simulated seconds (60)")
    parser.add_argument("--rate", type=float, default=2000.0, help="bad knots per second (2000)")
    parser.add_argument("--repeats", type=int, default=1, help="run pairs; medians reported (1)")
    parser.add_argument("--timeout", type=float, default=600.0, help="wall-clock limit, s (600)")


def _cpu_seconds(pid: int) -> float | None:
    """CPU time (user + system, s) of a running process so far (None off Linux)."""
    try:
        with open(f"/proc/{pid}/stat", encoding="ascii") as fh:
            fields = fh.read().rsplit(")", 1)[1].split()
    except OSError:
        return None
    # fields 14 and 15 of proc(5), counted after the command name
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def _one(duration: float, rate: float, timeout: float) -> dict[str, Any]:
    """One rate run; with ``rate`` > 0 under a flood from a separate process."""
    from vibrogyro_ros.runner import Runner, RunOptions

    class CpuRunner(Runner):
        """A runner that reads its nodes' CPU time once the run is complete, before stopping."""

        cpu: dict[str, float | None]

        def _summary(self, *args: Any, **kwargs: Any) -> dict[str, Any]:
            self.cpu = {p.spec.name: _cpu_seconds(p.proc.pid) for p in self.procs}
            return super()._summary(*args, **kwargs)

    runner = CpuRunner(RunOptions(mode="rate", duration=duration, timeout=timeout))
    flood = None
    if rate > 0.0:
        flood = subprocess.Popen(
            [sys.executable, "-m", "vibrogyro_ros.bench.flood", "--publish", repr(rate)],
            env=runner.env,  # the run's domain and loopback set-up
            stdin=subprocess.DEVNULL,
            stdout=subprocess.PIPE,
        )
    sent: dict[str, float] = {}
    try:
        s = runner.run()
    finally:
        if flood is not None:
            flood.send_signal(signal.SIGINT)
            try:
                out, _ = flood.communicate(timeout=15.0)
                sent = json.loads(out or b"{}")
            except subprocess.TimeoutExpired:
                flood.kill()
                flood.wait()
    refused = s.get("knots_refused", {})
    wall = s.get("wall_time") or math.nan
    return {
        "real_time_factor": s["real_time_factor"],
        "wall_time": wall,
        "rate_error_rms": s.get("rate_error_rms"),
        "dropped_batches": s["dropped_batches"],
        "knots_refused": refused,
        "knots_refused_per_s": sum(refused.values()) / max(s["wall_time_total"], 1e-9),
        "cpu_s": runner.cpu,
        "flood_sent": sent.get("sent", 0),
        "flood_rate_sent": sent.get("rate", 0.0),
    }


def run(args: Any) -> dict[str, Any]:
    """The benchmark's JSON object."""
    duration, rate = float(args.duration), float(args.rate)
    if not (math.isfinite(duration) and duration > 0.0 and math.isfinite(rate) and rate > 0.0):
        raise ValueError("--duration and --rate must be > 0")
    if args.repeats < 1:
        raise ValueError("--repeats must be >= 1")
    from vibrogyro_ros.cli.common import CliError
    from vibrogyro_ros.runner import RunError

    clean, flooded = [], []
    try:
        for _ in range(args.repeats):
            clean.append(_one(duration, 0.0, args.timeout))
            flooded.append(_one(duration, rate, args.timeout))
    except RunError as exc:
        raise CliError(f"bench flood: {exc}") from None
    rtf_clean = statistics.median(r["real_time_factor"] for r in clean)
    rtf_flood = statistics.median(r["real_time_factor"] for r in flooded)
    ratio = rtf_flood / rtf_clean
    # sim_node's own cost of the flood, whatever the machine's load: its extra CPU time per
    # knot refused (DDS reception included), against the clean runs
    extra = [
        (f["cpu_s"]["sim_node"] - c["cpu_s"]["sim_node"]) / max(sum(f["knots_refused"].values()), 1)
        for c, f in zip(clean, flooded, strict=True)
        if f["cpu_s"].get("sim_node") is not None and c["cpu_s"].get("sim_node") is not None
    ]
    return {
        "benchmark": "flood",
        "mode": "rate",
        "sim_time": duration,
        "flood_rate_requested": rate,
        "real_time_factor_clean": rtf_clean,
        "real_time_factor_flood": rtf_flood,
        "ratio": ratio,
        "target_ratio": TARGET_RATIO,
        "target_met": bool(ratio >= TARGET_RATIO),
        "sim_node_cpu_per_refused_knot_us": 1e6 * statistics.median(extra) if extra else None,
        "clean_runs": clean,
        "flood_runs": flooded,
        "cpu_count": os.cpu_count(),
        "load_avg_1min": os.getloadavg()[0],
    }


def flood_main(argv: list[str] | None = None) -> int:
    """The flood: publish ``--publish`` bad knots a second until SIGINT (a rogue participant)."""
    import rclpy
    from geometry_msgs.msg import Vector3Stamped
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rosgraph_msgs.msg import Clock

    from vibrogyro_ros import contract as ct
    from vibrogyro_ros import conversions as cv
    from vibrogyro_ros.nodes.common import qos_profile

    p = argparse.ArgumentParser(prog="flood")
    p.add_argument("--publish", type=float, required=True)
    rate = p.parse_args(argv).publish
    ctx = Context()
    rclpy.init(context=ctx, args=[])
    node = rclpy.create_node("knot_flood", context=ctx)
    pub = node.create_publisher(
        Vector3Stamped, ct.ANGULAR_RATE_PROFILE.name, qos_profile(ct.ANGULAR_RATE_PROFILE.qos)
    )
    ticked: list[float] = []
    node.create_subscription(
        Clock, ct.CLOCK_TOPIC.name, lambda m: ticked.append(1.0), qos_profile(ct.CLOCK_FOLLOWER)
    )
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    stop: list[int] = []
    signal.signal(signal.SIGINT, lambda *_: stop.append(1))
    # bad on their own: a NaN rate, a stamp far ahead; at t = 0 only once the simulation
    # follows the profile (earlier, a valid t = 0 knot would be the first accepted)
    msgs = [cv.rate_msg(1.0, (0.0, 0.0, math.nan)), cv.rate_msg(5.0e5, (0.0, 0.0, 300.0))]
    zero = cv.rate_msg(0.0, (0.0, 0.0, 1.0))
    per_burst = max(1, round(rate * BURST_S))
    sent = 0
    while not stop and pub.get_subscription_count() < 1:
        ex.spin_once(timeout_sec=0.01)
    t0 = time.monotonic()
    while not stop:
        kinds = [*msgs, zero] if ticked else msgs
        for _ in range(per_burst):
            pub.publish(kinds[sent % len(kinds)])
            sent += 1
        ex.spin_once(timeout_sec=0.0)
        wait = t0 + sent / rate - time.monotonic()
        if wait > 0.0:
            time.sleep(wait)
    wall = time.monotonic() - t0
    node.destroy_node()
    ctx.try_shutdown()
    sys.stdout.write(json.dumps({"sent": sent, "rate": sent / max(wall, 1e-9)}) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(flood_main())
