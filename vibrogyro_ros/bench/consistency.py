"""Covariance consistency: each estimator's stated variance against its actual error.

A seeded Monte Carlo per scenario (free rate and angle by eqs. (22)/(8), forced rate and
angle by (4); noise-free and with white pick-off noise; through start-up transients and
while a damped amplitude decays). Each run draws its own profile phase, initial phase and
noise; the data come from the propagator (itself checked against DOP853), the truth from
the profile: Ωz at the output stamps and its exact integral φ (the propagator's
``Block.omega_z`` and ``Block.phi`` are the piecewise-linear profile and its integral, not
an estimate). For every output with a provided variance the normalized squared error
``z² = e²/σ²`` is collected; an output the estimator does not provide (REP 145's −1,
:data:`~vibrogyro_ros.core.estimators.NOT_PROVIDED`) is counted apart.

The device presets run apart (:data:`PRESET_SCENARIOS`): each its own thermal noise with
its own ``noise_seed``, open loop (forced) or closed loop (``ftr``, ``whole_angle``: the
controller inside SimCore, the rows into EstimatorCore.feed_loop), the truth the preset's
constant Ωz and Ωz·t; outputs flagged UNSETTLED (lock acquisition) are counted apart.

The criterion (issue 17): mean z² within [0.5, 2] and fewer than 1 % of outputs beyond 5σ.
A noise-free run has no scatter to be consistent with: its variance is a floor from the
numerical error, so there the criterion is coverage (mean z² ≤ 2, < 1 % beyond 5σ).

``vibrogyro bench consistency [--runs N] [--scenario NAME ...]`` prints the figures as JSON.
"""

from __future__ import annotations

import argparse
import math
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from vibrogyro_ros.core.arrays import FloatArray
from vibrogyro_ros.core.config import EstimatorNodeConfig, sim_config_from_parameters
from vibrogyro_ros.core.estimator_stream import EstimatorCore
from vibrogyro_ros.core.estimators import (
    NOT_PROVIDED,
    Estimates,
    Flag,
    ForcedEstimatorConfig,
    ForcedOscillationEstimator,
    FreeEstimatorConfig,
    FreeOscillationEstimator,
)
from vibrogyro_ros.core.noise import forced_steady_state
from vibrogyro_ros.core.noise.presets import PRESET_DIR
from vibrogyro_ros.core.paramfile import load_yaml
from vibrogyro_ros.core.params import Drive, ResonatorParams
from vibrogyro_ros.core.propagator import Propagator
from vibrogyro_ros.core.sim_stream import SimCore

__all__ = [
    "PRESET_SCENARIOS",
    "SCENARIOS",
    "PresetScenario",
    "Scenario",
    "add_arguments",
    "consistency",
    "preset_run",
    "run",
    "run_preset_scenario",
    "run_scenario",
]

#: 100 Hz resonator, 32 samples per period: the estimators see only ωn·dt and Ωz/ωn.
OMEGA_N = 2.0 * math.pi * 100.0
DT = 1.0 / 3200.0


@dataclass(frozen=True)
class Scenario:
    """One Monte Carlo case: a resonator, a start, a profile, a noise level, an estimator.

    ``noise`` is the pick-off's standard deviation relative to the initial amplitude (on x,
    y; ωn times that on ẋ, ẏ), per sample, white.
    """

    name: str
    mode: str  # "free" or "forced"
    eps: float
    duration: float
    noise: float
    start: str  # "ellipse", "line", "rest" or "steady"
    rate_const: float
    rate_amp: float
    step: float = 0.0
    decimation: int = 16
    nu: float = 1.0  # frequency of the sine (Hz)


SCENARIOS: tuple[Scenario, ...] = (
    Scenario("free_rate_undamped", "free", 0.0, 1.0, 0.0, "ellipse", 0.5, 5.0, 3.0),
    Scenario("free_rate_undamped_noise", "free", 0.0, 1.0, 1e-4, "ellipse", 0.5, 5.0, 3.0),
    Scenario("free_rate_q50_decay", "free", 4.0 * math.pi, 2.0, 0.0, "ellipse", 0.5, 5.0, 3.0),
    Scenario("free_rate_q50_decay_noise", "free", 4.0 * math.pi, 2.0, 1e-4, "ellipse", 0.5, 5.0),
    Scenario("free_angle_q1000", "free", 0.2 * math.pi, 1.0, 0.0, "line", 0.5, 5.0, 3.0),
    Scenario("free_angle_q1000_noise", "free", 0.2 * math.pi, 1.0, 1e-4, "line", 0.5, 5.0),
    Scenario("forced_startup", "forced", 20.0, 3.0, 0.0, "rest", 1.5, 0.0, decimation=32),
    Scenario("forced_startup_noise", "forced", 20.0, 3.0, 1e-3, "rest", 1.5, 0.0, decimation=32),
    Scenario("forced_steady", "forced", 20.0, 1.0, 0.0, "steady", 1.5, 0.0, decimation=32),
    Scenario("forced_steady_noise", "forced", 20.0, 1.0, 1e-3, "steady", 1.5, 0.0, decimation=32),
    Scenario("forced_sine", "forced", 20.0, 4.0, 0.0, "steady", 1.5, 0.5, decimation=32, nu=0.25),
    Scenario(
        "forced_sine_noise", "forced", 20.0, 4.0, 1e-3, "steady", 1.5, 0.5, decimation=32, nu=0.25
    ),
)


