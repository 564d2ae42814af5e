"""``vibrogyro noise``: a device preset with chosen error sources, its Allan deviation and limits.

Arguments and printing only. The preset is read into a forced experiment by
:mod:`vibrogyro_ros.core.noise.presets`, run and reported (Allan terms, limits, their
ratios; with ``--free`` a free-oscillation record too) by :mod:`vibrogyro_ros.core.noise.reports`.
``--bench`` prints the simulator throughput with all sources on against the noise-free one
(:func:`~vibrogyro_ros.bench.noise.bench`, and sim_node's stream core).
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
from collections.abc import Sequence
from typing import Any

import numpy as np

from vibrogyro_ros.allocator import tune_allocator
from vibrogyro_ros.bench.noise import bench, stream_bench
from vibrogyro_ros.cli.common import CliError, finite_float, number, positive_int, print_json
from vibrogyro_ros.core.noise import noise_worker
from vibrogyro_ros.core.noise.presets import SOURCES, OverrideError, build, load_preset
from vibrogyro_ros.core.noise.reports import forced_report, free_report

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
        type=positive_int,
        default=20000,
        help="record length in resonance periods (default: 20000)",
    )
    p.add_argument(
        "--samples-per-period",
        type=positive_int,
        default=None,
        help="samples per period (>= 8; default: the preset's)",
    )
    p.add_argument(
        "--rate", type=finite_float, default=None, help="base rate omega_z (rad/s; preset's)"
    )
    p.add_argument(
        "--temperature", type=finite_float, default=None, help="device temperature (K; preset's)"
    )
    p.add_argument(
        "--temperature-ramp",
        type=finite_float,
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
        type=positive_int,
        default=1_000_000,
        help="samples per benchmark run (default: 1000000)",
    )


#: The options that stand in for a preset's parameters, by parameter name.
OPTION_OF = {
    "samples_per_period": "--samples-per-period",
    "temperature": "--temperature",
    "noise_seed": "--seed",
    "omega_z": "--rate",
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
    try:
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
    except OverrideError as exc:  # named by its option, not by the preset parameter
        raise CliError(f"{OPTION_OF[exc.parameter]}:{exc.reason}") from None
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
    text = number(v, ".4g")
    return text if text == "-" else text + unit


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
