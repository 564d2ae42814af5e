"""Benchmarks of the simulator pipeline: sim_node → estimator_node over DDS, and its stream.

:func:`run_pipeline` (``vibrogyro bench pipeline``) runs sim_node and estimator_node in
separate processes over DDS at ωn = 2π·10 kHz, 32 samples per period, every sample on
``mass_state_batch``, and reports the real-time factor, samples delivered, batches dropped
and the Imu latency. :func:`stream_bench` (part of ``vibrogyro noise --bench``) measures
sim_node's simulator stream with every noise source on against none, in one process.
"""

from __future__ import annotations

import math
import os
import time
from dataclasses import replace
from typing import TYPE_CHECKING, Any

import numpy as np

from vibrogyro_ros.core.config import SimConfig, sim_noise_parameters
from vibrogyro_ros.core.noise import bench_sources
from vibrogyro_ros.core.sim_stream import SimCore

if TYPE_CHECKING:
    from vibrogyro_ros.runner import RunOptions

#: Benchmark resonator: ωn = 2π·10 kHz (a real device's order, paper's remark).
BENCH_OMEGA_N = 2.0 * math.pi * 1.0e4
BENCH_SAMPLES_PER_PERIOD = 32
#: The real-time factor the pipeline benchmark is to reach.
TARGET_REAL_TIME_FACTOR = 10.0


def pipeline_options(
    *, duration: float, batch_samples: int, decimation: int, omega_z: float, timeout: float
) -> RunOptions:
    """RunOptions of the pipeline benchmark (no profile node: a constant rate parameter)."""
    from vibrogyro_ros.runner import RunOptions

    w = BENCH_OMEGA_N
    shared = {
        "omega_n": w,
        "samples_per_period": BENCH_SAMPLES_PER_PERIOD,
        "decimation": decimation,
        "eps": 0.0,
    }
    sim = dict(shared)
    sim.update(
        batch_samples=batch_samples,
        rate_source="parameter",
        omega_z=omega_z,
        # elliptic start (b/a = 1/2): x² + y² never vanishes
        initial_state=[1e-6, 0.0, 0.0, 0.5 * w * 1e-6],
    )
    est = dict(shared)
    est["omega_z0"] = omega_z
    return RunOptions(
        mode="rate",
        duration=duration,
        overrides={"sim_node": sim, "estimator_node": est},
        without=("profile_node",),
        timeout=timeout,
    )


def pipeline_report(
    summary: dict[str, Any], *, batch_samples: int, decimation: int
) -> dict[str, Any]:
    """The benchmark's JSON object from a run's summary (:func:`vibrogyro_ros.runner.run`)."""
    s = summary
    delivered = s["samples"] == s["samples_expected"] and s["missing_samples"] == 0
    rtf = s.get("real_time_factor")
    return {
        "benchmark": "pipeline",
        "omega_n_hz": BENCH_OMEGA_N / (2.0 * math.pi),
        "samples_per_period": BENCH_SAMPLES_PER_PERIOD,
        "dt": s["dt"],
        "sim_time": s["sim_time"],
        "batch_samples": batch_samples,
        "imu_decimation": decimation,
        "samples_expected": s["samples_expected"],
        "samples_received": s["samples"],
        "every_sample_delivered": delivered,
        "batches": s["batches"],
        "batches_dropped": s["dropped_batches"],
        "wall_time": s.get("wall_time"),
        "real_time_factor": rtf,
        "samples_per_second": None if rtf is None else rtf / s["dt"],
        "imu_messages": s["imu_messages"],
        "imu_latency_median_s": s.get("imu_latency_median_s"),
        "imu_latency_p99_s": s.get("imu_latency_p99_s"),
        "rate_error_max": s.get("rate_error_max"),
        "target_real_time_factor": TARGET_REAL_TIME_FACTOR,
        "target_met": bool(
            delivered and s["dropped_batches"] == 0 and (rtf or 0.0) >= TARGET_REAL_TIME_FACTOR
        ),
        "transport": "Fast DDS, reliable KEEP_ALL, SHM 32 MiB + UDPv4 127.0.0.1 "
        f"({os.environ.get('FASTDDS_DEFAULT_PROFILES_FILE', 'package profile')})",
        "cpu_count": os.cpu_count(),
        "exit_codes": s["exit_codes"],
    }