def _profile(sc: Scenario, rng: np.random.Generator, t: FloatArray) -> FloatArray:
    """Ωz at the sample times: a constant, a sine and a step at 40 % of the run.

    The sine has a random phase; in the forced mode it is a 1 − cos of random size, still at
    the start (the run starts on the steady state of Ωz(0)).
    """
    if sc.mode == "forced":
        # from its steady state at Ωz(0) the forced rate starts still: 1 − cos, random size
        amp = sc.rate_amp * rng.uniform(0.5, 1.0) * rng.choice([-1.0, 1.0])
        w = sc.rate_const + amp * (1.0 - np.cos(2.0 * math.pi * sc.nu * t))
    else:
        ph = rng.uniform(0.0, 2.0 * math.pi)
        w = sc.rate_const + sc.rate_amp * (np.sin(2.0 * math.pi * sc.nu * t + ph) - math.sin(ph))
    if sc.step:
        w = w + sc.step * (t >= 0.4 * sc.duration)
    return np.asarray(w)


def _simulate(
    sc: Scenario, rng: np.random.Generator
) -> tuple[ResonatorParams, Drive | None, FloatArray, FloatArray, FloatArray, FloatArray]:
    """One run's samples ``t, state`` (from t = 0) and its truth ``Ωz, φ`` at them."""
    p = ResonatorParams.isotropic(omega_n=OMEGA_N, eps=sc.eps)
    n = int(round(sc.duration / DT))
    t = np.asarray(DT * np.arange(1, n + 1), dtype=np.float64)
    w = _profile(sc, rng, t)
    drive = None
    if sc.mode == "forced":
        drive = Drive.forced_y(omega=OMEGA_N, f=1.0)
        w0 = float(sc.rate_const)
        s0 = np.zeros(4)
        if sc.start == "steady":
            s0 = forced_steady_state(p, drive=drive, omega_z=w0)
    else:
        # base at rest at t = 0 (the free estimator's default Ωz(0) = 0)
        w0 = 0.0
        w = w - sc.rate_const
        th = rng.uniform(0.0, math.pi)
        a, b = 1e-6, (0.3 if sc.start == "ellipse" else 0.0)
        c, s = math.cos(th), math.sin(th)
        s0 = np.array([a * c, a * s, -b * a * OMEGA_N * s, b * a * OMEGA_N * c])
    prop = Propagator(p, dt=DT, state0=s0, omega_z0=w0, drive=drive)
    blk = prop.step(w)
    tt = np.concatenate([[0.0], blk.t])
    ss = np.vstack([s0[None, :], blk.state])
    ww = np.concatenate([[w0], blk.omega_z])
    pp = np.concatenate([[0.0], blk.phi])
    return p, drive, tt, ss, ww, pp


def _estimate(
    sc: Scenario, p: ResonatorParams, drive: Drive | None, t: FloatArray, state: FloatArray
) -> Estimates:
    if sc.mode == "forced":
        # the estimator is told where the run starts, as sim_node's configuration tells it
        mismatch = 0.0 if sc.start == "steady" else 1.0
        fcfg = ForcedEstimatorConfig(
            params=p, dt=DT, decimation=sc.decimation, start_mismatch=mismatch
        )
        return ForcedOscillationEstimator(fcfg).update(t, state)
    cfg = FreeEstimatorConfig(params=p, dt=DT, decimation=sc.decimation)
    return FreeOscillationEstimator(cfg).update(t, state)


