"""``vibrogyro bench mcap``: recording and analysis throughput, peak memory of each.

A synthetic run at ωn = 2π·10 kHz (8 samples per period: an 80 kHz integration grid, the
coarsest the propagator accepts) is generated in-process with real serialized messages:
``mass_state_batch`` every 800 samples (100 batches/s, 44.8 kB each), ``imu``,
``imu_truth`` and ``mass_state`` at 1 kHz, ``/clock`` per batch. The motion is an ellipse
precessing at the true rate; ``imu`` is the truth plus white noise.

Measured, each in a fresh subprocess so that its peak RSS is its own:

* ``record_<compression>``: time spent inside :meth:`RecordingWriter.write` (what the
  recorder node does per message: stamp parsing, chunking, compression, file I/O) for the
  whole ``duration`` (uncompressed) and for ``record_seconds`` (zstd, lz4); messages/s,
  MB/s, simulated seconds per wall second, and that rate over the pipeline's message rate;
* ``record_full_rate``: the pipeline benchmark's own stream (ωn = 2π·10 kHz, 32 samples
  per period: 320 000 samples/s, batches of 32 000 samples, 1.79 MB each, 17.9 MB per
  simulated second) written for ``full_rate_seconds`` through :meth:`RecordingWriter.write`,
  with 10 Hz ``imu``/``imu_truth``/``mass_state`` and ``/clock``: the writer's sustained
  bytes/s and the real-time factor it alone could hold (target >= 10, what the recorder
  needs beside the pipeline; ``bench pipeline --out`` measures it over DDS);
* ``analyze_long`` / ``analyze_short``: :func:`vibrogyro_ros.analysis.analyze_file` on the
  full recording and on a ``record_seconds`` one — samples/s, the fraction of the run's
  duration it takes, and peak RSS (equal peaks show the memory does not grow with length).
"""

from __future__ import annotations

import math
import multiprocessing as mp
import os
import resource
import shutil
import struct
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

OMEGA_N = 2.0 * math.pi * 1.0e4
SAMPLES_PER_PERIOD = 8
BATCH = 800
DECIMATION = 80
RATE = 0.5  # rad/s, true base rate
NOISE = 1.0e-3  # rad/s, white rate noise of the synthetic estimate


class _ImuEncoder:
    """Serialized ``sensor_msgs/Imu`` from one rclpy-serialized template, fields patched.

    The layout is fixed once the frame id is fixed, so patching the numbers of a real
    serialization gives the exact bytes ``serialize_message`` would (see the bench test).
    """

    def __init__(self, frame_id: str) -> None:
        from rclpy.serialization import serialize_message

        from vibrogyro_ros import conversions as cv

        msg = cv.imu_truth_msg(t=0.0, omega=(0.0, 0.0, 0.0), phi=0.0, frame_id=frame_id)
        self.template = bytes(serialize_message(msg))
        pad = 4 + 8 + 4 + len(frame_id) + 1
        self.q_off = pad + (-(pad - 4) % 8)
        self.w_off = self.q_off + 32 + 72

    def encode(self, stamp_ns: int, yaw: float, rate: float) -> bytes:
        b = bytearray(self.template)
        struct.pack_into("<iI", b, 4, stamp_ns // 1_000_000_000, stamp_ns % 1_000_000_000)
        struct.pack_into("<4d", b, self.q_off, 0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2))
        struct.pack_into("<3d", b, self.w_off, 0.0, 0.0, rate)
        return bytes(b)


