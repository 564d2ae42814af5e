"""Stated variances against actual errors: the seeded Monte Carlo of every mode (issue 17).

The Monte Carlo is :mod:`vibrogyro_ros.bench.consistency` (``vibrogyro bench consistency``
prints the same figures): data from the propagator, truth from the profile (Ωz at the stamp
and its exact integral), never from an estimator. Criterion: fewer than 1 % of the provided
outputs beyond 5σ and no variance of 0 everywhere; with noise, a mean e²/σ² within [0.5, 2].
Noise-free, the variance is a floor from the numerical error (coverage, not a scatter).

The issue's own runs are checked apart: the free rate at Q = 50 once the amplitude has
decayed, and the default forced run's orientation.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from vibrogyro_ros.bench.consistency import (
    PRESET_SCENARIOS,
    SCENARIOS,
    _estimate,
    _simulate,
    run_preset_scenario,
    run_scenario,
)
from vibrogyro_ros.core.config import EstimatorNodeConfig, SimConfig, sim_config_from_parameters
from vibrogyro_ros.core.estimator_stream import EstimatorCore
from vibrogyro_ros.core.estimators import (
    NOT_PROVIDED,
    Estimates,
    Flag,
    FreeEstimatorConfig,
    FreeOscillationEstimator,
)
from vibrogyro_ros.core.params import ResonatorParams
from vibrogyro_ros.core.propagator import Propagator
from vibrogyro_ros.core.sim_stream import SimCore

#: forced.yaml's run with Ωz as sim_node's constant (ωn = 2π·100, ε = 20, Ωz = 1.5, from rest).
FORCED_YAML: dict[str, object] = {
    "mode": "forced",
    "omega_n": 2.0 * math.pi * 100.0,
    "eps": 20.0,
    "decimation": 32,
    "drive_amplitude": 1.0,
    "rate_source": "parameter",
    "omega_z": 1.5,
    "initial_state": (0.0, 0.0, 0.0, 0.0),
}
RUNS = 24  # per scenario (each run has its own start bias: fewer make the mean noisy)
PRESET_RUNS = 8  # per preset (each run thousands of outputs; the closed loops' are short)
#: The presets' outputs whose mean e²/σ² is in [0.5, 2] under their thermal noise (paper_model's
#: whole-angle angle was 0.37: an ε dt/2 bound on its scale, 0.23 rad at 200 s, stood for the
#: 0.09 rad the held axis drags the pattern while the loop's rate settles). The FTR angle needs
#: more runs (each run one realized walk): test_ftr_angle_walks_at_the_thermal_arw.
#: tactical_high_q_thermal: its own tests below.
IN_BAND = {
    "consumer_mems_ftr": ("rate",),
    "tactical_high_q_ftr": ("rate",),
    "paper_model_ftr": ("rate",),
    "paper_model_whole_angle": ("rate", "angle"),
    "consumer_mems_whole_angle": ("rate", "angle"),
    "tactical_high_q_whole_angle": ("rate", "angle"),
    "tactical_high_q_thermal": ("rate",),
    # (with pick-off noise both angles are mostly its stationary or white part: no walk)
    "consumer_mems_ftr_pickoff": ("rate", "angle"),
    "consumer_mems_whole_angle_pickoff": ("rate", "angle"),
}


@pytest.mark.parametrize("scenario", SCENARIOS, ids=lambda s: s.name)
def test_stated_variance_covers_the_error(scenario) -> None:
    out = run_scenario(scenario, runs=RUNS, seed=0)
    for key in ("rate", "angle"):
        r = out[key]
        assert r["n"] > 0, (key, out)
        assert r["zero_variance"] == 0, (key, r)  # never a claim of no error at all
        assert r["beyond_5sigma"] < 0.01, (key, r)
        if scenario.noise:
            assert 0.5 <= r["mean_z2"] <= 2.0, (key, r)
        else:  # a floor from the numerical error: coverage (forced_sine's was 44 from 1 output)
            assert r["mean_z2"] <= 2.0, (key, r)
    if scenario.name.startswith("free_rate_q50"):
        # the decayed tail of the Q = 50 run is not provided (REP 145's −1), not stated precise
        assert out["rate"]["not_provided"] > 0 and out["angle"]["not_provided"] > 0
    if scenario.start == "rest":
        # the forced start-up is not provided either, until it has settled
        assert out["rate"]["not_provided"] > 0 and out["angle"]["not_provided"] > 0


def test_q50_free_decay_is_covered_then_not_provided() -> None:
    """Issue 17, finding 2: ωn = 2π·100, Q = 50, elliptic start, sine + step, 2 s.

    The error of eq. (22) grows as e^{εt} (δh/r²) and was stated 14× too small. Now every
    provided output is within 5σ of the truth, and once the σ passes the limit the rate and
    angle are not provided and flagged DECAYED (they stay so: the amplitude only decays).
    """
    wn, eps, dt = 2.0 * math.pi * 100.0, 12.57, 1.0 / 3200.0
    p = ResonatorParams.isotropic(omega_n=wn, eps=eps)
    t = dt * np.arange(1, 6401)
    w = 5.0 * np.sin(2.0 * math.pi * t) + 3.0 * (t >= 0.7)
    s0 = np.array([1e-6, 0.0, 0.0, 0.3e-6 * wn])
    blk = Propagator(p, dt=dt, state0=s0).step(w)
    tt = np.concatenate([[0.0], blk.t])
    state = np.vstack([s0, blk.state])
    est = FreeOscillationEstimator(FreeEstimatorConfig(params=p, dt=dt, decimation=16)).update(
        tt, state
    )
    truth_w = np.interp(est.t, tt, np.concatenate([[0.0], blk.omega_z]))
    truth_phi = np.interp(est.t, tt, np.concatenate([[0.0], blk.phi]))
    given = est.rate_var != NOT_PROVIDED
    decayed = (est.flags & Flag.DECAYED) != 0
    assert np.array_equal(~given, decayed)
    assert np.array_equal(est.angle_var == NOT_PROVIDED, decayed)
    first = int(np.flatnonzero(decayed)[0])
    assert np.all(decayed[first:]) and 0.8 < est.t[first] < 1.6
    er = est.rate[given] - truth_w[given]
    ea = est.angle[given] - truth_phi[given]
    assert np.all(er * er <= 25.0 * est.rate_var[given])
    assert np.all(ea * ea <= 25.0 * est.angle_var[given])
    assert np.all(est.rate_var[given] > 0.0) and np.all(est.angle_var[given] > 0.0)


def _forced_run(**overrides: object) -> tuple[Estimates, np.ndarray, np.ndarray, np.ndarray]:
    """forced.yaml's run (ωn = 2π·100, ε = 20, Ωz = 1.5, from rest) through EstimatorCore."""
    kw: dict[str, object] = dict(FORCED_YAML)
    kw.update(overrides)
    sim_kw = {k: v for k, v in kw.items() if k != "decimation"}
    sim = SimConfig(**sim_kw, duration=3.0, batch_samples=320)  # type: ignore[arg-type]
    core = EstimatorCore(config=EstimatorNodeConfig(**kw))  # type: ignore[arg-type]
    parts, t, w, phi = [], [], [], []
    sc = SimCore(config=sim)
    while (b := sc.next_block()) is not None:
        parts.append(core.feed(np.column_stack((b.t, b.state, b.force))).estimates)
        t.append(b.t)
        w.append(b.omega[:, 2])
        phi.append(b.phi)
    return Estimates.concat(parts), np.concatenate(t), np.concatenate(w), np.concatenate(phi)