def _tally(
    acc: dict[str, Any], key: str, value: FloatArray, var: FloatArray, truth: FloatArray
) -> None:
    """Add one run's outputs of ``key`` (rate or angle) to the z² statistics ``acc``."""
    given = (var != NOT_PROVIDED) & np.isfinite(var) & np.isfinite(value)
    acc["missing"][key] += int(np.count_nonzero(~given))
    e = value[given] - truth[given]
    v = var[given]
    acc["zero"][key] += int(np.count_nonzero(v <= 0.0))
    with np.errstate(divide="ignore", invalid="ignore"):
        # a stated 0 (a claim of no error at all) counts as infinitely far out
        acc["z2"][key].append(np.where(v > 0.0, e * e / np.where(v > 0.0, v, 1.0), np.inf))


def _new_tally() -> dict[str, Any]:
    return {
        "z2": {"rate": [], "angle": []},
        "missing": {"rate": 0, "angle": 0},
        "zero": {"rate": 0, "angle": 0},
    }


def _summary(acc: dict[str, Any], out: dict[str, Any]) -> dict[str, Any]:
    for key in ("rate", "angle"):
        z = np.concatenate(acc["z2"][key]) if acc["z2"][key] else np.empty(0)
        out[key] = {
            "n": int(z.size),
            "mean_z2": float(np.mean(z)) if z.size else math.nan,
            "median_z2": float(np.median(z)) if z.size else math.nan,
            "beyond_5sigma": float(np.mean(z > 25.0)) if z.size else math.nan,
            "not_provided": acc["missing"][key],
            "zero_variance": acc["zero"][key],
        }
    return out


def run_scenario(sc: Scenario, *, runs: int, seed: int = 0) -> dict[str, Any]:
    """The Monte Carlo of one scenario: z² statistics of rate and angle."""
    acc = _new_tally()
    total = 0
    for r in range(runs):
        rng = np.random.default_rng([seed, r])
        p, drive, t, state, w, phi = _simulate(sc, rng)
        if sc.noise:
            scale = sc.noise * float(np.max(np.abs(state[:, :2])))
            sig = np.array([1.0, 1.0, OMEGA_N, OMEGA_N]) * scale
            state = state + rng.standard_normal(state.shape) * sig
        est = _estimate(sc, p, drive, t, state)
        total += len(est)
        _tally(acc, "rate", est.rate, est.rate_var, np.interp(est.t, t, w))
        _tally(acc, "angle", est.angle, est.angle_var, np.interp(est.t, t, phi))
    return _summary(acc, {"outputs": total, "runs": runs, "noise": sc.noise})


@dataclass(frozen=True)
class PresetScenario:
    """A device preset's own run (its thermal noise, its mode, open or closed loop).

    Each run draws its own ``noise_seed``; the rate is the preset's constant ``omega_z``
    (``rate_source: parameter``), so the truth is the closed form Ωz and φ = Ωz t. Outputs
    flagged UNSETTLED (a closed loop acquiring its lock) are counted apart, not scored.
    ``pickoffs_of`` names a preset whose pick-off noise and ADC the run takes on (a closed
    loop's device in the open-loop preset of the same device).
    """

    name: str
    preset: str
    duration: float
    pickoffs_of: str | None = None


PRESET_SCENARIOS: tuple[PresetScenario, ...] = (
    PresetScenario("tactical_high_q_thermal", "tactical_high_q", 5.0),
    PresetScenario("consumer_mems_ftr", "consumer_mems_ftr", 0.06),
    PresetScenario("tactical_high_q_ftr", "tactical_high_q_ftr", 0.6),
    PresetScenario("paper_model_ftr", "paper_model_ftr", 200.0),
    PresetScenario("consumer_mems_whole_angle", "consumer_mems_whole_angle", 0.06),
    PresetScenario("tactical_high_q_whole_angle", "tactical_high_q_whole_angle", 0.6),
    PresetScenario("paper_model_whole_angle", "paper_model_whole_angle", 200.0),
    # the closed loops reading their device's pick-offs (noise and ADC) besides the thermal
    PresetScenario("consumer_mems_ftr_pickoff", "consumer_mems_ftr", 0.06, "consumer_mems"),
    PresetScenario(
        "consumer_mems_whole_angle_pickoff", "consumer_mems_whole_angle", 0.06, "consumer_mems"
    ),
)
#: The parameters a scenario's ``pickoffs_of`` preset lends it.
PICKOFF_KEYS = (
    "pickoff_position_density", "pickoff_velocity_density", "adc_position_lsb",
    "adc_velocity_lsb", "adc_position_full_scale", "adc_velocity_full_scale",
)  # fmt: skip


def _preset_parameters(name: str) -> dict[str, Any]:
    """The ``ros__parameters`` of a preset file (open or closed loop)."""
    doc = load_yaml((PRESET_DIR / f"{name}.yaml").read_text(encoding="utf-8"))
    section = doc.get("/**", next(iter(doc.values())))
    return dict(section["ros__parameters"])


