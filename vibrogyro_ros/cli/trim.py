"""``vibrogyro trim``: identify the suspension, tune out h and k_xy, identify it again.

Argument parsing and printing only: the device is described by the same options as
``vibrogyro identify`` (or ``--preset``), and :func:`vibrogyro_ros.core.identification.trim.trim`
does the work.
"""

from __future__ import annotations

import argparse
import math
import sys
from typing import Any

import numpy as np

from vibrogyro_ros.cli.common import finite_float, number, print_json
from vibrogyro_ros.cli.identify import _option, add_campaign_arguments
from vibrogyro_ros.core.identification.campaign import CampaignPlan, plan_campaign
from vibrogyro_ros.core.identification.trim import Identified, PickoffNoise, TrimResult, trim
from vibrogyro_ros.core.params import ResonatorParams

DESCRIPTION = """\
Trim the simulated suspension: identify it with the paper's procedure (section 6), compute
the electrostatic tuning that removes the stiffness anisotropy h = (k_xx - k_yy)/2 and the
cross stiffness k_xy (mode matching), apply it, and identify the tuned suspension again.

The tuning is four negative springs per unit mass (an electrostatic spring only softens),
each in [0, --max-tuning]: along x, along y and along the two diagonals. A matched
suspension answers the forcing (28) along (1, 1) with a line, which no identification can
resolve; it is measured with a known probe spring (a tenth of the range) added on one
axis, taken back out of the result.
"""

#: What a device preset's identification test uses when the options do not say.
PRESET_Q = 50.0  # forcing damping eps = omega_n / 50: settles in a few hundred periods
PRESET_PERIODS = 600