def test_forced_orientation_starts_settled_and_is_covered() -> None:
    """Issue 17, finding 3: the default forced run's yaw was 0.244 rad off, σ = 2.5e-4.

    The rates of the start-up transient are not integrated: until the settling time
    (28.5/ε) neither rate nor angle is provided, then the angle starts from the settled rate
    and stays within its σ of the truth.
    """
    est, t, w, phi = _forced_run()
    ea = est.angle - np.interp(est.t, t, phi)
    er = est.rate - np.interp(est.t, t, w)
    settled = (est.flags & Flag.UNSETTLED) == 0
    assert np.all(est.rate_var[~settled] == NOT_PROVIDED)
    assert np.all(est.angle_var[~settled] == NOT_PROVIDED)
    assert settled.sum() > 40 and est.t[settled][0] == pytest.approx(1.4237, abs=0.02)
    assert np.abs(ea[settled]).max() < 1e-4
    assert np.all(ea[settled] ** 2 <= 25.0 * est.angle_var[settled])
    assert np.all(er[settled] ** 2 <= 25.0 * est.rate_var[settled])
    assert np.all(est.angle_var[settled] > 0.0) and np.all(est.rate_var[settled] > 0.0)


def test_forced_run_on_its_steady_state_needs_no_settling() -> None:
    """Started on its exact steady state the forced run is settled from its first output."""
    from vibrogyro_ros.core.noise import forced_steady_state
    from vibrogyro_ros.core.params import Drive

    p = ResonatorParams.isotropic(omega_n=2.0 * math.pi * 100.0, eps=20.0)
    s0 = forced_steady_state(p, drive=Drive.forced_y(omega=p.omega_n, f=1.0), omega_z=1.5)
    est, t, _, phi = _forced_run(initial_state=tuple(float(v) for v in s0))
    assert np.all((est.flags & Flag.UNSETTLED) == 0)
    # but its very first output has no earlier one to bound the lag with: not provided
    assert est.rate_var[0] == NOT_PROVIDED and est.angle_var[0] == NOT_PROVIDED
    assert np.all(est.rate_var[1:] > 0.0) and np.all(est.angle_var[1:] > 0.0)
    ea = (est.angle - np.interp(est.t, t, phi))[1:]
    assert np.all(ea * ea <= 25.0 * est.angle_var[1:]) and np.abs(ea).max() < 1e-6