def run_pipeline(
    *,
    duration: float = 20.0,
    batch_samples: int = 32000,
    decimation: int = 32000,
    omega_z: float = 1.0,
    timeout: float = 600.0,
) -> dict[str, Any]:
    """Run the pipeline benchmark; its JSON object (RunError if the run fails)."""
    from vibrogyro_ros.runner import run

    opts = pipeline_options(
        duration=duration,
        batch_samples=batch_samples,
        decimation=decimation,
        omega_z=omega_z,
        timeout=timeout,
    )
    return pipeline_report(run(opts), batch_samples=batch_samples, decimation=decimation)


def stream_bench(
    *,
    n_samples: int = 200_000,
    repeats: int = 7,
    batch_samples: int = 320,
    omega_n: float = 2.0 * math.pi * 10e3,
    quality: float = 5000.0,
) -> dict[str, float]:
    """Throughput of :class:`SimCore` (sim_node's simulator) with all sources on vs none.

    The device and sources of :func:`vibrogyro_ros.core.noise.bench` (forced mode, constant
    Ωz = 1 rad/s), run as sim_node runs them: ``next_block`` of ``batch_samples`` samples
    (the node's default 320), each block's fixed cost included, in one thread (a worker
    for the draws, as :func:`~vibrogyro_ros.core.noise.simulate_record` has, measured no
    faster here: a block's own Python overhead, not its draws, is most of its noise cost,
    and the two threads then contend for the GIL). Medians of ``repeats`` interleaved
    runs: ``ratio_stream`` from CPU time, ``ratio_stream_wall`` from wall-clock time.
    """
    if n_samples < 1 or repeats < 1:
        raise ValueError("n_samples: and repeats must be >= 1")
    # (batch_samples is SimConfig's, checked there by name)
    eps = omega_n / quality
    amp = 1e-6
    base = SimConfig(
        mode="forced",
        omega_n=omega_n,
        eps=eps,
        samples_per_period=32,
        batch_samples=batch_samples,
        rate_source="parameter",
        omega_z=1.0,
        drive_amplitude=amp * eps * omega_n,
        initial_state=(0.0, -amp, 0.0, 0.0),
    )
    noisy = replace(base, **sim_noise_parameters(bench_sources(omega_n=omega_n)))
    blocks = max(1, n_samples // batch_samples)
    wall: dict[str, list[float]] = {"noise_free": [], "all_noise": []}
    cpu: dict[str, list[float]] = {"noise_free": [], "all_noise": []}
    for r in range(-1, repeats):  # an untimed round first (the process's cold start)
        for name, cfg in (("noise_free", base), ("all_noise", noisy)):
            core = SimCore(config=cfg)
            t0, c0 = time.perf_counter(), time.process_time()
            done = 0
            for _ in range(blocks):
                blk = core.next_block()
                done += 0 if blk is None else blk.t.shape[0]
            c1, t1 = time.process_time(), time.perf_counter()
            if r >= 0:
                wall[name].append(done / max(t1 - t0, 1e-9))
                cpu[name].append(done / max(c1 - c0, 1e-9))
    out: dict[str, float] = {}
    for name, values in cpu.items():
        out[f"stream_{name}_samples_per_cpu_s"] = float(np.median(values))
        out[f"stream_{name}_samples_per_s"] = float(np.median(wall[name]))
    out["ratio_stream"] = (
        out["stream_all_noise_samples_per_cpu_s"] / out["stream_noise_free_samples_per_cpu_s"]
    )
    out["ratio_stream_wall"] = (
        out["stream_all_noise_samples_per_s"] / out["stream_noise_free_samples_per_s"]
    )
    out["stream_batch_samples"] = float(batch_samples)
    return out
