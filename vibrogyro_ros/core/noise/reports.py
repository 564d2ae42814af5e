"""Reports of an experiment: its Allan reading beside its limits, as JSON-able dicts.

:func:`forced_report` runs a :class:`~vibrogyro_ros.core.noise.ForcedExperiment`, reads its
rate's overlapping Allan deviation (:mod:`vibrogyro_ros.core.allan`, IEEE 952 terms) and
compares it with the experiment's limits (:func:`~vibrogyro_ros.core.limits.compare_with_limits`);
:func:`free_report` runs a free-oscillation record of the same device against its
Cramér–Rao bounds. ``vibrogyro noise`` prints them.
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Any

import numpy as np

from vibrogyro_ros.core import limits as lim
from vibrogyro_ros.core.allan import noise_terms, overlapping_adev
from vibrogyro_ros.core.estimators import Estimates, Flag
from vibrogyro_ros.core.gaussian import NoiseWorker
from vibrogyro_ros.core.noise.experiments import (
    ForcedExperiment,
    FreeExperiment,
    run_forced,
    run_free,
)
from vibrogyro_ros.core.noise.models import NoiseConfig
from vibrogyro_ros.core.params import ResonatorParams


def forced_report(
    exp: ForcedExperiment,
    noise: NoiseConfig,
    rng: np.random.Generator,
    *,
    worker: NoiseWorker | None = None,
) -> dict[str, Any]:
    """Run the forced record and compare its Allan deviation with the limits."""
    est = run_forced(exp, noise, rng, worker=worker)
    out_of_range = int(np.sum((est.flags & np.uint8(Flag.OUT_OF_RANGE)) != 0))
    rate = est.rate[np.isfinite(est.rate)]
    if rate.size < 8:
        raise ValueError("record too short for an Allan deviation (raise --periods)")
    tau0 = exp.output_step * exp.dt
    res = overlapping_adev(rate, tau0=tau0)
    terms = noise_terms(res)
    limits = exp.limits(noise)
    cmp = lim.compare_with_limits(res, arw=terms.arw, limits=limits, eps=exp.eps)
    return {
        "samples": exp.n_samples,
        "outputs": int(rate.size),
        "output_interval": tau0,
        "record_duration": exp.n_samples * exp.dt,
        "mean_rate": float(np.mean(rate)),
        "true_rate": exp.rate,
        "scale_factor_error": float(np.mean(rate)) / exp.rate - 1.0 if exp.rate else None,
        # Outputs on the wrong branch of (4) (e.g. a detuned, uncompensated device).
        "out_of_range_outputs": out_of_range,
        "terms": terms.as_dict(),
        "limits": {
            **limits,
            # τ ≪ 2/ε: σ = N √(τ/3)/T_c, the IEEE rate-random-walk form with K = N/T_c.
            "thermal_rrw_short_tau": limits["thermal_arw"] / limits["correlation_time"],
            **lim.limits_deg_per_sqrt_h(limits),
        },
        "allan_ratio": math.nan if cmp.allan_ratio is None else cmp.allan_ratio,
        "arw_ratio": cmp.arw_ratio,
        "allan": {
            "tau": res.tau.tolist(),
            "adev": res.adev.tolist(),
            "theory": cmp.theory.tolist(),
        },
    }


def free_report(
    exp: ForcedExperiment,
    noise: NoiseConfig,
    rng: np.random.Generator,
    *,
    worker: NoiseWorker | None = None,
) -> dict[str, Any]:
    """A free-oscillation record of the same device: per-output scatter vs the CRB."""
    q = exp.quality
    # The free oscillation decays as e^{−εt/2}: keep the record within ~2/ε (Q/π periods).
    # Below Q = 100 that is too short for a free record: use the paper's free modes (§3–4,
    # ε = 0, so no thermal noise either: no dissipation, no fluctuation).
    undamped = q < 100.0
    params = ResonatorParams.isotropic(omega_n=exp.omega) if undamped else exp.params
    cap = exp.periods if undamped else math.ceil(q / math.pi)
    periods = int(max(64, min(exp.periods, cap)))
    free = FreeExperiment(
        params=params,
        a=exp.amplitude,
        b=0.2 * exp.amplitude,
        rate=exp.rate,
        samples_per_period=max(32, exp.samples_per_period),
        periods=periods,
        still_periods=16,
    )
    # One record, through the paper's estimator and the one with angle_average (and
    # rate_fusion, which needs an isotropic resonator).
    seed = int(rng.integers(2**63))
    est = run_free(free, noise, np.random.default_rng(seed), worker=worker)
    p = free.params
    fusion = p.is_isotropic_stiffness and p.is_isotropic_damping
    better = replace(free, angle_average=True, rate_fusion=fusion)
    est_avg = run_free(better, noise, np.random.default_rng(seed), worker=worker)
    t_move = (free.still_periods + 2) * 2.0 * math.pi / exp.params.omega_n
    sel = (est.t > t_move) & np.isfinite(est.rate)
    if int(np.sum(sel)) < 8:
        raise ValueError("free record too short (raise --periods)")
    rate = est.rate[sel]
    t_still = free.still_periods * 2.0 * math.pi / exp.omega

    def angle_scatter(e: Estimates) -> float:
        ang = e.angle[sel] + exp.rate * (e.t[sel] - t_still)
        return float(np.std(np.diff(ang))) / math.sqrt(2.0)

    angle_std = angle_scatter(est)
    angle_avg_std = angle_scatter(est_avg)
    bounds = free.limits(noise)
    # The bounds are for the starting amplitude; a damped pattern decays as e^{−εt/2} and
    # both bounds scale as 1/amplitude: compare with their RMS over the outputs used.
    eps = 0.0 if undamped else exp.eps
    decay = float(np.sqrt(np.mean(np.exp(eps * est.t[sel]))))
    rate_b, angle_b = bounds["rate_std"] * decay, bounds["angle_std"] * decay

    fused_std = float(np.std(est_avg.rate[sel])) if fusion else None

    def ratio(std: float, bound: float) -> float | None:
        return std / bound if bound > 0.0 else None

    return {
        "periods": periods,
        "damping": eps,
        "outputs": int(rate.size),
        "rate_bias": float(np.mean(rate)) - exp.rate,
        "rate_std": float(np.std(rate)),
        "angle_std": angle_std,
        "angle_average_std": angle_avg_std,
        "crb": bounds,
        "crb_decay_factor": decay,
        "rate_std_ratio": ratio(float(np.std(rate)), rate_b),
        "angle_std_ratio": ratio(angle_std, angle_b),
        "angle_average_std_ratio": ratio(angle_avg_std, angle_b),
        "rate_fusion_std": fused_std,
        "rate_fusion_std_ratio": None if fused_std is None else ratio(fused_std, rate_b),
        "note": "per-output scatter against the bounds at the outputs' (decayed) amplitude; "
        "the Cramér–Rao bounds count pick-off and ADC noise only; angle: eq. (8) at the "
        "reference sample, angle_average / rate_fusion: the estimator's options",
    }