def test_forced_first_output_of_a_changing_rate_is_not_stated_precise() -> None:
    """Issue 17: forced_sine (noise-free) had mean e²/σ² 44, all from each run's first output.

    That output has no earlier one to show the rate changing, so its bandwidth lag (τ|Ω̇z|)
    was missing from a σ of 1e-9 of the rate: e²/σ² ≈ 1.7e4. It is not provided now, and
    every later output is within 5σ.
    """
    sc = next(s for s in SCENARIOS if s.name == "forced_sine")
    p, drive, t, state, w, phi = _simulate(sc, np.random.default_rng([0, 0]))
    est = _estimate(sc, p, drive, t, state)
    assert est.rate_var[0] == NOT_PROVIDED and est.angle_var[0] == NOT_PROVIDED
    for value, var, truth in ((est.rate, est.rate_var, w), (est.angle, est.angle_var, phi)):
        e = (value - np.interp(est.t, t, truth))[1:]
        assert np.all(var[1:] > 0.0) and np.all(e * e <= 25.0 * var[1:])


def test_noise_free_variances_are_never_zero() -> None:
    """Issue 17, finding 4: noise-free runs published a variance of exactly 0.

    An undamped free run and a forced run on its exact steady state, both noise-free: every
    provided variance is positive (a floor from the numerical error), and covers the error.
    """
    for name in ("free_rate_undamped", "forced_steady"):
        sc = next(s for s in SCENARIOS if s.name == name)
        p, drive, t, state, w, phi = _simulate(sc, np.random.default_rng(4))
        est = _estimate(sc, p, drive, t, state)
        assert len(est) >= 100
        for value, var, truth in ((est.rate, est.rate_var, w), (est.angle, est.angle_var, phi)):
            given = var != NOT_PROVIDED
            # (the forced stream's first output is not provided: nothing bounds its lag)
            first = 1 if sc.mode == "forced" else 0
            assert given[first:].all() and np.all(var[given] > 0.0), name
            e = (value - np.interp(est.t, t, truth))[given]
            assert np.all(e * e <= 25.0 * var[given]), name


