"""A whole identification campaign: one simulated test per drive frequency, then both methods.

What ``vibrogyro identify`` computes. :func:`plan_campaign` validates the simulated suspension,
the forcing (28) and the grids, and sizes every test before anything is allocated;
:func:`run_campaign` simulates each test (27)/(28) from rest, measures the state at its end
for the paper's procedure and demodulates its last periods for least squares (damping known,
and estimated).

Error messages name the inputs through ``label`` (identity by default), so that a caller with
other names for them (a command line's options) gets its own names in every message.

The inputs' ranges are the simulator's (:func:`vibrogyro_ros.core.parameters.value_range`):
beyond them the squares and products of the model overflow.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from vibrogyro_ros.core.identification.experiment import min_samples_per_period, simulate_forced
from vibrogyro_ros.core.identification.least_squares import (
    LeastSquaresResult,
    demodulate,
    identify_least_squares,
)
from vibrogyro_ros.core.identification.paper import (
    DEFAULT_MATCH_TOL,
    PaperResult,
    identify_paper,
)
from vibrogyro_ros.core.identification.settling import default_periods, explain_unsettled
from vibrogyro_ros.core.parameters import value_range
from vibrogyro_ros.core.params import Drive, ResonatorParams

__all__ = [
    "DEFAULT_SAMPLES_PER_PERIOD",
    "INITIAL_STATE",
    "MAX_SAMPLES",
    "CampaignPlan",
    "CampaignResult",
    "plan_campaign",
    "run_campaign",
]

#: Samples of one simulated identification test at most (4 states: 320 MB).
MAX_SAMPLES = 10_000_000
#: Samples per drive period unless asked otherwise (more where the resonance needs them).
DEFAULT_SAMPLES_PER_PERIOD = 64
#: Every test starts from rest, as in the paper.
INITIAL_STATE = (0.0, 0.0, 0.0, 0.0)


def _same(name: str) -> str:
    return name


@dataclass(frozen=True, kw_only=True)
class CampaignPlan:
    """The validated inputs of a campaign (made by :func:`plan_campaign`).

    Parameters
    ----------
    params
        The simulated suspension, with the forcing's damping ``c_xx = c_yy = eps``.
    eps, f
        Damping and drive amplitude per unit mass of the forcing (28).
    omegas
        Drive frequencies (rad/s), one test each.
    periods
        Whole drive periods per test before its state is measured.
    samples_per_period
        The sample grid of each test (samples per drive period).
    demod_periods
        Periods at the end of each test demodulated for least squares.
    tol
        Relative tolerance of the paper's common triple.
    periods_option
        The caller's name of ``periods`` (for the message of a test that did not settle).
    """

    params: ResonatorParams
    eps: float
    f: float
    omegas: tuple[float, ...]
    periods: int
    samples_per_period: tuple[int, ...]
    demod_periods: int
    tol: float
    periods_option: str = "periods"

    @property
    def h(self) -> float:
        """Stiffness anisotropy ``(k_xx − k_yy)/2`` of the simulated suspension (38)."""
        return 0.5 * (self.params.k_xx - self.params.k_yy)

    @property
    def omega_n_sq(self) -> float:
        """``ωn² = (k_xx + k_yy)/2`` of the simulated suspension (38)."""
        return 0.5 * (self.params.k_xx + self.params.k_yy)


@dataclass(frozen=True, kw_only=True)
class CampaignResult:
    """What a campaign measured and identified.

    Parameters
    ----------
    plan
        Its inputs.
    states
        The measured state ``(x, y, ẋ, ẏ)`` at the end of each test, in ``plan.omegas`` order.
    paper
        The paper's procedure on those states (its ``tests`` in the same order).
    least_squares, with_damping
        Least squares on the demodulated responses, with the damping known and estimated.
    """

    plan: CampaignPlan
    states: tuple[NDArray[np.float64], ...]
    paper: PaperResult
    least_squares: LeastSquaresResult
    with_damping: LeastSquaresResult


def _within(label: str, value: float, name: str) -> None:
    """The range of sim_node's parameter ``name`` (the parameter table's) for an input."""
    lo, hi = value_range("sim_node", name)
    if not lo <= value <= hi:
        raise ValueError(f"{label}: must be in [{lo:g}, {hi:g}] (as {name}), got {value:g}")


def plan_campaign(
    *,
    k_xx: float,
    k_yy: float,
    k_xy: float,
    eps: float,
    f: float,
    omegas: Sequence[float],
    periods: int | None = None,
    samples_per_period: int | None = None,
    demod_periods: int | None = None,
    tol: float = DEFAULT_MATCH_TOL,
    label: Callable[[str], str] = _same,
) -> CampaignPlan:
    """Validate a campaign's inputs and size its tests; raise ``ValueError`` naming the input.

    Parameters
    ----------
    k_xx, k_yy, k_xy
        Stiffness per unit mass of the simulated suspension (rad²/s²), positive definite.
    eps, f
        Damping (1/s) and drive amplitude per unit mass of the forcing (28), both > 0.
    omegas
        Distinct drive frequencies (rad/s), > 0.
    periods
        Whole drive periods per test, >= 1; default from the damping and ``tol``: twice the
        time the transient ``e^{−εt/2}`` takes to fall 10⁴× below ``tol``
        (:func:`.settling.default_periods`).
    samples_per_period
        Sample grid per drive period, >= 8; default :data:`DEFAULT_SAMPLES_PER_PERIOD`, or
        more where the fastest resonance needs it (:func:`min_samples_per_period`).
    demod_periods
        Periods demodulated at the end of each test, in ``[1, periods]``; default half of
        ``periods`` (at least 1).
    tol
        Relative tolerance of the paper's common triple, > 0.
    label
        The caller's name of each input, for the messages (input name -> displayed name).
    """
    ws = list(omegas)
    # the simulator's own ranges: beyond them the squares and products overflow
    _within(label("eps"), eps, "eps")
    _within(label("f"), f, "drive_amplitude")
    for w in ws:
        _within(label("omegas"), w, "identify_omegas")
    # k = ωn² ± h per unit mass: ωn and h in their ranges
    kmax = value_range("sim_node", "omega_n")[1] ** 2 + value_range("sim_node", "h")[1]
    for name, k in (("k_xx", k_xx), ("k_yy", k_yy)):
        if not abs(k) <= kmax:
            raise ValueError(f"{label(name)}: must be within ±{kmax:g}, got {k:g}")
    _within(label("k_xy"), k_xy, "k_xy")
    if eps <= 0.0:
        raise ValueError(f"{label('eps')}: must be > 0 (the free motion must decay), got {eps:g}")
    if f <= 0.0:
        raise ValueError(f"{label('f')}: must be > 0, got {f:g}")
    if any(w <= 0.0 for w in ws):
        raise ValueError(f"{label('omegas')}: frequencies must be > 0, got {ws}")
    if len(set(ws)) != len(ws):
        raise ValueError(f"{label('omegas')}: frequencies must be distinct, got {ws}")
    if tol <= 0.0:
        raise ValueError(f"{label('tol')}: must be > 0, got {tol:g}")
    if periods is None:
        periods = default_periods(eps=eps, omegas=ws, tol=tol)
    if periods < 1:
        raise ValueError(f"{label('periods')}: must be >= 1, got {periods}")
    if samples_per_period is not None and samples_per_period < 8:
        raise ValueError(f"{label('samples_per_period')}: must be >= 8, got {samples_per_period}")
    if demod_periods is not None and not 1 <= demod_periods <= periods:
        raise ValueError(
            f"{label('demod_periods')}: must be between 1 and {label('periods')} ({periods}), "
            f"got {demod_periods}"
        )
    try:
        params = ResonatorParams(k_xx=k_xx, k_yy=k_yy, k_xy=k_xy, c_xx=eps, c_yy=eps)
    except ValueError as exc:
        field, _, rest = str(exc).partition(":")
        raise ValueError(f"{label(field)}:{rest}") from None
    grids = []
    for w in ws:
        # Sized before anything is allocated: a slow drive needs many samples per period,
        # and the periods multiply them.
        need = min_samples_per_period(params, omega=w)
        total = periods * max(samples_per_period or DEFAULT_SAMPLES_PER_PERIOD, need)
        if not total <= MAX_SAMPLES:
            raise ValueError(
                f"{label('periods')}: {periods} periods at omega={w:g} need {total:.3g} "
                f"samples, more than {MAX_SAMPLES:.0e} (fewer periods, or a faster "
                f"{label('omegas')})"
            )
        spp = samples_per_period or max(DEFAULT_SAMPLES_PER_PERIOD, need)
        if spp < need:
            raise ValueError(
                f"{label('samples_per_period')}: {spp} is too coarse at omega={w:g}: the "
                f"fastest natural frequency ({params.omega_max:.6g} rad/s) needs at least {need}"
            )
        grids.append(spp)
    return CampaignPlan(
        params=params,
        eps=eps,
        f=f,
        omegas=tuple(ws),
        periods=periods,
        samples_per_period=tuple(grids),
        demod_periods=demod_periods or max(1, periods // 2),
        tol=tol,
        periods_option=label("periods"),
    )


def run_campaign(plan: CampaignPlan) -> CampaignResult:
    """Simulate every test of ``plan`` and identify the suspension by both methods."""
    states = []
    responses = []
    for w, spp in zip(plan.omegas, plan.samples_per_period, strict=True):
        run = simulate_forced(
            plan.params,
            drive=Drive.identification(omega=w, f=plan.f),
            periods=plan.periods,
            samples_per_period=spp,
            state0=INITIAL_STATE,
        )
        states.append(run.state[-1])
        t, s = run.last_periods(plan.demod_periods)
        responses.append(demodulate(t=t, x=s[:, 0], y=s[:, 1], omega=w))
    paper = explain_unsettled(
        identify_paper(omegas=plan.omegas, states=states, eps=plan.eps, f=plan.f, tol=plan.tol),
        eps=plan.eps,
        omegas=plan.omegas,
        periods=plan.periods,
        option=plan.periods_option,
    )
    return CampaignResult(
        plan=plan,
        states=tuple(states),
        paper=paper,
        least_squares=identify_least_squares(responses, f=plan.f, eps=plan.eps),
        with_damping=identify_least_squares(responses, f=plan.f, estimate_damping=True),
    )