def preset_run(
    sc: PresetScenario, noise_seed: int, *, thermal: bool = True
) -> tuple[Estimates, float]:
    """One run of the preset through SimCore and EstimatorCore: its estimates and Ωz.

    The pure core of sim_node and estimator_node (closed loop: the loop_state rows go to
    the estimator as estimator_node's ``feed_loop`` takes them). The forced mode's estimator
    is told the thermal level (estimator_node reads ``temperature``, ``mass`` and
    ``thermal_noise`` from the shared parameter file) unless ``thermal`` is false.
    """
    prm = _preset_parameters(sc.preset)
    if prm.get("rate_source") != "parameter":
        raise ValueError(f"{sc.preset}: needs rate_source parameter (a closed-form truth)")
    prm["duration"] = sc.duration
    prm["noise_seed"] = noise_seed
    if sc.pickoffs_of is not None:
        lend = _preset_parameters(sc.pickoffs_of)
        prm.update({k: lend[k] for k in PICKOFF_KEYS if k in lend})
    sim = sim_config_from_parameters(prm)
    names = set(EstimatorNodeConfig.__dataclass_fields__)
    kw: dict[str, Any] = {
        k: (tuple(v) if isinstance(v, list) else v) for k, v in prm.items() if k in names
    }
    ecfg = EstimatorNodeConfig(**kw)
    simc = SimCore(config=sim)
    parts = []
    if ecfg.mode == "forced" and not thermal:
        # (estimator_node's forced estimator not told the thermal level: as before issue 17)
        fcfg = ecfg.estimator_config(omega_z0=ecfg.omega_z0, phi0=0.0)
        assert isinstance(fcfg, ForcedEstimatorConfig)
        est = ForcedOscillationEstimator(replace(fcfg, thermal_var=0.0))
        while (b := simc.next_block()) is not None:
            parts.append(est.update(b.t, b.state))
        return Estimates.concat(parts), float(prm["omega_z"])
    core = EstimatorCore(config=ecfg)
    while (b := simc.next_block()) is not None:
        step = core.feed(np.column_stack((b.t, b.state, b.force)))
        if b.loop is not None:
            step = core.feed_loop(b.loop)
        parts.append(step.estimates)
    return Estimates.concat(parts), float(prm["omega_z"])


def run_preset_scenario(sc: PresetScenario, *, runs: int, seed: int = 0) -> dict[str, Any]:
    """The Monte Carlo of one preset: z² statistics of its settled rate and angle."""
    acc = _new_tally()
    total = unsettled = 0
    for r in range(runs):
        est, wz = preset_run(sc, noise_seed=1 + r + 100_000 * seed)
        total += len(est)
        ok = (est.flags & Flag.UNSETTLED) == 0
        unsettled += int(np.count_nonzero(~ok))
        t = est.t[ok]
        _tally(acc, "rate", est.rate[ok], est.rate_var[ok], np.full(t.size, wz))
        _tally(acc, "angle", est.angle[ok], est.angle_var[ok], wz * t)
    noise = "thermal" if sc.pickoffs_of is None else "thermal, pick-off, ADC"
    out = {"outputs": total, "runs": runs, "noise": noise, "unsettled": unsettled}
    return _summary(acc, out)


def consistency(*, runs: int = 20, seed: int = 0, names: list[str] | None = None) -> dict[str, Any]:
    """Every (chosen) scenario's figures, keyed by its name."""
    out = {
        s.name: run_scenario(s, runs=runs, seed=seed)
        for s in SCENARIOS
        if names is None or s.name in names
    }
    for p in PRESET_SCENARIOS:
        if names is None or p.name in names:
            out[p.name] = run_preset_scenario(p, runs=runs, seed=seed)
    return out


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``vibrogyro bench consistency``."""
    parser.add_argument("--runs", type=int, default=20, help="Monte Carlo runs per scenario (20)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the Monte Carlo (0)")
    parser.add_argument(
        "--scenario",
        action="append",
        choices=[s.name for s in SCENARIOS] + [p.name for p in PRESET_SCENARIOS],
        help="only this scenario (repeatable; default all)",
    )


def run(args: argparse.Namespace) -> dict[str, Any]:
    """The consistency figures of every scenario, JSON-ready."""
    runs = int(getattr(args, "runs", 20))
    if runs < 1:
        raise ValueError("runs: must be >= 1")
    return {
        "criterion": "mean z2 in [0.5, 2] (noise-free: <= 2) and < 1 % beyond 5 sigma",
        "scenarios": consistency(
            runs=runs, seed=int(getattr(args, "seed", 0)), names=getattr(args, "scenario", None)
        ),
    }