def test_estimator_status_says_what_is_not_provided_and_why() -> None:
    """estimator_status's level and message (EstimatorCore.health): WARN with cause and fix."""
    kw: dict[str, object] = dict(FORCED_YAML)
    sim_kw = {k: v for k, v in kw.items() if k != "decimation"}
    sim = SimConfig(**sim_kw, duration=2.0, batch_samples=320)  # type: ignore[arg-type]
    core = EstimatorCore(config=EstimatorNodeConfig(**kw))  # type: ignore[arg-type]
    sc = SimCore(config=sim)
    seen = []
    while (b := sc.next_block()) is not None:
        core.feed(np.column_stack((b.t, b.state, b.force)))
        seen.append(core.health())
    level, message = seen[0]
    assert level == 1 and message.startswith("forced: not settled: rate and angle not provided")
    assert "until t = 1.42" in message
    assert seen[-1] == (0, "forced")
    c = core.counters()
    assert c["rate_not_provided"] == c["angle_not_provided"] == c["unsettled"] > 100
    # a free run at Q = 50 decays below what eq. (22) can use (3 s: r² down e^{-38}): WARN
    fkw: dict[str, object] = {"mode": "rate", "omega_n": 2.0 * math.pi * 100.0, "eps": 12.57}
    fsim = SimConfig(
        **fkw, duration=3.0, rate_source="parameter", omega_z=0.0,  # type: ignore[arg-type]
        initial_state=(1e-6, 0.0, 0.0, 0.3e-6 * 2.0 * math.pi * 100.0),
    )  # fmt: skip
    free = EstimatorCore(config=EstimatorNodeConfig(**fkw))  # type: ignore[arg-type]
    fs = SimCore(config=fsim)
    while (b := fs.next_block()) is not None:
        free.feed(np.column_stack((b.t, b.state, b.force)))
    level, message = free.health()
    assert level == 1 and "amplitude decayed" in message and "re-excite" in message
    assert free.counters()["decayed"] > 0


@pytest.mark.parametrize(
    "scenario", [p for p in PRESET_SCENARIOS if p.name != "tactical_high_q_thermal"],
    ids=lambda s: s.name,
)  # fmt: skip
def test_presets_thermal_noise_is_covered(scenario) -> None:
    """Issue 17 for the closed-loop presets (ftr, whole_angle) under their thermal noise.

    SimCore with the controller inside and EstimatorCore.feed_loop (the pure core of
    sim_node and estimator_node), seeded; truth the preset's constant Ωz and Ωz·t. Before:
    FTR rate mean e²/σ² 0.07 (its scatter from lag-1 differences of a loop-filtered error,
    then a residual bound that was that same noise), whole-angle rate 1.6 and angle 418
    (θ's thermal random walk was not in its variance); then paper_model's rates 0.006 and
    0.007 (FTR: the residual's bound was its thermal noise, ε/2 = 1/s; whole angle: an
    ε dt/2 scale bound 100× its scale error).
    """
    out = run_preset_scenario(scenario, runs=PRESET_RUNS, seed=0)
    for key in ("rate", "angle"):
        r = out[key]
        assert r["n"] > 0 and r["zero_variance"] == 0, (key, r)
        assert r["beyond_5sigma"] < 0.01, (key, r)
        if key in IN_BAND.get(scenario.name, ()):
            assert 0.5 <= r["mean_z2"] <= 2.0, (key, r)
        else:
            assert r["mean_z2"] <= 2.0, (key, r)


