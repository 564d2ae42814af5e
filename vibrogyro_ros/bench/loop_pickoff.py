"""Pick-off noise in the closed loop: its rate noise against the limits, and its speed cost.

``vibrogyro bench loop_pickoff [--duration S] [--repeats N]`` prints one JSON object:

``arw``
    per mode (``ftr``, ``whole_angle``) the consumer_mems closed-loop preset (20 kHz,
    Q = 5000, A = 1 µm, one update a period) run through SimCore, as sim_node runs it,
    with its thermal noise only, with its device's pick-off noise and ADC only
    (consumer_mems.yaml's), and with both: the rate's overlapping Allan deviation times √τ
    (the ARW it would read at that τ) at τ = m updates, beside

    * ``thermal_limit`` N_th = √(k_B T/(m A² ω Q)) (:func:`~vibrogyro_ros.core.limits.thermal_arw`);
    * ``pickoff_arw`` N_po = (ε/2) σ_d/A, ``σ_d² = (n_x² + n_v²/ω²)/2`` the density of one
      quadrature of the demodulated pick-off noise: the white rate error of a loop that
      holds the *measured* motion on its set point (the true motion is off by the noise,
      and the force that holds it there is read as rate, ``((ε/2) δ + δ̇)/A``);
    * ``pickoff_angle_noise`` σ_d/(A √T): the white angle noise an update that noise
      carries (whole angle: θ's own; FTR: the bound of the loop's response to it, which
      the loop filters to its bandwidth) and the measured ``adev·τ/√3`` at the longest τ
      (what white angle noise of that σ gives).

    The pick-off noise shows as that white angle noise, an Allan deviation ∝ 1/τ, far
    above both ARWs at every τ a run of seconds reaches: N_po is the floor only beyond
    ``τ ≈ 3 σ_φ²/N_po²`` (``crossover_s``).
``speed``
    samples/s of :class:`~vibrogyro_ros.core.control.ClosedLoopStream` at the core
    benchmark's device (10 kHz, Q = 10³, 32 samples an update, 32 000-sample blocks) with
    no noise, thermal noise, pick-off noise (the batched path, with the errors'
    demodulation added), pick-off noise on the per-sample path, and pick-off noise with
    an ADC (per sample: quantization is not linear); fastest of ``repeats``, and each as a
    fraction of the noise-free rate.
"""

from __future__ import annotations

import argparse
import math
import time
from typing import Any

import numpy as np

from vibrogyro_ros.bench.consistency import PICKOFF_KEYS, _preset_parameters
from vibrogyro_ros.core.arrays import FloatArray
from vibrogyro_ros.core.closed_loop_sim import COLUMN
from vibrogyro_ros.core.config import sim_config_from_parameters
from vibrogyro_ros.core.control import ClosedLoopStream, ControlConfig
from vibrogyro_ros.core.limits import thermal_arw
from vibrogyro_ros.core.noise import NoiseConfig, NoiseStreams, PickoffNoise, Quantizer
from vibrogyro_ros.core.params import ResonatorParams, ThermalNoise
from vibrogyro_ros.core.pickoff_readout import NoisyPickoffs
from vibrogyro_ros.core.sim_stream import SimCore

#: The settling left out of the Allan deviation (s): 50 of the preset's 1/ω_L.
SETTLE = 0.02


def _oadev(y: FloatArray, m: int) -> float:
    c = np.cumsum(np.concatenate(([0.0], y)))
    avg = (c[m:] - c[:-m]) / m
    d = avg[m:] - avg[:-m]
    return math.sqrt(0.5 * float(np.mean(d * d)))


def _rates(mode: str, duration: float, *, thermal: bool, pickoffs: bool) -> tuple[Any, FloatArray]:
    """The preset's config and the rate of every update after settling."""
    prm = _preset_parameters(f"consumer_mems_{mode}")
    prm.update(duration=duration, thermal_noise=thermal)
    if pickoffs:
        lend = _preset_parameters("consumer_mems")
        prm.update({k: lend[k] for k in PICKOFF_KEYS})
    cfg = sim_config_from_parameters(prm)
    core = SimCore(config=cfg)
    rows = []
    while (b := core.next_block()) is not None:
        assert b.loop is not None
        rows.append(b.loop)
    loop = np.vstack(rows)
    T = cfg.control_samples_per_update * cfg.dt
    loop = loop[loop[:, COLUMN["t"]] >= SETTLE]
    if mode == "ftr":
        return cfg, loop[:, COLUMN["rate"]]
    return cfg, -np.diff(loop[:, COLUMN["angle"]]) / T  # the estimator's whole-angle rate


