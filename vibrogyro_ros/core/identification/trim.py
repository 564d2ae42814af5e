"""Trimming: electrostatic tuning that removes the identified anisotropy (mode matching).

Tuning electrodes are modelled as adjustable **negative** springs (an electrostatic
parallel-plate spring only softens), per unit mass and each within ``[0, max_spring]``:
``s_x`` along x, ``s_y`` along y, and ``s_plus``, ``s_minus`` along the diagonals
``(1, ±1)/√2``. Together they add

    Δk_xx = −s_x − (s_plus + s_minus)/2,  Δk_yy = −s_y − (s_plus + s_minus)/2,
    Δk_xy = −(s_plus − s_minus)/2

so ``h = (k_xx − k_yy)/2`` is removed by ``s_x − s_y = 2h`` and ``k_xy`` by
``s_plus − s_minus = 2 k_xy``; :func:`tuning_for` takes the smallest such springs (one of
each pair zero). :func:`trim` identifies the simulated suspension by the paper's procedure
(section 6; least squares where it cannot select a triple, e.g. an already matched
suspension, whose response to the forcing (28) is a line and (39) divides by b = 0),
applies the tuning, and identifies again, with a known probe spring on one axis (the
matched suspension's line response identifies nothing), taken back out of the result.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np

from vibrogyro_ros.core.arrays import FloatArray
from vibrogyro_ros.core.identification.campaign import (
    CampaignPlan,
    CampaignResult,
    run_campaign,
)
from vibrogyro_ros.core.identification.paper import identify_paper
from vibrogyro_ros.core.params import ResonatorParams, check_nonneg

#: Largest tuning spring when none is given, as a fraction of ωn².
DEFAULT_MAX_SPRING_FRACTION = 0.1
#: The probe spring of a matched suspension's identification, as a fraction of the range.
PROBE_FRACTION = 0.1


@dataclass(frozen=True, kw_only=True)
class Tuning:
    """Negative tuning springs per unit mass (rad²/s²), each ``>= 0``."""

    s_x: float = 0.0
    s_y: float = 0.0
    s_plus: float = 0.0
    s_minus: float = 0.0

    def __post_init__(self) -> None:
        for name in ("s_x", "s_y", "s_plus", "s_minus"):
            check_nonneg(name, getattr(self, name))

    @property
    def delta(self) -> tuple[float, float, float]:
        """``(Δk_xx, Δk_yy, Δk_xy)`` the springs add to the suspension."""
        diag = 0.5 * (self.s_plus + self.s_minus)
        return -self.s_x - diag, -self.s_y - diag, -0.5 * (self.s_plus - self.s_minus)

    def apply(self, params: ResonatorParams) -> ResonatorParams:
        """The suspension with the springs added."""
        dxx, dyy, dxy = self.delta
        return replace(
            params, k_xx=params.k_xx + dxx, k_yy=params.k_yy + dyy, k_xy=params.k_xy + dxy
        )


def tuning_for(*, h: float, k_xy: float, max_spring: float) -> Tuning:
    """The smallest springs removing ``h`` and ``k_xy``; ``ValueError`` beyond the range."""
    t = Tuning(
        s_x=max(2.0 * h, 0.0),
        s_y=max(-2.0 * h, 0.0),
        s_plus=max(2.0 * k_xy, 0.0),
        s_minus=max(-2.0 * k_xy, 0.0),
    )
    for name in ("s_x", "s_y", "s_plus", "s_minus"):
        v = getattr(t, name)
        if v > max_spring:
            raise ValueError(
                f"max_tuning: the trim needs {name} = {v:.6g} rad^2/s^2, beyond the tuning "
                f"range {max_spring:.6g} (h = {h:.6g}, k_xy = {k_xy:.6g})"
            )
    return t


@dataclass(frozen=True, kw_only=True)
class Identified:
    """An identified (or true) suspension's anisotropy, and the method that gave it."""

    h: float
    k_xy: float
    omega_n_sq: float
    method: str

    @property
    def split_hz(self) -> float:
        """The frequency split of the two principal modes (Hz)."""
        half = math.hypot(self.h, self.k_xy)
        hi = math.sqrt(self.omega_n_sq + half)
        lo = math.sqrt(max(self.omega_n_sq - half, 0.0))
        return (hi - lo) / (2.0 * math.pi)