@pytest.mark.parametrize(
    "name", ["consumer_mems_ftr", "tactical_high_q_ftr", "paper_model_ftr"]
)  # fmt: skip
def test_ftr_angle_walks_at_the_thermal_arw(name: str) -> None:
    """The FTR angle under thermal noise: mean e²/σ² in [0.5, 2] (24 seeded runs).

    Its error is the thermal force's integral, a random walk at the thermal ARW N (the
    loop's DC gain is 1), plus what the residual sense motion holds, which the PI's
    integrator gives back (the angle lags by ε Ωz/(2ω_L²), added back). Before: the
    residual's bound added up linearly through the lock acquisition, mean e²/σ² 0.0013
    (consumer_mems), 0.009 (tactical_high_q) and 0.054 (paper_model, whose angle was
    0.22 rad off: the lag).
    """
    sc = next(p for p in PRESET_SCENARIOS if p.name == name)
    r = run_preset_scenario(sc, runs=24, seed=0)["angle"]
    assert 0.5 <= r["mean_z2"] <= 2.0 and r["beyond_5sigma"] < 0.01, r
    assert r["zero_variance"] == 0, r


def test_ftr_angle_lag_is_given_back_noise_free() -> None:
    """paper_model in FTR, noise-free: the loop's lag is given back to the angle.

    The angle was 0.22 rad off after lock (the lag τ Ωz, τ = ε/(2ω_L²) = 11 s at ω_L = 0.3
    rad/s, Ωz = 0.02 rad/s); now within 1e-3 rad and within 5σ, its variance never 0.
    """
    from vibrogyro_ros.bench import consistency as bc

    sc = next(p for p in PRESET_SCENARIOS if p.name == "paper_model_ftr")
    prm = bc._preset_parameters(sc.preset)
    prm["thermal_noise"] = False
    orig = bc._preset_parameters
    try:
        bc._preset_parameters = lambda name: dict(prm)  # type: ignore[assignment]
        est, wz = bc.preset_run(sc, noise_seed=1)
    finally:
        bc._preset_parameters = orig  # type: ignore[assignment]
    ok = (est.flags & Flag.UNSETTLED) == 0
    ea = (est.angle - wz * est.t)[ok]
    assert ok.sum() > 40 and np.abs(ea).max() < 1e-3, np.abs(ea).max()
    assert np.all(est.angle_var[ok] > 0.0) and np.all(ea * ea <= 25.0 * est.angle_var[ok])


def test_whole_angle_drag_is_the_angle_error_noise_free() -> None:
    """paper_model in whole angle, noise-free: the angle's σ is the held axis's drag.

    While the loop's rate settles from 0 the forces hold an axis behind the pattern, which
    relaxes towards it at κ = ε/2 = 1/s: the angle stays 0.091 rad off after lock. Its σ
    was an ε dt/2 bound on the angle's scale (0.1 to 0.23 rad over the run); now the drag
    summed from the loop states (0.096 rad), within 10 %, also for an estimator that joins
    the running loop (its start lag from the rate, 0.11 rad) and never 0.
    """
    from vibrogyro_ros.bench import consistency as bc
    from vibrogyro_ros.core.estimators.closed_loop import ClosedLoopEstimator

    sc = next(p for p in PRESET_SCENARIOS if p.name == "paper_model_whole_angle")
    prm = bc._preset_parameters(sc.preset)
    prm["thermal_noise"] = False
    prm["duration"] = 120.0
    sim = SimCore(config=sim_config_from_parameters(prm))
    names = set(EstimatorNodeConfig.__dataclass_fields__)
    kw = {k: (tuple(v) if isinstance(v, list) else v) for k, v in prm.items() if k in names}
    ecfg = EstimatorNodeConfig(**kw).closed_loop_config()
    rows = []
    while (b := sim.next_block()) is not None:
        assert b.loop is not None
        rows.append(b.loop)
    loop = np.vstack(rows)
    wz = float(prm["omega_z"])
    for first, lo, hi in ((0, 0.8, 1.25), (30, 0.5, 1.0)):  # (joined at update 30, 58 s)
        est = ClosedLoopEstimator(ecfg).update(loop[first:])
        ok = est.t > 60.0  # (after lock)
        z2 = (est.angle - wz * est.t)[ok] ** 2 / est.angle_var[ok]
        assert ok.sum() > 20 and np.all(est.angle_var[ok] > 0.0)
        assert lo < z2.min() and z2.max() < hi, (first, z2.min(), z2.max())


