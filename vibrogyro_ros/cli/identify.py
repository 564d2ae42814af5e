"""``vibrogyro identify``: simulate a stiffness-identification test and identify the suspension.

Simulates the forced motion (27)/(28) of Bugrov (2005), section 6, for a given suspension,
then runs the paper's procedure (ellipse → four triples per frequency → the common triple)
and the phase-keeping least-squares method of :mod:`vibrogyro_ros.core.identification`, and
prints paper-style tables or one JSON object.
"""

from __future__ import annotations

import argparse
import sys
from typing import Any

from vibrogyro_ros.cli.common import finite_float, number, print_json, whole_number
from vibrogyro_ros.core import identification as ident
from vibrogyro_ros.core.identification.campaign import (
    INITIAL_STATE,
    CampaignResult,
    plan_campaign,
    run_campaign,
)

DESCRIPTION = """\
Simulate the stiffness-identification test of Bugrov (2005), section 6, and identify the
suspension back from the simulated motion.

What is simulated: a proof mass on an anisotropic suspension, base at rest (eq. 27), driven by
the forcing of eq. (28)

    x'' + k_xx x + k_xy y = -eps x' + f sin(omega t)
    y'' + k_xy x + k_yy y = -eps y' + f sin(omega t)

from rest (zero initial state) for --periods whole periods of the drive, once for each
--omega (by default twice as many as the free transient e^(-eps t/2) needs to fall 1e4x
below --tol; a run cut shorter fails with "transient not settled" and the --periods it
needs). All quantities are per unit mass: stiffness k in rad^2/s^2 (k/m; a natural frequency
w has k = w^2), eps in 1/s, f in m/s^2 (x, y in m), omega in rad/s. The linear model is
integrated exactly (matrix exponential), so --samples-per-period only sets the sample grid.

Then two identifications of (k_xx, k_yy, k_xy) from the simulated motion:
  * the paper's procedure: from the state (x, y, x', y') at the end of each run, the ellipse
    a, b, phi (eqs. 31-32), four candidate triples (h, omega_n^2, k_xy) per frequency
    (eqs. 39, 40, 43), the triple common to all frequencies (needs two or more), and
    k_xx = omega_n^2 + h, k_yy = omega_n^2 - h (eq. 38);
  * least squares: the phase of the response against the drive (demodulation over the last
    --demod-periods periods) makes the steady-state equations linear in the stiffness; one
    frequency suffices, and with two or more the damping is estimated too.
"""

EPILOG = """\
examples:
  vibrogyro identify                      # the paper's case 1 (defaults), tables
  vibrogyro identify --k-xx 9.95 --k-yy 10.95 --json    # the paper's case 2, JSON
  vibrogyro identify --omega 3            # one frequency: least squares only
"""