def identified(result: CampaignResult) -> Identified:
    """The campaign's suspension: the paper's common triple, else least squares.

    ``ValueError`` when neither identified it.
    """
    paper = result.paper
    if paper.ok and paper.solution is not None:
        s = paper.solution
        return Identified(h=s.h, k_xy=s.k_xy, omega_n_sq=s.omega_n_sq, method="paper")
    ls = result.least_squares
    if ls.ok and ls.k_xx is not None and ls.k_yy is not None and ls.k_xy is not None:
        return Identified(
            h=0.5 * (ls.k_xx - ls.k_yy),
            k_xy=ls.k_xy,
            omega_n_sq=0.5 * (ls.k_xx + ls.k_yy),
            method="least_squares",
        )
    raise ValueError(f"identification: failed ({paper.message}; {ls.message})")


def truth(params: ResonatorParams) -> Identified:
    """The simulated suspension's own anisotropy (what the simulator knows)."""
    return Identified(
        h=0.5 * (params.k_xx - params.k_yy),
        k_xy=params.k_xy,
        omega_n_sq=0.5 * (params.k_xx + params.k_yy),
        method="simulated",
    )


@dataclass(frozen=True, kw_only=True)
class TrimResult:
    """Identification before and after trimming, the tuning, and the simulated truths."""

    before: Identified
    #: None when the noisy re-identification failed (``after_error`` says why)
    after: Identified | None
    tuning: Tuning
    max_spring: float
    true_before: Identified
    true_after: Identified
    #: (σ_h, σ_k_xy) the identification predicts for itself with pick-off noise, else None
    uncertainty_before: tuple[float, float] | None = None
    uncertainty_after: tuple[float, float] | None = None
    after_error: str | None = None


@dataclass(frozen=True)
class PickoffNoise:
    """White pick-off noise on the identification's end states: σ of ``x, y, ẋ, ẏ``."""

    sigma: FloatArray
    rng: np.random.Generator


Uncertainty = tuple[float, float] | None


def _identify(plan: CampaignPlan, noise: PickoffNoise | None) -> tuple[Identified, Uncertainty]:
    if noise is None:
        return identified(run_campaign(plan)), None
    r = identify_noisy(plan, sigma=noise.sigma, rng=noise.rng)
    return r.identified, (r.sigma_h, r.sigma_k_xy)


def _probed(
    params: ResonatorParams,
    replan: Callable[[ResonatorParams], CampaignPlan],
    *,
    probe: float,
    on_x: bool,
    noise: PickoffNoise | None = None,
) -> tuple[Identified, Uncertainty]:
    """Identify ``params`` with a known probe spring added on x (or y), then take it out."""
    extra = Tuning(s_x=probe) if on_x else Tuning(s_y=probe)
    got, spread = _identify(replan(extra.apply(params)), noise)
    # the probe lowers k_xx (k_yy) by ``probe``: h by ∓probe/2, ωn² by probe/2
    return replace(
        got,
        h=got.h + (0.5 if on_x else -0.5) * probe,
        omega_n_sq=got.omega_n_sq + 0.5 * probe,
        method=f"{got.method}+probe",
    ), spread


