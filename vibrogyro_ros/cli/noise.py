"""``vibrogyro noise``: a device preset with chosen error sources, its Allan deviation and limits.

Runs an open-loop, mode-matched forced-mode record (and, with ``--free``, a free-oscillation
record) of a device preset (``vibrogyro_ros/config/presets/*.yaml``, standard ROS 2 parameter
files) with the selected noise sources, estimates the rate with the project's estimators,
computes the overlapping Allan deviation (:mod:`vibrogyro_ros.core.allan`) and reports the
angle random walk, bias instability and rate random walk beside the theoretical limits of
:mod:`vibrogyro_ros.core.limits` and their ratios. ``--bench`` prints the simulator
throughput with all sources on against the noise-free one
(:func:`~vibrogyro_ros.bench.noise.bench`).
"""

from __future__ import annotations

import argparse
import math
import os
import subprocess
import sys
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from vibrogyro_ros.allocator import tune_allocator
from vibrogyro_ros.bench.noise import bench
from vibrogyro_ros.cli.common import CliError, print_json
from vibrogyro_ros.core import limits as lim
from vibrogyro_ros.core.allan import noise_terms, overlapping_adev
from vibrogyro_ros.core.estimators import Estimates, Flag
from vibrogyro_ros.core.gaussian import NoiseWorker
from vibrogyro_ros.core.noise import (
    DriveNoise,
    ForcedExperiment,
    FreeExperiment,
    NoiseConfig,
    PickoffNoise,
    Quantizer,
    TemperatureModel,
    noise_worker,
    run_forced,
    run_free,
)
from vibrogyro_ros.core.params import ResonatorParams
from vibrogyro_ros.core.pipeline import sim_config_from_parameters, stream_bench
from vibrogyro_ros.mcap_io.runconfig import load_yaml

PRESET_DIR = Path(__file__).resolve().parents[1] / "config" / "presets"
#: Parameters the presets add to sim_node's (proposed names for the ROS side, issue 5).
NOISE_PARAMS = (
    "temperature",  # K
    "mass",  # kg
    "thermal_noise",  # bool
    "noise_seed",  # int
    "pickoff_position_density",  # m/√Hz, two-sided
    "pickoff_velocity_density",  # m/s/√Hz, two-sided
    "adc_position_lsb",  # m, 0 = off
    "adc_velocity_lsb",  # m/s, 0 = off
    "adc_position_full_scale",  # m, 0 = no saturation
    "adc_velocity_full_scale",  # m/s, 0 = no saturation
    "drive_amplitude_noise",  # 1/√Hz
    "drive_phase_noise",  # rad/√Hz
    "drive_noise_hold",  # samples
    "reference_temperature",  # K
    "temperature_coeff_omega_n",  # 1/K
    "temperature_coeff_eps",  # 1/K
)
#: Error sources selectable with --sources.
SOURCES = ("thermal", "pickoff", "adc", "drive", "temperature")

DESCRIPTION = """\
Simulate a device preset with the selected error sources and compare the Allan deviation of
the estimated rate with the theoretical limits.

What is simulated: the forced mode of Bugrov (2005), eqs. (3)-(5): y driven at omega_n to the
displacement amplitude A = drive_amplitude / (eps omega_n), constant base rate omega_z, open
loop, mode matched, started on its exact steady state (no settling transient). Sources:
  thermal      Brownian force noise, one-sided PSD 4 k_B T eps / m per axis (in the propagator)
  pickoff      white noise on x, y, x', y' (two-sided densities, units/sqrt(Hz))
  adc          quantization (LSB) and saturation of the measured state
  drive        drive amplitude / phase noise (held over drive_noise_hold samples)
  temperature  omega_n and eps moved to --temperature by the preset's linear coefficients
               (the estimator keeps the nominal values: an uncompensated instrument)

Reported: the IEEE Std 952 reading of the Allan curve (ARW N at tau = 1 s on the -1/2 slope,
bias instability at the flat minimum, rate random walk on the +1/2 slope; rad and deg units),
the limits (thermal ARW sqrt(k_B T/(m A^2 omega Q)), Cramer-Rao ARW of the pick-offs, their
root sum square) and the ratio of the measured Allan curve to the theoretical one (thermal
Gauss-Markov curve of correlation time 2/eps plus white pick-off noise), combined over the
cluster times with at least 100 independent spans in the record. A high-Q device shows its
thermal ARW only at tau >> 2Q/omega; below that its curve rises as sqrt(tau) and the ARW term
is read as absent, but the ratio to the curve still checks the same limit.
"""