def register(subparsers: Any) -> None:
    """Add the ``identify`` sub-command to the ``vibrogyro`` parser."""
    p = subparsers.add_parser(
        "identify",
        help="simulate a stiffness-identification test (paper section 6) and identify it",
        description=DESCRIPTION,
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    add_campaign_arguments(p)
    p.add_argument("--json", action="store_true", help="print one JSON object instead of tables")
    p.set_defaults(func=run)


def add_campaign_arguments(p: argparse.ArgumentParser) -> None:
    """The options describing the simulated suspension, the forcing (28) and the method.

    Shared with ``vibrogyro trim``.
    """
    g = p.add_argument_group("simulated suspension (per unit mass)")
    g.add_argument(
        "--k-xx",
        type=finite_float,
        default=10.95,
        metavar="K",
        help="stiffness k_xx/m in rad^2/s^2 (default 10.95, the paper's case 1)",
    )
    g.add_argument(
        "--k-yy",
        type=finite_float,
        default=9.95,
        metavar="K",
        help="stiffness k_yy/m in rad^2/s^2 (default 9.95)",
    )
    g.add_argument(
        "--k-xy",
        type=finite_float,
        default=0.5,
        metavar="K",
        help="cross stiffness k_xy/m in rad^2/s^2 (default 0.5); the stiffness "
        "matrix must be positive definite",
    )
    d = p.add_argument_group("test forcing, eq. (28)")
    d.add_argument(
        "--eps",
        type=finite_float,
        default=2.0,
        help="damping of the forcing in 1/s, > 0 (default 2); the free motion "
        "decays as exp(-eps t / 2)",
    )
    d.add_argument(
        "--f",
        type=finite_float,
        default=1.0,
        help="drive amplitude per unit mass, > 0 (default 1), on both axes",
    )
    d.add_argument(
        "--omega",
        type=finite_float,
        nargs="+",
        default=[3.0, 4.0],
        metavar="W",
        help="drive frequencies in rad/s, > 0 and distinct, one run each "
        "(default 3 4); the paper's procedure needs at least two",
    )
    d.add_argument(
        "--periods",
        type=whole_number,
        default=None,
        help="whole drive periods per run before the state is measured (default: from "
        "--eps and --tol, twice the time the transient e^(-eps t/2) takes to fall 1e4x "
        "below --tol)",
    )
    d.add_argument(
        "--samples-per-period",
        type=whole_number,
        default=None,
        metavar="N",
        help="sample grid, samples per drive period (default 64, or more when a drive is "
        "much slower than the resonance: the simulator needs >= 8 samples per period of the "
        "fastest natural frequency)",
    )
    m = p.add_argument_group("identification")
    m.add_argument(
        "--demod-periods",
        type=whole_number,
        default=None,
        metavar="N",
        help="periods at the end of each run demodulated for least squares "
        "(default: the last half of the run)",
    )
    m.add_argument(
        "--tol",
        type=finite_float,
        default=ident.DEFAULT_MATCH_TOL,
        help="relative tolerance for a triple to repeat across frequencies "
        f"(default {ident.DEFAULT_MATCH_TOL:g})",
    )


#: The option that sets each input of :func:`plan_campaign`.
_OPTIONS = {"omegas": "--omega"}


def _option(name: str) -> str:
    """The command-line option of a campaign input (``k_xx`` -> ``--k-xx``)."""
    return _OPTIONS.get(name, "--" + name.replace("_", "-"))


def _triple(t: ident.Triple | None) -> dict[str, Any]:
    if t is None:
        return dict.fromkeys(("h", "omega_n_sq", "k_xx", "k_yy", "k_xy", "equation"))
    return {
        "h": t.h,
        "omega_n_sq": t.omega_n_sq,
        "k_xx": t.k_xx,
        "k_yy": t.k_yy,
        "k_xy": t.k_xy,
        "equation": ident.FAMILY_EQUATION[t.family],
    }


def _least_squares(r: ident.LeastSquaresResult) -> dict[str, Any]:
    return {
        "status": r.status,
        "message": r.message,
        "k_xx": r.k_xx,
        "k_yy": r.k_yy,
        "k_xy": r.k_xy,
        "c_xx": r.c_xx,
        "c_yy": r.c_yy,
        "c_xy": r.c_xy,
        "residual": r.residual,
        "relative_residual": r.relative_residual,
        "condition": r.condition,
        "rank": r.rank,
        "n_equations": r.n_equations,
        "n_unknowns": r.n_unknowns,
        "damping_estimated": r.estimate_damping,
    }


def _as_json(result: CampaignResult) -> dict[str, Any]:
    """The JSON object of a campaign (also what the tables print)."""
    plan, paper = result.plan, result.paper
    tests = []
    for cs, state in zip(paper.tests, result.states, strict=True):
        e = cs.ellipse
        tests.append(
            {
                "omega": cs.omega,
                "a": e.a,
                "b": e.b,
                "phi": e.phi,
                "E": e.energy,
                "H": e.momentum,
                "state": [float(v) for v in state],
                "status": cs.status,
                "message": cs.message,
                "discriminant": cs.discriminant,
                "preferred_equation": ident.FAMILY_EQUATION.get(cs.preferred_family),
                "candidates": [_triple(t) for t in cs.triples],
            }
        )
    solution: dict[str, Any] = {"status": paper.status, "message": paper.message}
    solution.update(_triple(paper.solution if paper.ok else None))
    solution["mismatch"] = paper.mismatch
    solution["tol"] = paper.tol
    if not paper.ok and paper.solution is not None:
        solution["best_match"] = _triple(paper.solution)
    least = _least_squares(result.least_squares)
    least["demod_periods"] = plan.demod_periods
    least["with_damping"] = _least_squares(result.with_damping)
    return {
        "simulated": {
            "k_xx": plan.params.k_xx,
            "k_yy": plan.params.k_yy,
            "k_xy": plan.params.k_xy,
            "h": plan.h,
            "omega_n_sq": plan.omega_n_sq,
            "eps": plan.eps,
            "f": plan.f,
            "omega": list(plan.omegas),
            "periods": plan.periods,
            "samples_per_period": list(plan.samples_per_period),
            "initial_state": list(INITIAL_STATE),
        },
        "tests": tests,
        "solution": solution,
        "least_squares": least,
    }


def identify(args: argparse.Namespace) -> dict[str, Any]:
    """Validate the options, run the campaign; return the JSON-ready result."""
    plan = plan_campaign(
        k_xx=args.k_xx,
        k_yy=args.k_yy,
        k_xy=args.k_xy,
        eps=args.eps,
        f=args.f,
        omegas=args.omega,
        periods=args.periods,
        samples_per_period=args.samples_per_period,
        demod_periods=args.demod_periods,
        tol=args.tol,
        label=_option,
    )
    return _as_json(run_campaign(plan))


def _g(v: Any, spec: str = ".10g") -> str:
    return number(v, spec)


def _print_tables(out: dict[str, Any]) -> None:
    sim = out["simulated"]
    w = sys.stdout.write
    w(
        f"Simulated suspension (per unit mass): k_xx = {_g(sim['k_xx'])}, "
        f"k_yy = {_g(sim['k_yy'])}, k_xy = {_g(sim['k_xy'])}  "
        f"(h = {_g(sim['h'])}, omega_n^2 = {_g(sim['omega_n_sq'])})\n"
        f"Forcing (28): f = {_g(sim['f'])}, eps = {_g(sim['eps'])}; zero initial state; "
        f"state measured after {sim['periods']} periods\n\n"
        "Paper's procedure, eqs. (31)-(43), 5 significant digits as printed in the paper\n"
    )
    for test in out["tests"]:
        w(
            f"\n  omega = {_g(test['omega'])}: a = {_g(test['a'], '.6g')}, "
            f"b = {_g(test['b'], '.6g')}, phi = {_g(test['phi'], '.6g')} rad\n"
        )
        if test["status"] != "ok":
            w(f"  {test['message']}\n")
            continue
        w(f"  {'omega':>6} | {'h':>9} | {'omega_n^2':>9} | {'k_xy/m':>9} | eq.\n")
        for c in test["candidates"]:
            w(
                f"  {_g(test['omega'], '.5g'):>6} | {_g(c['h'], '.5g'):>9} | "
                f"{_g(c['omega_n_sq'], '.5g'):>9} | {_g(c['k_xy'], '.5g'):>9} | ({c['equation']})\n"
            )
    sol = out["solution"]
    w(f"\nCommon triple [{sol['status']}]: {sol['message']}\n")
    if sol["status"] == "ok":
        w(
            f"  h = {_g(sol['h'])}, omega_n^2 = {_g(sol['omega_n_sq'])}, "
            f"k_xy/m = {_g(sol['k_xy'])}\n"
            f"  k_xx/m = {_g(sol['k_xx'])}, k_yy/m = {_g(sol['k_yy'])}  (eq. 38)\n"
        )
    for title, r in (
        ("Least squares, phase kept, damping known", out["least_squares"]),
        ("Least squares, damping estimated", out["least_squares"]["with_damping"]),
    ):
        w(f"\n{title} [{r['status']}]: {r['message']}\n")
        if r["k_xx"] is not None:
            w(f"  k_xx/m = {_g(r['k_xx'])}, k_yy/m = {_g(r['k_yy'])}, k_xy/m = {_g(r['k_xy'])}\n")
            if r["damping_estimated"]:
                w(f"  c_xx = {_g(r['c_xx'])}, c_yy = {_g(r['c_yy'])}, c_xy = {_g(r['c_xy'])}\n")
        w(
            f"  relative residual {_g(r['relative_residual'], '.3g')}, "
            f"condition {_g(r['condition'], '.3g')}, rank {r['rank']}/{r['n_unknowns']}\n"
        )


def run(args: argparse.Namespace) -> int:
    """Handle ``vibrogyro identify``; return the exit code."""
    out = identify(args)
    if out["solution"]["status"] == "single_test":
        sys.stderr.write(
            "vibrogyro identify: note: one --omega only; the paper's procedure needs two "
            "frequencies to select a triple (least squares reported)\n"
        )
    if args.json:
        print_json(out)
    else:
        _print_tables(out)
    return 0
