"""Reading and ``analyze`` throughput of this tree against a baseline tree, interleaved; JSON.

    python -m vibrogyro_ros.bench.mcap_read --baseline DIR [--file F.mcap] [--rounds N]

``DIR`` is the root of another checkout (its ``vibrogyro_ros`` is imported in a child process
with ``PYTHONPATH=DIR``). Without ``--file`` one ``vibrogyro bench mcap`` recording
(:mod:`vibrogyro_ros.bench.mcap`, ``--seconds`` simulated, uncompressed) is written once and
read by every variant. Each round runs every variant once, each in a fresh process:

* ``baseline``: the other tree;
* ``this``: this tree;
* ``this_rosbags_imu``: this tree with the analysis' Imu read through rosbags
  (``cdr.decode_imu``'s path) instead of the hand-written ``cdr.imu_numbers``;
* ``this_breakup_chunk``: this tree with a chunk's records read by
  ``mcap.stream_reader.breakup_chunk`` instead of the reader's own loop.

Each child reports wall and CPU seconds of a full ``McapStream`` pass (``read``) and of
``analysis.analyze_file`` (``analyze``). The summary gives, per variant, the lowest CPU time
over the rounds (the least disturbed by other load) and its ratio of the baseline's
throughput (> 1: faster than the baseline).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

_CHILD = r"""
import json, sys, time
variant, path = sys.argv[1], sys.argv[2]
from vibrogyro_ros.analysis import analyze_file
from vibrogyro_ros.mcap_io import reader
if variant == "this_rosbags_imu":
    import math
    from vibrogyro_ros.mcap_io import cdr

    def imu_numbers(raw):
        m = cdr.deserialize(raw, "sensor_msgs/msg/Imu")
        q = m.orientation
        yaw = math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))
        st = m.header.stamp
        return (st.sec * 10**9 + st.nanosec, float(m.angular_velocity.z), yaw,
                float(m.orientation_covariance[0]), float(m.angular_velocity_covariance[0]))

    cdr.imu_numbers = imu_numbers
elif variant == "this_breakup_chunk":
    from mcap.records import Chunk, Message
    from mcap.stream_reader import breakup_chunk

    def _chunk(self, body, off, wanted):
        c = reader._parse(Chunk.read, body, self._at("chunk", off))
        plain = reader._decompress(c.compression, c.data, c.uncompressed_size, self.path, off)
        c.data, c.compression = plain, ""
        out = []
        for r in breakup_chunk(c, validate_crc=True):
            if isinstance(r, Message):
                ch = self.channels[r.channel_id]
                if wanted(r.channel_id):
                    out.append(reader.Message(ch, self.schemas.get(ch.schema_id), r.log_time,
                                              r.publish_time, r.sequence, r.data))
            elif hasattr(r, "topic"):
                self.channels[r.id] = r
            else:
                self.schemas[r.id] = r
        self.chunk_count += 1
        return out

    reader.McapStream._chunk = _chunk
out = {}
w0, c0 = time.perf_counter(), time.process_time()
n = nbytes = 0
with reader.McapStream(path) as s:
    for m in s.messages():
        n += 1
        nbytes += len(m.data)
out["read"] = {"wall_s": time.perf_counter() - w0, "cpu_s": time.process_time() - c0,
               "messages": n, "payload_bytes": nbytes}
w0, c0 = time.perf_counter(), time.process_time()
res = analyze_file(path)
c = res.summary["counts"]
out["analyze"] = {"wall_s": time.perf_counter() - w0, "cpu_s": time.process_time() - c0,
                  "imu_samples": c["imu"] + c["imu_truth"],
                  "rate_error_rms": res.summary["rate_error"]["rms"]}
print(json.dumps(out))
"""

VARIANTS = ("baseline", "this", "this_rosbags_imu", "this_breakup_chunk")


def _tree() -> Path:
    return Path(__file__).resolve().parents[2]


def _env(root: Path) -> dict[str, str]:
    here = str(_tree())
    rest = [p for p in os.environ.get("PYTHONPATH", "").split(os.pathsep) if p and p != here]
    return {**os.environ, "PYTHONPATH": os.pathsep.join([str(root), *rest])}


def _child(variant: str, root: Path, path: Path) -> dict[str, Any]:
    proc = subprocess.run(
        [sys.executable, "-c", _CHILD, variant, str(path)],
        env=_env(root),
        capture_output=True,
        text=True,
        check=False,
    )
    if proc.returncode != 0:
        tail = (proc.stderr.strip().splitlines() or ["?"])[-1]
        raise RuntimeError(f"{variant}: child failed: {tail}")
    return dict(json.loads(proc.stdout))


def measure(path: Path, baseline: Path | None, rounds: int) -> dict[str, Any]:
    """Run every variant ``rounds`` times, interleaved; the per-round figures and a summary."""
    variants = [v for v in VARIANTS if baseline is not None or v != "baseline"]
    runs: dict[str, list[dict[str, Any]]] = {v: [] for v in variants}
    for _ in range(rounds):
        for v in variants:
            root = baseline if v == "baseline" and baseline is not None else _tree()
            runs[v].append(_child(v, root, path))
    summary: dict[str, Any] = {}
    for v in variants:
        s: dict[str, Any] = {}
        for phase, unit in (("read", "messages"), ("analyze", "imu_samples")):
            best = min(r[phase]["cpu_s"] for r in runs[v])
            s[phase] = {
                "best_cpu_s": best,
                "best_wall_s": min(r[phase]["wall_s"] for r in runs[v]),
                f"{unit}_per_cpu_s": runs[v][0][phase][unit] / best,
            }
        summary[v] = s
    if "baseline" in summary:
        for v in variants:
            for phase in ("read", "analyze"):
                base = summary["baseline"][phase]["best_cpu_s"]
                summary[v][phase]["throughput_vs_baseline"] = base / summary[v][phase]["best_cpu_s"]
    return {
        "file": str(path),
        "file_MB": path.stat().st_size / 1e6,
        "rounds": rounds,
        "summary": summary,
        "runs": runs,
    }


def main(argv: list[str] | None = None) -> int:
    """Parse arguments, write the recording if needed, measure, print JSON."""
    p = argparse.ArgumentParser(prog="python -m vibrogyro_ros.bench.mcap_read")
    p.add_argument("--baseline", type=Path, default=None, help="root of the baseline tree")
    p.add_argument("--file", type=Path, default=None, help="recording to read (else written)")
    p.add_argument("--seconds", type=float, default=30.0, help="simulated seconds written (30)")
    p.add_argument("--rounds", type=int, default=5, help="interleaved rounds (5)")
    args = p.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="vibrogyro_mcap_read_") as tmp:
        path = args.file
        if path is None:
            from vibrogyro_ros.bench.mcap import SAMPLES_PER_PERIOD, _record

            path = Path(tmp) / "bench_none.mcap"
            _record(str(path), args.seconds, "none", SAMPLES_PER_PERIOD)
        json.dump(measure(path, args.baseline, args.rounds), sys.stdout, indent=2)
        print()
    return 0


if __name__ == "__main__":
    sys.exit(main())
