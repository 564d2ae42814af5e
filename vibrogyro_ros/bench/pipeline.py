"""The pipeline benchmark: sim_node → estimator_node in separate processes over DDS.

:func:`run_pipeline` (``vibrogyro bench pipeline``) runs sim_node and estimator_node in
separate processes over DDS at ωn = 2π·10 kHz, 32 samples per period, every sample on
``mass_state_batch``, and reports the real-time factor, samples delivered, batches dropped
and the Imu latency.

With ``--out FILE`` (``run_pipeline(out=...)``) the same pipeline runs twice in one
invocation: first without recording (the baseline), then with recorder_node writing every
topic, the full-rate ``mass_state_batch`` included, to FILE. The ``recording`` object
reports that run's real-time factor beside the baseline's, the recorder's sustained bytes/s
(file size over the run's wall time), the per-topic counts of the file's summary and what it
misses (nothing, or the target is not met): the recorder's back-pressure slows the run
rather than lose a message, so the real-time factor is the figure to hold to the target.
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
    *,
    duration: float,
    batch_samples: int,
    decimation: int,
    omega_z: float,
    timeout: float,
    out: str | None = None,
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
        out=out,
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


def recording_report(
    summary: dict[str, Any], baseline: dict[str, Any], *, file_bytes: int
) -> dict[str, Any]:
    """``bench pipeline --out``'s ``recording`` object: the recorded run beside the baseline."""
    rtf = summary.get("real_time_factor")
    wall = summary.get("wall_time") or 0.0
    missing = summary.get("recording_missing", {"recording": "not checked"})
    kept = not missing and summary["samples"] == summary["samples_expected"]
    return {
        "file": summary.get("recording"),
        "file_bytes": file_bytes,
        "real_time_factor": rtf,
        "real_time_factor_without_recording": baseline.get("real_time_factor"),
        "recorder_bytes_per_s": file_bytes / wall if wall > 0.0 else None,
        "batch_bytes_per_sim_s": 7 * 8 / summary["dt"],
        "recorded": summary.get("recorded", {}),
        "missing": missing,
        "every_message_kept": kept,
        "target_real_time_factor": TARGET_REAL_TIME_FACTOR,
        "target_met": bool(kept and (rtf or 0.0) >= TARGET_REAL_TIME_FACTOR),
        "exit_codes": summary["exit_codes"],
    }


def run_pipeline(
    *,
    duration: float = 20.0,
    batch_samples: int = 32000,
    decimation: int = 32000,
    omega_z: float = 1.0,
    timeout: float = 600.0,
    out: str | None = None,
) -> dict[str, Any]:
    """Run the pipeline benchmark; its JSON object (RunError if the run fails).

    With ``out``, a second run records to it (module docstring): key ``recording``.
    """
    from vibrogyro_ros.runner import run

    kw = {
        "duration": duration,
        "batch_samples": batch_samples,
        "decimation": decimation,
        "omega_z": omega_z,
        "timeout": timeout,
    }
    base = run(pipeline_options(**kw))
    report = pipeline_report(base, batch_samples=batch_samples, decimation=decimation)
    if out is not None:
        rec = run(pipeline_options(**kw, out=out))
        size = os.path.getsize(out) if os.path.exists(out) else 0
        report["recording"] = recording_report(rec, base, file_bytes=size)
    return report
