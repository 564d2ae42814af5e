"""The noise benchmark: the simulator's throughput with every error source on against none.

:func:`bench` runs :func:`~vibrogyro_ros.core.noise.simulate_record` with the sources of
:func:`~vibrogyro_ros.core.noise.bench_sources` and noise-free, interleaved, in the same
process; :func:`stream_bench` runs the same sources through sim_node's stream core
(:class:`~vibrogyro_ros.core.sim_stream.SimCore`). ``vibrogyro noise --bench`` reports both.
"""

from __future__ import annotations

import math
import time
from dataclasses import replace

import numpy as np

from vibrogyro_ros.core.config import SimConfig, sim_noise_parameters
from vibrogyro_ros.core.gaussian import standard_normal
from vibrogyro_ros.core.noise import (
    NoiseConfig,
    available_cpus,
    bench_sources,
    noise_worker,
    simulate_record,
)
from vibrogyro_ros.core.params import Drive, ResonatorParams
from vibrogyro_ros.core.sim_stream import SimCore

__all__ = ["bench", "stream_bench"]


def bench(
    *,
    n_samples: int = 1_000_000,
    repeats: int = 7,
    omega_n: float = 2.0 * math.pi * 10e3,
    quality: float = 5000.0,
    samples_per_period: int = 32,
    seed: int = 0,
    worker: bool | None = None,
) -> dict[str, float]:
    """Throughput of :func:`simulate_record`, all sources on vs none (medians of repeats).

    Throughput is samples per second of wall-clock time, as a user meets it. ``ratio`` is
    the all-noise throughput over the noise-free one (target ≥ 0.5), the normals
    drawn on the second core where there is one (:func:`noise_worker`, ``worker`` as
    there; ``worker_threads`` says which); ``ratio_cpu`` is the same from the process's
    CPU time (both threads counted: the work, not its spread). ``ratio_one_thread`` is the
    CPU-time ratio with every draw in the integrating thread: what one core gives.
    ``ratio_repeat_min`` / ``ratio_repeat_max`` are the lowest and highest of the repeats'
    own ``ratio`` (the machine's phases within one run). ``ratio_drive_hold_1`` draws the
    drive errors every sample; ``ratio_varying_rate`` runs under a varying Ωz
    (``n_samples / 4`` samples), where the noise-free step is dearer.
    ``ratio_normals_only`` bounds ``ratio_one_thread`` from above: the noise-free time plus
    only the time to draw the eight standard normals a sample that run needs;
    ``ratio_without_normals`` is that ratio if the normals cost nothing.

    The forced mode of a 10 kHz device (drive on y, constant Ωz), ``n_samples`` per run.
    """
    if n_samples < 1 or repeats < 1:
        raise ValueError("n_samples: and repeats must be >= 1")
    eps = omega_n / quality
    p = ResonatorParams.isotropic(omega_n=omega_n, eps=eps)
    dt = 2.0 * math.pi / omega_n / samples_per_period
    amp = 1e-6
    drive = Drive.forced_y(omega=omega_n, f=amp * eps * omega_n)
    w = np.full(n_samples, 1.0)
    all_on = bench_sources(omega_n=omega_n)
    # The same with the drive errors drawn every sample (white up to Nyquist): two more
    # draws and a complex exponential per sample.
    per_sample = replace(all_on, drive=replace(all_on.drive, hold=1))
    # A varying rate (0.2 rad/s sine at 2 Hz about 1 rad/s): Magnus steps per sample instead
    # of one exponential per block, the case of a profile that never holds still.
    n_var = max(1, n_samples // 4)
    t_var = np.arange(1, n_var + 1) * dt
    w_var = 1.0 + 0.2 * np.sin(2.0 * math.pi * 2.0 * t_var)
    wall: dict[str, list[float]] = {}
    cpu: dict[str, list[float]] = {}
    # The floor: the eight standard normals a sample that thermal noise (four, the exact
    # rank-4 increment) and pick-offs (four channels) need, drawn and nothing else.
    floor: list[float] = []
    with noise_worker(worker) as pool:
        runs = (
            ("noise_free", NoiseConfig(), w, pool),
            ("all_noise", all_on, w, pool),
            ("all_noise_one_thread", all_on, w, None),
            ("all_noise_drive_hold_1", per_sample, w, pool),
            ("noise_free_varying_rate", NoiseConfig(), w_var, pool),
            ("all_noise_varying_rate", all_on, w_var, pool),
        )
        # Interleaved repeats (A B C A B C ...): a change of machine load between figures
        # then moves all of them alike, and the medians compare like with like. One
        # untimed round first: the first run of a process grows the heap and fills the
        # caches (its noise-free run measured ~1.6x slower), which would flatter its ratio.
        for r in range(-1, repeats):
            # (the warm-up round r = -1 draws from its own seed, seed + repeats)
            run_seed = seed + (r if r >= 0 else repeats)
            rng = np.random.default_rng(run_seed)
            c0 = time.process_time()
            standard_normal(rng, (n_samples, 4))
            standard_normal(rng, (n_samples, 4))
            if r >= 0:
                floor.append(max(time.process_time() - c0, 1e-9) / n_samples)
            for name, cfg, profile, wk in runs:
                t0, c0 = time.perf_counter(), time.process_time()
                simulate_record(
                    p,
                    dt=dt,
                    omega_z=profile,
                    state0=(0.0, -amp, 0.0, 0.0),
                    noise=cfg,
                    rng=np.random.default_rng(run_seed),
                    drive=drive,
                    worker=wk,
                )
                c1, t1 = time.process_time(), time.perf_counter()
                if r >= 0:
                    wall.setdefault(name, []).append(profile.shape[0] / max(t1 - t0, 1e-9))
                    cpu.setdefault(name, []).append(profile.shape[0] / max(c1 - c0, 1e-9))
        threads = 0.0 if pool is None else 1.0
    out: dict[str, float] = {}
    for name, values in wall.items():
        out[f"{name}_samples_per_s"] = float(np.median(values))
        out[f"{name}_samples_per_cpu_s"] = float(np.median(cpu[name]))
    free = out["noise_free_samples_per_s"]
    free_cpu = out["noise_free_samples_per_cpu_s"]
    out["ratio"] = out["all_noise_samples_per_s"] / free
    out["ratio_cpu"] = out["all_noise_samples_per_cpu_s"] / free_cpu
    out["ratio_one_thread"] = out["all_noise_one_thread_samples_per_cpu_s"] / free_cpu
    # The spread: each repeat's own ratio (its two runs seconds apart, so a phase of the
    # machine moves both), lowest and highest.
    paired = [a / f for a, f in zip(wall["all_noise"], wall["noise_free"], strict=True)]
    out["ratio_repeat_min"] = float(min(paired))
    out["ratio_repeat_max"] = float(max(paired))
    out["ratio_drive_hold_1"] = out["all_noise_drive_hold_1_samples_per_s"] / free
    out["ratio_varying_rate"] = (
        out["all_noise_varying_rate_samples_per_s"] / out["noise_free_varying_rate_samples_per_s"]
    )
    # Noise-free time plus the normals' time alone: the one-thread ratio if every other part
    # of the noise cost nothing.
    normals = float(np.median(floor))
    out["normals_cpu_s_per_sample"] = normals
    out["ratio_normals_only"] = (1.0 / free_cpu) / (1.0 / free_cpu + normals)
    # The other way round: the one-thread ratio if the normals cost nothing (its time less
    # the normals' time), the most a faster normal generator could reach on one core.
    one_s = 1.0 / out["all_noise_one_thread_samples_per_cpu_s"]
    out["ratio_without_normals"] = (1.0 / free_cpu) / max(one_s - normals, 1e-12)
    out["target_ratio"] = 0.5
    out["worker_threads"] = threads
    out["available_cpus"] = float(available_cpus())
    out["n_samples"] = float(n_samples)
    out["omega_n"] = omega_n
    out["samples_per_period"] = float(samples_per_period)
    return out


def stream_bench(
    *,
    n_samples: int = 200_000,
    repeats: int = 7,
    batch_samples: int = 320,
    omega_n: float = 2.0 * math.pi * 10e3,
    quality: float = 5000.0,
) -> dict[str, float]:
    """Throughput of :class:`SimCore` (sim_node's simulator) with all sources on vs none.

    The device and sources of :func:`bench` (forced mode, constant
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