def arw_figures(*, duration: float) -> dict[str, Any]:
    """The ``arw`` object (module docstring)."""
    out: dict[str, Any] = {}
    for mode in ("ftr", "whole_angle"):
        entry: dict[str, Any] = {}
        for label, thermal, pick in (
            ("thermal", True, False),
            ("pickoff", False, True),
            ("both", True, True),
        ):
            cfg, rate = _rates(mode, duration, thermal=thermal, pickoffs=pick)
            T = cfg.control_samples_per_update * cfg.dt
            ms = [m for m in (10, 100, 1000, 10000) if 10 * m <= rate.size]
            entry[label] = {
                "tau_s": [m * T for m in ms],
                "adev_sqrt_tau": [_oadev(rate, m) * math.sqrt(m * T) for m in ms],
                "adev_tau_over_sqrt3": _oadev(rate, ms[-1]) * ms[-1] * T / math.sqrt(3.0),
            }
        A, w, eps = cfg.control_amplitude, cfg.omega_n, cfg.eps
        device = _preset_parameters("consumer_mems")
        nx = float(device["pickoff_position_density"])
        nv = float(device["pickoff_velocity_density"])
        sigma_d = math.sqrt((nx**2 + nv**2 / w**2) / 2.0)
        n_po = 0.5 * eps * sigma_d / A
        phi = sigma_d / (A * math.sqrt(T))
        entry.update(
            thermal_limit=thermal_arw(
                temperature=cfg.temperature, mass=cfg.mass, amplitude=A, omega=w, quality=w / eps
            ),
            pickoff_arw=n_po,
            pickoff_angle_noise=phi,
            crossover_s=3.0 * phi**2 / n_po**2,
            duration_s=duration,
        )
        out[mode] = entry
    return out


class _PerSample(NoisyPickoffs):
    """The readout declared not additive: the per-sample path (what the batching saves)."""

    @property
    def additive(self) -> bool:
        return False


def speed_figures(*, repeats: int, samples: int = 64000) -> dict[str, Any]:
    """The ``speed`` object (module docstring)."""
    omega_n = 2.0 * math.pi * 1.0e4
    dt = 2.0 * math.pi / omega_n / 32
    eps = omega_n / 1e3
    amp = 1e-6
    p = ResonatorParams.isotropic(omega_n=omega_n, eps=eps)
    thermal = ThermalNoise(temperature=300.0, mass=2e-9)
    pick = PickoffNoise(position_density=2e-12, velocity_density=2e-12 * omega_n)
    adc = Quantizer(position_lsb=6.1e-11, velocity_lsb=6.1e-11 * omega_n)
    cases: dict[str, tuple[ThermalNoise | None, NoiseConfig | None, type[NoisyPickoffs]]] = {
        "none": (None, None, NoisyPickoffs),
        "thermal": (thermal, None, NoisyPickoffs),
        "pickoff": (None, NoiseConfig(pickoff=pick), NoisyPickoffs),
        "pickoff_per_sample": (None, NoiseConfig(pickoff=pick), _PerSample),
        "pickoff_adc": (None, NoiseConfig(pickoff=pick, adc=adc), NoisyPickoffs),
    }
    out: dict[str, Any] = {}
    for mode in ("ftr", "whole_angle"):
        cfg = ControlConfig(mode=mode, amplitude=amp, omega_center=omega_n, eps=eps)
        start = (amp, 0.0, 0.0, 0.0) if mode == "whole_angle" else (0.0, amp, 0.0, 0.0)
        w = np.full(32000, 10.0)
        rates: dict[str, float] = {}
        for name, (th, noise, kind) in cases.items():
            best = math.inf
            for _ in range(repeats + 1):  # (the first one warms the heap up)
                streams = NoiseStreams.from_seed(1)
                reader = None if noise is None else kind(noise, dt=dt, rng=streams.pickoff)
                s = ClosedLoopStream(
                    cfg, dt=dt, state0=start, omega_z0=10.0, thermal=th,
                    rng=streams.thermal if th is not None else None, pickoffs=reader,
                )  # fmt: skip
                t0 = time.perf_counter()
                for _ in range(samples // w.size):
                    s.step(p, w)
                best = min(best, time.perf_counter() - t0)
            rates[name] = (samples // w.size) * w.size / best
        out[mode] = {
            "samples_per_s": rates,
            "over_noise_free": {k: v / rates["none"] for k, v in rates.items()},
        }
    return out


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``vibrogyro bench loop_pickoff``."""
    parser.add_argument(
        "--duration", type=float, default=1.0, help="simulated seconds per ARW run (1)"
    )
    parser.add_argument("--repeats", type=int, default=5, help="timed runs per speed case (5)")


def run(args: argparse.Namespace) -> dict[str, Any]:
    """The figures, JSON-ready."""
    duration = float(getattr(args, "duration", 1.0))
    repeats = int(getattr(args, "repeats", 5))
    if not duration > 5 * SETTLE:
        raise ValueError(f"duration: must be > {5 * SETTLE} s")
    if repeats < 1:
        raise ValueError("repeats: must be >= 1")
    return {"arw": arw_figures(duration=duration), "speed": speed_figures(repeats=repeats)}


if __name__ == "__main__":  # pragma: no cover - python -m vibrogyro_ros.bench.loop_pickoff
    import json

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_arguments(p)
    print(json.dumps(run(p.parse_args()), indent=2))