def trim(
    plan: CampaignPlan,
    *,
    max_spring: float | None = None,
    replan: Callable[[ResonatorParams], CampaignPlan],
    noise: PickoffNoise | None = None,
) -> TrimResult:
    """Identify ``plan``'s suspension, tune it, identify it again.

    ``max_spring`` is the tuning range (rad²/s²; default 10 % of ωn²); ``replan`` makes the
    same campaign for another suspension (so its validation, with the caller's names,
    applies to the tuned one too). A matched suspension answers the forcing (28) with a
    line, which neither method identifies: it is measured with a known probe spring (a tenth
    of the range) added on an axis with room for it, and the probe taken back out. With
    ``noise``, both identifications read noisy end states (:func:`identify_noisy`) and the
    result carries their predicted uncertainty.
    """
    wn2 = plan.omega_n_sq
    limit = DEFAULT_MAX_SPRING_FRACTION * wn2 if max_spring is None else max_spring
    check_nonneg("max_tuning", limit)
    probe = PROBE_FRACTION * limit
    try:
        before, spread_before = _identify(plan, noise)
    except ValueError:
        before, spread_before = _probed(plan.params, replan, probe=probe, on_x=True, noise=noise)
    tuning = tuning_for(h=before.h, k_xy=before.k_xy, max_spring=limit)
    tuned = tuning.apply(plan.params)
    on_x = tuning.s_x + probe <= limit
    after: Identified | None
    after_error = None
    try:
        after, spread_after = _probed(tuned, replan, probe=probe, on_x=on_x, noise=noise)
    except ValueError as exc:
        if noise is None:
            raise
        # the tuning stands; only its check is inconclusive at this noise
        after, spread_after, after_error = None, None, str(exc)
    return TrimResult(
        uncertainty_before=spread_before,
        uncertainty_after=spread_after,
        after_error=after_error,
        before=before,
        after=after,
        tuning=tuning,
        max_spring=limit,
        true_before=truth(plan.params),
        true_after=truth(tuned),
    )


@dataclass(frozen=True, kw_only=True)
class NoisyIdentification:
    """The paper's procedure on pick-off states with white noise, and its predicted spread.

    ``sigma_h``, ``sigma_k_xy`` are the identification's own uncertainty: the measured
    states' noise (σ per component) propagated linearly through the procedure (its
    derivatives by central differences at the true states).
    """

    identified: Identified
    sigma_h: float
    sigma_k_xy: float


def _paper_hk(plan: CampaignPlan, states: list[FloatArray], tol: float) -> tuple[float, float]:
    res = identify_paper(omegas=plan.omegas, states=states, eps=plan.eps, f=plan.f, tol=tol)
    if not (res.ok and res.solution is not None):
        raise ValueError(f"identification: failed ({res.message})")
    return res.solution.h, res.solution.k_xy


def identify_noisy(
    plan: CampaignPlan, *, sigma: FloatArray, rng: np.random.Generator, tol: float = 1e-2
) -> NoisyIdentification:
    """Identify ``plan``'s suspension from its end states plus N(0, σ²) pick-off noise.

    ``sigma`` holds σ of ``x, y, ẋ, ẏ``; ``tol`` is the common triple's tolerance, wider
    than the noise-free default since the tests' triples now differ by the noise.
    """
    sig = np.asarray(sigma, dtype=np.float64).reshape(4)
    true = [np.asarray(s, dtype=np.float64) for s in run_campaign(plan).states]
    jac = np.empty((2, 4 * len(true)))
    for i in range(len(true)):
        for c in range(4):
            step = 1e-3 * sig[c] if sig[c] > 0.0 else 0.0
            if step == 0.0:
                jac[:, 4 * i + c] = 0.0
                continue
            up = [t.copy() for t in true]
            dn = [t.copy() for t in true]
            up[i][c] += step
            dn[i][c] -= step
            hu, ku = _paper_hk(plan, up, tol)
            hd, kd = _paper_hk(plan, dn, tol)
            jac[:, 4 * i + c] = ((hu - hd) / (2 * step), (ku - kd) / (2 * step))
    var = (jac**2) @ np.tile(sig**2, len(true))
    measured = [t + sig * rng.standard_normal(4) for t in true]
    res = identify_paper(omegas=plan.omegas, states=measured, eps=plan.eps, f=plan.f, tol=tol)
    if not (res.ok and res.solution is not None):
        raise ValueError(f"identification: failed with noise ({res.message})")
    sol = res.solution
    return NoisyIdentification(
        identified=Identified(h=sol.h, k_xy=sol.k_xy, omega_n_sq=sol.omega_n_sq, method="paper"),
        sigma_h=float(np.sqrt(var[0])),
        sigma_k_xy=float(np.sqrt(var[1])),
    )
