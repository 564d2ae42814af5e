"""The pipeline benchmark: sim_node → estimator_node in separate processes over DDS.

:func:`run_pipeline` (``vibrogyro bench pipeline``) runs sim_node and estimator_node in
separate processes over DDS at ωn = 2π·10 kHz, 32 samples per period, every sample on
``mass_state_batch``, and reports the real-time factor, samples delivered, batches dropped
and the Imu latency.
"""

from __future__ import annotations

import math
import os
from typing import TYPE_CHECKING, Any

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