def test_ftr_rate_noise_gain_is_the_continuous_loop_at_short_intervals() -> None:
    """ftr_rate_noise_gain against the continuous loop's closed form as ω_L T → 0.

    The continuous loop Ω̂ = (ω_L² + b s)/(s + ω_L)² Ωz (b = 2ω_L − ε/2) passes white noise
    of density N² as var = N² (b² ω_L² + ω_L⁴)/(4 ω_L³), so g = var T/N² → that times T.
    """
    from vibrogyro_ros.core.estimators.loop_noise import ftr_rate_noise_gain

    for eps_over_wl in (0.0, 0.2, 1.0, 3.0):
        wl, T = 100.0, 1e-5
        eps = eps_over_wl * wl
        b = 2.0 * wl - 0.5 * eps
        ref = (b * b * wl * wl + wl**4) / (4.0 * wl**3) * T
        got = ftr_rate_noise_gain(eps=eps, bandwidth=wl, interval=T)
        assert got == pytest.approx(ref, rel=5e-3), eps_over_wl
    # a loop too fast for its update rate has no stationary variance: said, not a number
    with pytest.raises(ValueError, match="unstable"):
        ftr_rate_noise_gain(eps=0.0, bandwidth=3.0, interval=1.0)


def test_forced_thermal_rate_is_consistent() -> None:
    """tactical_high_q (Q = 1e6, thermal and pick-off noise, on its steady state), 5 s."""
    sc = next(p for p in PRESET_SCENARIOS if p.name == "tactical_high_q_thermal")
    r = run_preset_scenario(sc, runs=PRESET_RUNS, seed=0)["rate"]
    assert 0.5 <= r["mean_z2"] <= 2.0 and r["beyond_5sigma"] < 0.01, r


def test_forced_thermal_angle_is_consistent() -> None:
    """The forced angle under thermal noise (tactical_high_q, 5 s): mean e²/σ² in [0.5, 2].

    Its rate errors are the pick-off's white noise plus the thermal wander of the sense
    envelope (an Ornstein-Uhlenbeck process of rate ε/2 from the deterministic start, 0.3 %
    of the rate's variance over 5 s) that, integrated, dominates the angle's error. Told the
    thermal level (the parameter file's temperature, mass, thermal_noise: ``thermal_var =
    k_B T/(m ωn²)``) the estimator states it; not told, the angle's mean e²/σ² was 11 with
    11 % beyond 5σ (checked with ``preset_run(..., thermal=False)``).
    """
    sc = next(p for p in PRESET_SCENARIOS if p.name == "tactical_high_q_thermal")
    # (each run one realized walk: 16 runs for a steady mean, 0.1 s each)
    r = run_preset_scenario(sc, runs=16, seed=0)["angle"]
    assert 0.5 <= r["mean_z2"] <= 2.0 and r["beyond_5sigma"] < 0.01, r


def test_thermal_angle_variance_is_the_ou_double_integral() -> None:
    """thermal_angle_var against the double integral of the OU covariance (scipy dblquad)."""
    from scipy.integrate import dblquad

    from vibrogyro_ros.core.estimators.forced import thermal_angle_var

    s, lam = 2.0, 0.3
    for t in (1e-3, 0.02, 1.0, 10.0):

        def cov(t1: float, t2: float) -> float:
            return s * (math.exp(-lam * abs(t2 - t1)) - math.exp(-lam * (t1 + t2)))

        ref = dblquad(cov, 0.0, t, 0.0, t, epsabs=0.0, epsrel=1e-10)[0]
        got = float(thermal_angle_var(np.array([s]), lam, np.array([t]))[0])
        assert got == pytest.approx(ref, rel=1e-6), t