def register(subparsers: Any) -> None:
    """Add the ``trim`` sub-command to the ``vibrogyro`` parser."""
    p = subparsers.add_parser(
        "trim",
        help="identify the suspension, tune out h and k_xy, identify it again",
        description=DESCRIPTION,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    add_campaign_arguments(p)
    p.add_argument(
        "--preset",
        default=None,
        metavar="NAME",
        help="a device preset (consumer_mems, paper_model, tactical_high_q, or a file) for "
        "the suspension, in place of --k-xx/--k-yy/--k-xy; its test forcing defaults to "
        f"eps = omega_n/{PRESET_Q:g}, f = eps omega_n 1e-6, omega = omega_n (1 -+ 2/{PRESET_Q:g}), "
        f"{PRESET_PERIODS} periods",
    )
    p.add_argument(
        "--max-tuning",
        type=finite_float,
        default=None,
        metavar="K",
        help="largest tuning spring per unit mass in rad^2/s^2 (default 0.1 omega_n^2)",
    )
    p.add_argument(
        "--pickoff-noise",
        type=finite_float,
        default=0.0,
        metavar="SIGMA",
        help="white pick-off noise on the identification's end states: sigma of x and y "
        "(sigma omega_n of their rates); the output then gives each identification's "
        "predicted uncertainty (default 0: noise-free)",
    )
    p.add_argument(
        "--seed", type=int, default=0, metavar="N", help="seed of the pick-off noise (0)"
    )
    p.add_argument("--json", action="store_true", help="print one JSON object")
    # None marks "not given": a preset then supplies its own test forcing.
    p.set_defaults(func=run, eps=None, f=None, omega=None, periods=None)


def _campaign(args: argparse.Namespace) -> tuple[dict[str, Any], dict[str, Any]]:
    """The suspension and the forcing options, from the preset or the identify options."""
    if args.preset is None:
        device = {"k_xx": args.k_xx, "k_yy": args.k_yy, "k_xy": args.k_xy}
        forcing = {"eps": 2.0, "f": 1.0, "omegas": [3.0, 4.0], "periods": 30}
    else:
        from vibrogyro_ros.core.noise.presets import load_preset

        pr = load_preset(args.preset)
        wn, h = float(pr["omega_n"]), float(pr.get("h", 0.0))
        device = {"k_xx": wn * wn + h, "k_yy": wn * wn - h, "k_xy": float(pr.get("k_xy", 0.0))}
        eps = wn / PRESET_Q
        forcing = {
            "eps": eps,
            "f": eps * wn * 1e-6,
            "omegas": [wn * (1.0 - 2.0 / PRESET_Q), wn * (1.0 + 2.0 / PRESET_Q)],
            "periods": PRESET_PERIODS,
        }
    for key, value in (("eps", args.eps), ("f", args.f), ("omegas", args.omega)):
        if value is not None:
            forcing[key] = value
    if args.periods is not None:
        forcing["periods"] = args.periods
    return device, forcing


def _plan(
    device: dict[str, Any], forcing: dict[str, Any], args: argparse.Namespace
) -> CampaignPlan:
    return plan_campaign(
        **device,
        **forcing,
        samples_per_period=args.samples_per_period,
        demod_periods=args.demod_periods,
        tol=args.tol,
        label=_option,
    )


def _anisotropy(i: Identified) -> dict[str, Any]:
    return {"h": i.h, "k_xy": i.k_xy, "split_hz": i.split_hz, "omega_n_sq": i.omega_n_sq,
            "method": i.method}  # fmt: skip


def _as_json(r: TrimResult) -> dict[str, Any]:
    dxx, dyy, dxy = r.tuning.delta
    t = r.tuning
    out: dict[str, Any] = {
        "before": _anisotropy(r.before),
        "after": None if r.after is None else _anisotropy(r.after),
        "tuning": {
            "s_x": t.s_x, "s_y": t.s_y, "s_plus": t.s_plus, "s_minus": t.s_minus,
            "dk_xx": dxx, "dk_yy": dyy, "dk_xy": dxy, "max_tuning": r.max_spring,
        },
        "simulated": {"before": _anisotropy(r.true_before), "after": _anisotropy(r.true_after)},
    }  # fmt: skip
    if r.after_error is not None:
        out["after_error"] = r.after_error
    if r.uncertainty_before is not None:
        sh, sk = r.uncertainty_before
        spread: dict[str, Any] = {"before": {"sigma_h": sh, "sigma_k_xy": sk}}
        if r.uncertainty_after is not None:
            ah, ak = r.uncertainty_after
            spread["after"] = {"sigma_h": ah, "sigma_k_xy": ak}
        out["uncertainty"] = spread
        # what the tuning left, in units of the identification's own uncertainty it came from
        out["residual_in_sigma"] = {"h": r.true_after.h / sh, "k_xy": r.true_after.k_xy / sk}
    return out


def run(args: argparse.Namespace) -> int:
    """Handle ``vibrogyro trim``; return the exit code."""
    device, forcing = _campaign(args)

    def replan(p: ResonatorParams) -> CampaignPlan:
        return _plan({"k_xx": p.k_xx, "k_yy": p.k_yy, "k_xy": p.k_xy}, forcing, args)

    plan = _plan(device, forcing, args)
    noise = None
    if args.pickoff_noise < 0.0:
        raise ValueError(f"--pickoff-noise: must be >= 0, got {args.pickoff_noise:g}")
    if args.pickoff_noise > 0.0:
        s = args.pickoff_noise
        wn = math.sqrt(plan.omega_n_sq)
        noise = PickoffNoise(np.array([s, s, s * wn, s * wn]), np.random.default_rng(args.seed))
    try:
        result = trim(plan, max_spring=args.max_tuning, replan=replan, noise=noise)
    except ValueError as exc:
        field, _, rest = str(exc).partition(":")
        raise ValueError(f"--max-tuning:{rest}" if field == "max_tuning" else str(exc)) from None
    out = _as_json(result)
    if args.json:
        print_json(out)
        return 0
    w = sys.stdout.write
    for key in ("before", "after"):
        a = out[key]
        if a is None:
            w(f"{key:>6}: not identified at this noise ({out['after_error']})\n")
            continue
        w(f"{key:>6}: h = {number(a['h'], '.6g')}, k_xy = {number(a['k_xy'], '.6g')} rad^2/s^2, "
          f"split {number(a['split_hz'], '.6g')} Hz ({a['method']})\n")  # fmt: skip
    t = out["tuning"]
    springs = ", ".join(f"{k} = {number(t[k], '.6g')}" for k in ("s_x", "s_y", "s_plus", "s_minus"))
    w(f"tuning: {springs} rad^2/s^2\n")
    return 0
