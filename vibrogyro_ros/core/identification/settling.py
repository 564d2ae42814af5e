"""How long an identification test must run: the free transient of (27)/(28) must have decayed.

Every test starts away from its forced ellipse (from rest in the paper's experiment), and
with the isotropic damping ε of (28) the free part of the motion decays as ``e^{−εt/2}``. The
ellipse measured at the test's end carries what is left of it, and the paper's triples err by
about as much (measured 1.5-3× on ``k = (15.2, 11.6, −1.7)``, ε = 0.5: 5.9e-5 for a transient
of 3.6e-5). So a test must last until the transient is :data:`SETTLE_MARGIN` times below the
matching tolerance of :func:`~vibrogyro_ros.core.identification.common_triple`:
``t ≥ 2 ln(SETTLE_MARGIN / tol) / ε``, a whole number of periods of its drive.

:func:`settling_periods` gives that length; :func:`default_periods`, twice it (least squares
demodulates the test's last half, which must be settled as well), is the default of
``vibrogyro identify --periods`` and of the identify mode's ``identify_periods``.
:func:`explain_unsettled` turns a failed common triple whose tests were too short into a
result that names the cause and the fix.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import replace

from vibrogyro_ros.core.identification.paper import PaperResult

__all__ = [
    "SETTLE_MARGIN",
    "TRANSIENT_NOT_SETTLED",
    "default_periods",
    "explain_unsettled",
    "settling_periods",
]

#: How far below the matching tolerance the transient must have decayed (1e-10 for the
#: default tolerance 1e-6: the triples then match to ~1e-10, their least-squares ones too).
SETTLE_MARGIN = 1e4
#: Status of a paper result that failed because its tests were too short.
TRANSIENT_NOT_SETTLED = "transient_not_settled"
#: Statuses a transient that has not decayed can cause.
_TRANSIENT_FAILURES = frozenset({"no_common_triple", "ambiguous", "no_real_root", "degenerate"})


def transient_left(*, eps: float, omega: float, periods: float) -> float:
    """``e^{−εt/2}`` after ``periods`` periods of the drive at ``omega`` (rad/s)."""
    return math.exp(-0.5 * eps * periods * 2.0 * math.pi / omega)


def settling_periods(*, eps: float, omegas: Sequence[float], tol: float) -> int:
    """Whole drive periods per test for the transient to fall to ``tol / SETTLE_MARGIN``.

    The longest over the test frequencies (every test gets the same number of periods; the
    slowest drive needs the most time, the fastest the most periods).
    """
    if not (eps > 0.0 and math.isfinite(eps)):
        raise ValueError(f"eps: must be finite and > 0 for a transient to decay, got {eps!r}")
    if not (tol > 0.0 and math.isfinite(tol)):
        raise ValueError(f"tol: must be finite and > 0, got {tol!r}")
    t = 2.0 * math.log(max(SETTLE_MARGIN / tol, 1.0)) / eps
    return max([1, *(math.ceil(t * w / (2.0 * math.pi) - 1e-9) for w in omegas)])


def default_periods(*, eps: float, omegas: Sequence[float], tol: float) -> int:
    """The default test length: twice :func:`settling_periods`.

    The state measured at the end needs the transient settled; least squares demodulates
    the test's last half, which must be settled too.
    """
    return 2 * settling_periods(eps=eps, omegas=omegas, tol=tol)


def explain_unsettled(
    result: PaperResult,
    *,
    eps: float,
    omegas: Sequence[float],
    periods: float,
    option: str,
) -> PaperResult:
    """``result`` with the cause and the fix when its tests were too short to have settled.

    A failure (no common triple, two of them, no real root) of tests whose transient is still
    above ``tol / SETTLE_MARGIN`` becomes :data:`TRANSIENT_NOT_SETTLED`, its message e.g.
    ``"transient not settled: e^(-eps t/2) = 3.6e-05 > tolerance 1e-06 / 10000 at omega=4.6
    after 30 periods (...); use --periods >= 68"`` (``option`` names the setting). Any other
    result is returned as is.
    """
    if result.status not in _TRANSIENT_FAILURES or not omegas:
        return result
    worst = max(omegas, key=lambda w: transient_left(eps=eps, omega=w, periods=periods))
    left = transient_left(eps=eps, omega=worst, periods=periods)
    if not left > result.tol / SETTLE_MARGIN:
        return result
    need = settling_periods(eps=eps, omegas=omegas, tol=result.tol)
    message = (
        f"transient not settled: e^(-eps t/2) = {left:.2g} > tolerance {result.tol:g} / "
        f"{SETTLE_MARGIN:g} at omega={worst:g} after {periods:g} periods "
        f"({result.status}: {result.message}); use {option} >= {need}"
    )
    return replace(result, status=TRANSIENT_NOT_SETTLED, message=message)