def _messages(seconds: float, seed: int, spp: int) -> Iterator[tuple[str, bytes, int]]:
    """Yield ``(topic, bytes, stamp_ns)`` of the synthetic run, in publication order."""
    from rclpy.serialization import serialize_message

    from vibrogyro_ros import conversions as cv

    rng = np.random.default_rng(seed)
    enc = _ImuEncoder("gyro_link")
    dt = 2.0 * math.pi / OMEGA_N / spp
    n_batches = round(seconds / (BATCH * dt))
    k = np.arange(BATCH)
    for j in range(n_batches):
        t = (j * BATCH + k) * dt
        th = -RATE * t
        c, s = np.cos(OMEGA_N * t), np.sin(OMEGA_N * t)
        a, b = 1e-6, 2e-7
        x = a * c * np.cos(th) - b * s * np.sin(th)
        y = a * c * np.sin(th) + b * s * np.cos(th)
        state = np.column_stack([x, y, np.gradient(x, dt), np.gradient(y, dt)])
        yield "/mass_state_batch", bytes(serialize_message(cv.batch_msg(t, state))), 0
        yield "/clock", bytes(serialize_message(cv.clock_msg(float(t[-1])))), 0
        for i in range(DECIMATION // 2, BATCH, DECIMATION):
            ti = float(t[i])
            ns = cv.seconds_to_ns(ti)
            yield "/imu_truth", enc.encode(ns, RATE * ti, RATE), ns
            est = RATE + NOISE * float(rng.standard_normal())
            yield "/imu", enc.encode(ns, RATE * ti + 1e-5, est), ns
            js = cv.joint_state_msg(ti, state[i], (0.0, 0.0))
            yield "/mass_state", bytes(serialize_message(js)), ns


_TOPICS = {
    "/mass_state_batch": "std_msgs/msg/Float64MultiArray",
    "/clock": "rosgraph_msgs/msg/Clock",
    "/imu_truth": "sensor_msgs/msg/Imu",
    "/imu": "sensor_msgs/msg/Imu",
    "/mass_state": "sensor_msgs/msg/JointState",
}


def _peak_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def _record(path: str, seconds: float, compression: str, spp: int) -> dict[str, Any]:
    from vibrogyro_ros.mcap_io.writer import RecordingWriter, WriterOptions

    config = {
        "sim_node": {"ros__parameters": {"omega_n": OMEGA_N, "samples_per_period": spp}},
        "bench": True,
    }
    spent = 0.0
    n = 0
    nbytes = 0
    w = RecordingWriter(path, options=WriterOptions(compression=compression), config=config)
    for topic, type_name in _TOPICS.items():
        w.add_channel(topic, type_name)
    clock = time.perf_counter
    for topic, data, _stamp in _messages(seconds, seed=1, spp=spp):
        t0 = clock()
        w.write(topic, data)
        spent += clock() - t0
        n += 1
        nbytes += len(data)
    t0 = clock()
    w.close()
    spent += clock() - t0
    size = os.path.getsize(path)
    per_sim_s = n / seconds
    return {
        "compression": compression,
        "sim_seconds": seconds,
        "messages": n,
        "payload_MB": nbytes / 1e6,
        "file_MB": size / 1e6,
        "write_seconds": spent,
        "msgs_per_s": n / spent,
        "payload_MB_per_s": nbytes / 1e6 / spent,
        "sim_seconds_per_wall_s": seconds / spent,
        "pipeline_msgs_per_sim_s": per_sim_s,
        "peak_rss_MB": _peak_mb(),
    }


#: The full-rate stream of ``record_full_rate`` (the pipeline benchmark's).
FULL_RATE_SPP = 32
FULL_RATE_BATCH = 32000
#: Real-time factor the recorder is to hold on the full-rate stream.
FULL_RATE_TARGET = 10.0


def _record_full_rate(path: str, seconds: float) -> dict[str, Any]:
    from rclpy.serialization import serialize_message

    from vibrogyro_ros import batch_codec
    from vibrogyro_ros import conversions as cv
    from vibrogyro_ros.mcap_io.writer import RecordingWriter, WriterOptions

    dt = 2.0 * math.pi / OMEGA_N / FULL_RATE_SPP
    n_batches = max(1, round(seconds / (FULL_RATE_BATCH * dt)))
    rng = np.random.default_rng(2)
    state = 1e-6 * rng.standard_normal((FULL_RATE_BATCH, 4))
    force = np.zeros((FULL_RATE_BATCH, 2))
    k = np.arange(FULL_RATE_BATCH)
    enc = _ImuEncoder("gyro_link")
    w = RecordingWriter(path, options=WriterOptions(), config={"bench": "full_rate"})
    for topic, type_name in _TOPICS.items():
        w.add_channel(topic, type_name)
    clock = time.perf_counter
    spent, n, nbytes = 0.0, 0, 0
    for j in range(n_batches):
        t = (j * FULL_RATE_BATCH + k) * dt
        # the bytes sim_node publishes: built outside the timed part, as a subscription
        # delivers them
        msgs = [
            ("/mass_state_batch", bytes(batch_codec.encode(t, state, force))),
            ("/clock", bytes(serialize_message(cv.clock_msg(float(t[-1]))))),
        ]
        ns = cv.seconds_to_ns(float(t[0]))
        msgs += [("/imu_truth", enc.encode(ns, 0.0, RATE)), ("/imu", enc.encode(ns, 0.0, RATE))]
        msgs.append(
            (
                "/mass_state",
                bytes(serialize_message(cv.joint_state_msg(t[0], state[0], (0.0, 0.0)))),
            )
        )
        t0 = clock()
        for topic, data in msgs:
            w.write(topic, data)
        spent += clock() - t0
        n += len(msgs)
        nbytes += sum(len(d) for _, d in msgs)
    before_close = spent
    t0 = clock()
    w.close()  # the last chunk, the summary and the file's fsync: the disk's part
    spent += clock() - t0
    sim = n_batches * FULL_RATE_BATCH * dt
    return {
        "sim_seconds": sim,
        "samples_per_period": FULL_RATE_SPP,
        "batch_samples": FULL_RATE_BATCH,
        "messages": n,
        "payload_MB": nbytes / 1e6,
        "file_MB": os.path.getsize(path) / 1e6,
        "write_seconds": spent,
        "bytes_per_s": nbytes / spent,
        "bytes_per_s_before_close": nbytes / before_close,
        "close_seconds": spent - before_close,
        "stream_bytes_per_sim_s": nbytes / sim,
        "real_time_factor": sim / spent,
        "target_real_time_factor": FULL_RATE_TARGET,
        "target_met": sim / spent >= FULL_RATE_TARGET,
        "peak_rss_MB": _peak_mb(),
    }


def _analyze(path: str, duration: float) -> dict[str, Any]:
    from vibrogyro_ros.analysis import analyze_file

    t0 = time.perf_counter()
    res = analyze_file(path)
    spent = time.perf_counter() - t0
    c = res.summary["counts"]
    samples = c["imu"] + c["imu_truth"]
    return {
        "sim_seconds": duration,
        "file_MB": os.path.getsize(path) / 1e6,
        "seconds": spent,
        "imu_samples": samples,
        "samples_per_s": samples / spent,
        "file_MB_per_s": os.path.getsize(path) / 1e6 / spent,
        "fraction_of_duration": spent / duration,
        "rate_error_rms": res.summary["rate_error"]["rms"],
        "arw": (res.summary["allan"] or {}).get("arw"),
        "peak_rss_MB": _peak_mb(),
    }


def _child(q: Any, fn: str, kwargs: dict[str, Any]) -> None:
    try:
        fns = {"record": _record, "record_full_rate": _record_full_rate, "analyze": _analyze}
        q.put(("ok", fns[fn](**kwargs)))
    except Exception as exc:  # reported to the parent as the phase's result
        q.put(("error", f"{type(exc).__name__}: {exc}"))


def _in_subprocess(fn: str, **kwargs: Any) -> dict[str, Any]:
    ctx = mp.get_context("spawn")
    q = ctx.Queue()
    p = ctx.Process(target=_child, args=(q, fn, kwargs))
    p.start()
    status, value = q.get()
    p.join()
    if status != "ok":
        raise RuntimeError(f"bench {fn} failed: {value}")
    return dict(value)


def add_arguments(parser: Any) -> None:
    """Options of ``vibrogyro bench mcap``."""
    parser.add_argument("--duration", type=float, default=600.0, help="simulated seconds (600)")
    parser.add_argument(
        "--record-seconds",
        dest="record_seconds",
        type=float,
        default=60.0,
        help="simulated seconds of the compressed recordings and the short analysis (60)",
    )
    parser.add_argument(
        "--samples-per-period",
        dest="samples_per_period",
        type=int,
        default=SAMPLES_PER_PERIOD,
        help=f"integration samples per resonance period ({SAMPLES_PER_PERIOD})",
    )
    parser.add_argument(
        "--full-rate-seconds",
        dest="full_rate_seconds",
        type=float,
        default=10.0,
        help="simulated seconds of the full-rate 10 kHz recording (10: 179 MB)",
    )
    parser.add_argument("--out-dir", dest="out_dir", default=None, help="where to write files")
    parser.add_argument("--keep", action="store_true", help="keep the generated recordings")


def run(args: Any) -> dict[str, Any]:
    """Run the benchmark (``args``: ``duration``, ``record_seconds``, ``out_dir``, ``keep``).

    Returns the JSON-ready result (see the module docstring).
    """
    duration = float(getattr(args, "duration", None) or 600.0)
    short = float(getattr(args, "record_seconds", None) or 60.0)
    short = min(short, duration)
    if not (math.isfinite(duration) and duration > 0.0):
        raise ValueError(f"duration: must be > 0, got {duration!r}")
    out_dir = getattr(args, "out_dir", None)
    tmp = Path(out_dir) if out_dir else Path(tempfile.mkdtemp(prefix="vibrogyro_bench_"))
    tmp.mkdir(parents=True, exist_ok=True)
    keep = bool(getattr(args, "keep", False))
    spp = int(getattr(args, "samples_per_period", None) or SAMPLES_PER_PERIOD)
    if spp < 8:
        raise ValueError(f"samples_per_period: must be >= 8, got {spp!r}")
    try:
        long_path = str(tmp / "bench_long.mcap")
        result: dict[str, Any] = {
            "benchmark": "mcap",
            "omega_n": OMEGA_N,
            "sample_rate_hz": OMEGA_N / (2 * math.pi) * spp,
            "batch_samples": BATCH,
            "imu_rate_hz": OMEGA_N / (2 * math.pi) * spp / DECIMATION,
            "duration_s": duration,
        }
        result["record_none"] = _in_subprocess(
            "record", path=long_path, seconds=duration, compression="none", spp=spp
        )
        for comp in ("zstd", "lz4"):
            result[f"record_{comp}"] = _in_subprocess(
                "record",
                path=str(tmp / f"bench_{comp}.mcap"),
                seconds=short,
                compression=comp,
                spp=spp,
            )
        full = float(getattr(args, "full_rate_seconds", None) or 10.0)
        if not (math.isfinite(full) and full > 0.0):
            raise ValueError(f"full_rate_seconds: must be > 0, got {full!r}")
        result["record_full_rate"] = _in_subprocess(
            "record_full_rate", path=str(tmp / "bench_full_rate.mcap"), seconds=full
        )
        result["analyze_long"] = _in_subprocess("analyze", path=long_path, duration=duration)
        result["analyze_short"] = _in_subprocess(
            "analyze", path=str(tmp / "bench_zstd.mcap"), duration=short
        )
        result["files"] = str(tmp) if keep else None
        return result
    finally:
        if not keep:
            # only what the bench wrote: a user's --out-dir is never removed wholesale
            for f in tmp.glob("bench_*.mcap*"):
                f.unlink(missing_ok=True)
            if not out_dir:
                shutil.rmtree(tmp, ignore_errors=True)