EPILOG = """\
examples:
  vibrogyro noise --preset consumer_mems --sources thermal --json
  vibrogyro noise --preset tactical_high_q --sources thermal,pickoff --periods 50000
  vibrogyro noise --preset paper_model --sources pickoff --free
  vibrogyro noise --bench
presets: paper_model, consumer_mems, tactical_high_q (or a path to a parameter file)
"""


def _positive_int(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a whole number: {text!r}") from None
    if v < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {text!r}")
    return v


def _finite_float(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not math.isfinite(v):
        raise argparse.ArgumentTypeError(f"must be finite, got {text!r}")
    return v


def _sources(text: str) -> tuple[str, ...]:
    if text == "all":
        return SOURCES
    if text == "none":
        return ()
    items = tuple(s.strip() for s in text.split(",") if s.strip())
    bad = [s for s in items if s not in SOURCES]
    if bad:
        raise argparse.ArgumentTypeError(
            f"unknown source {bad[0]!r} (choose from {', '.join(SOURCES)}, all, none)"
        )
    return items


def register(subparsers: Any) -> None:
    """Add the ``noise`` sub-command to the ``vibrogyro`` parser."""
    p = subparsers.add_parser(
        "noise",
        help="simulate a device preset with noise sources; Allan deviation vs theoretical limits",
        description=DESCRIPTION,
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    _add_arguments(p)
    p.set_defaults(func=run)


def _add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--preset",
        default="consumer_mems",
        help="preset name (config/presets/NAME.yaml) or a parameter-file path "
        "(default: consumer_mems)",
    )
    p.add_argument(
        "--sources",
        type=_sources,
        default=("thermal",),
        help=f"comma-separated error sources: {', '.join(SOURCES)}, or all / none "
        "(default: thermal)",
    )
    p.add_argument(
        "--periods",
        type=_positive_int,
        default=20000,
        help="record length in resonance periods (default: 20000)",
    )
    p.add_argument(
        "--samples-per-period",
        type=_positive_int,
        default=None,
        help="samples per period (>= 8; default: the preset's)",
    )
    p.add_argument(
        "--rate", type=_finite_float, default=None, help="base rate omega_z (rad/s; preset's)"
    )
    p.add_argument(
        "--temperature", type=_finite_float, default=None, help="device temperature (K; preset's)"
    )
    p.add_argument(
        "--temperature-ramp",
        type=_finite_float,
        default=0.0,
        help="temperature input dT/dt (K/s) from --temperature on; with the 'temperature' "
        "source it moves omega_n and eps during the run (default: 0)",
    )
    p.add_argument("--seed", type=int, default=None, help="random seed (default: noise_seed)")
    p.add_argument("--free", action="store_true", help="also run the free-oscillation modes")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument(
        "--bench",
        action="store_true",
        help="print the simulator throughput with all sources on vs none (JSON) and exit",
    )
    p.add_argument(
        "--bench-samples",
        type=_positive_int,
        default=1_000_000,
        help="samples per benchmark run (default: 1000000)",
    )


# --- presets --------------------------------------------------------------------------------


def preset_path(name: str) -> Path:
    """The parameter file of a preset name, or ``name`` itself when it is a path."""
    path = Path(name)
    if path.suffix in (".yaml", ".yml") or path.exists():
        return path
    return PRESET_DIR / f"{name}.yaml"


def load_preset(name: str) -> dict[str, Any]:
    """The ``ros__parameters`` of a preset file (``/**`` or the first node's section)."""
    path = preset_path(name)
    try:
        doc = load_yaml(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        names = sorted(p.stem for p in PRESET_DIR.glob("*.yaml"))
        raise CliError(f"no preset {name!r} (known: {', '.join(names) or 'none'})") from None
    except UnicodeDecodeError:
        raise CliError(f"{path}: not UTF-8 text") from None
    except yaml.YAMLError as exc:
        raise CliError(f"{path}: not valid YAML ({exc.__class__.__name__})") from None
    if not isinstance(doc, dict) or not doc:
        raise CliError(f"{path}: not a ROS 2 parameter file")
    section = doc.get("/**", next(iter(doc.values())))
    params = section.get("ros__parameters") if isinstance(section, dict) else None
    if not isinstance(params, dict):
        raise CliError(f"{path}: no ros__parameters section")
    if params.get("mode", "forced") != "forced":
        raise CliError(f"{path}: mode {params.get('mode')!r}: noise presets use mode forced")
    return params


#: What a noise preset must state (the rest has sim_node's defaults).
REQUIRED = ("omega_n", "eps", "mass", "drive_amplitude", "omega_z")


#: The options that stand in for a preset's parameters, by parameter name.
OPTION_OF = {
    "samples_per_period": "--samples-per-period",
    "temperature": "--temperature",
    "noise_seed": "--seed",
    "omega_z": "--rate",
}


def build(
    params: dict[str, Any],
    *,
    sources: Sequence[str],
    periods: int,
    samples_per_period: int | None = None,
    rate: float | None = None,
    temperature: float | None = None,
    temperature_ramp: float = 0.0,
    seed: int | None = None,
) -> tuple[ForcedExperiment, NoiseConfig, int]:
    """The forced experiment, noise configuration and seed of a preset and selected sources.

    The preset is read as sim_node reads its parameters (:func:`sim_config_from_parameters`,
    the same checks and messages, an option's value named by its option); the experiment is
    the run's :meth:`~vibrogyro_ros.core.pipeline.SimConfig.forced_experiment`, whose limits
    apply. The seed is ``seed`` or the preset's ``noise_seed``.
    """
    given = {
        "samples_per_period": samples_per_period,
        "temperature": temperature,
        "noise_seed": seed,
        "omega_z": rate,
    }
    over: dict[str, Any] = {k: v for k, v in given.items() if v is not None}
    for key in REQUIRED:
        if key not in params and key not in over:  # (an option stands in: --rate)
            raise CliError(f"preset: missing parameter {key!r}")
    try:
        cfg = sim_config_from_parameters({**params, **over, "mode": "forced"})
    except ValueError as exc:
        name, _, why = str(exc).partition(":")
        if name in over:
            raise CliError(f"{OPTION_OF[name]}:{why}") from None
        raise
    exp = cfg.forced_experiment(rate=rate)
    if exp is None:
        raise CliError(
            "preset: noise presets need the open-loop, mode-matched forced mode (h = 0, "
            "k_xy = 0, drive_omega 0 = omega_n)"
        )
    base = cfg.noise
    noise = replace(
        base,
        thermal="thermal" in sources,
        pickoff=base.pickoff if "pickoff" in sources else PickoffNoise(),
        adc=base.adc if "adc" in sources else Quantizer(),
        drive=base.drive if "drive" in sources else DriveNoise(),
        temperature_model=base.temperature_model
        if "temperature" in sources
        else TemperatureModel(reference_temperature=base.temperature_model.reference_temperature),
        temperature_ramp=temperature_ramp,
    )
    return replace(exp, periods=periods), noise, cfg.noise_seed


# --- analysis -------------------------------------------------------------------------------


def _terms_json(terms: Any) -> dict[str, Any]:
    out: dict[str, Any] = terms.as_dict()
    return out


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
        raise CliError("record too short for an Allan deviation (raise --periods)")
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
        "terms": _terms_json(terms),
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
        raise CliError("free record too short (raise --periods)")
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


def run(args: argparse.Namespace) -> int:
    """Execute ``vibrogyro noise``."""
    if args.bench:
        if os.environ.get("OPENBLAS_NUM_THREADS") != "1":
            # Multi-threaded BLAS makes each small scipy expm ~8 ms instead of ~0.03 ms on a
            # shared 2-core machine: measure on one core, in a child with that set before
            # numpy loads (it cannot be changed once numpy is imported).
            env = dict(os.environ, OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1")
            cmd = [sys.executable, "-m", "vibrogyro_ros.cli.noise", "--bench"]
            cmd += ["--bench-samples", str(args.bench_samples)]
            proc = subprocess.run(cmd, env=env, capture_output=True, text=True, check=False)
            if proc.returncode != 0:
                raise CliError(f"benchmark child failed: {proc.stderr.strip()[-200:]}")
            sys.stdout.write(proc.stdout)
            return 0
        result: dict[str, Any] = dict(bench(n_samples=args.bench_samples))
        # The same sources through sim_node's stream core, in its default 320-sample blocks.
        result.update(stream_bench(n_samples=max(320, args.bench_samples // 5)))
        result["blas_threads"] = 1
        print_json(result)
        return 0
    params = load_preset(args.preset)
    exp, noise, seed = build(
        params,
        sources=args.sources,
        periods=args.periods,
        samples_per_period=args.samples_per_period,
        rate=args.rate,
        temperature=args.temperature,
        temperature_ramp=args.temperature_ramp,
        seed=args.seed,
    )
    rng = np.random.default_rng(seed)
    out: dict[str, Any] = {
        "preset": args.preset,
        "sources": list(args.sources),
        "seed": seed,
        "device": {
            "omega_n": exp.omega,
            "eps": exp.eps,
            "quality": exp.quality,
            "amplitude": exp.amplitude,
            "rate": exp.rate,
            "mass": noise.mass,
            "temperature": noise.temperature,
            "samples_per_period": exp.samples_per_period,
        },
        "noise": noise.describe(),
    }
    # The normals drawn on the second core, if any (the same values either way).
    with noise_worker() as pool:
        out["forced"] = forced_report(exp, noise, rng, worker=pool)
        if args.free:
            out["free"] = free_report(exp, noise, rng, worker=pool)
    if args.json:
        print_json(out)
    else:
        _print_text(out)
    return 0


def _fmt(v: Any, unit: str = "") -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "-"
    return f"{v:.4g}{unit}"


def _print_text(out: dict[str, Any]) -> None:
    d, f = out["device"], out["forced"]
    lines = [
        f"preset {out['preset']}: omega_n {d['omega_n']:.6g} rad/s, Q {d['quality']:.4g}, "
        f"A {d['amplitude']:.4g} m, m {d['mass']:.4g} kg, T {d['temperature']:.4g} K, "
        f"rate {d['rate']:.4g} rad/s",
        f"sources: {', '.join(out['sources']) or 'none'} (seed {out['seed']})",
        f"forced mode: {f['samples']} samples, {f['outputs']} outputs every "
        f"{f['output_interval']:.4g} s, scale-factor error {_fmt(f['scale_factor_error'])}",
    ]
    lim_ = f["limits"]
    lines.append(
        f"  limits: thermal ARW {_fmt(lim_['thermal_arw'])} rad/√s "
        f"({_fmt(lim_['thermal_arw_deg_per_sqrt_h'])} °/√h), Cramér–Rao "
        f"{_fmt(lim_['crb_arw'])} rad/√s ({_fmt(lim_['crb_arw_deg_per_sqrt_h'])} °/√h), "
        f"correlation time 2/eps = {_fmt(lim_['correlation_time'])} s"
    )
    for name, label, unit in (
        ("arw", "ARW", "deg_per_sqrt_h"),
        ("bias_instability", "bias instability", "deg_per_h"),
        ("rrw", "rate random walk", "deg_per_h_sqrt_h"),
    ):
        term = f["terms"][name]
        if term is None:
            lines.append(f"  {label}: not present in the curve")
        else:
            lines.append(
                f"  {label}: {term['value']:.4g} [{term['lo']:.4g}, {term['hi']:.4g}] "
                f"({term[unit]:.4g} {unit.replace('_', ' ')}), tau {term['tau_min']:.3g}"
                f"–{term['tau_max']:.3g} s"
            )
    lines.append(
        f"  measured / theoretical Allan deviation: {_fmt(f['allan_ratio'])}; "
        f"ARW / limit: {_fmt(f['arw_ratio'])}"
    )
    if "free" in out:
        fr = out["free"]
        lines.append(
            f"free mode: {fr['outputs']} outputs, rate std {_fmt(fr['rate_std'])} rad/s "
            f"({_fmt(fr['rate_std_ratio'])}× CRB), angle std {_fmt(fr['angle_std'])} rad "
            f"({_fmt(fr['angle_std_ratio'])}× CRB); with angle_average "
            f"{_fmt(fr['angle_average_std'])} rad ({_fmt(fr['angle_average_std_ratio'])}× CRB)"
        )
        if fr["rate_fusion_std"] is not None:
            lines.append(
                f"  with rate_fusion: rate std {_fmt(fr['rate_fusion_std'])} rad/s "
                f"({_fmt(fr['rate_fusion_std_ratio'])}× CRB)"
            )
    sys.stdout.write("\n".join(lines) + "\n")


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``noise`` on its own (``python -m vibrogyro_ros.cli.noise``), as ``vibrogyro noise``."""
    from vibrogyro_ros.cli.main import _Parser

    parser = _Parser(
        prog="vibrogyro noise",
        description=DESCRIPTION,
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    _add_arguments(parser)
    tune_allocator()
    args = parser.parse_args(argv)
    try:
        return run(args)
    except (CliError, ValueError, OSError) as exc:
        sys.stderr.write(f"vibrogyro noise: error: {exc}\n")
        return 2


if __name__ == "__main__":
    sys.exit(main())
