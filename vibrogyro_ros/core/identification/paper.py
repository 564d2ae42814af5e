"""The paper's identification procedure, section 6 of Bugrov (2005), reproduced exactly.

:func:`ellipse_from_state` turns one measured state into the ellipse ``a, b, φ`` (31)/(32);
:func:`candidates` gives the four triples ``(h, ωn², k_xy/m)`` of (39)/(40) and of the
mirrored parametrization (41)/(43); :func:`common_triple` keeps the triple that repeats in
tests at different ``ω``; ``k_xx/m = ωn² + h``, ``k_yy/m = ωn² − h`` (38).
:func:`identify_paper` chains them; :func:`mean_ellipse` averages many steady samples.

Every formula printed in section 6 ((32), (34), (36), (37), (39), (40), (42), (43)) was checked
numerically against the exact steady state and found correct as printed. Facts found here
(not in the paper), each covered by a test:

* ``b = |H|/(ω a)`` is the printed ``b`` of (32) without its cancellation for thin ellipses;
* the sign of ``H`` tells which parametrization is the physical one ((30) with ``b > 0`` has
  ``H = +ωab``, (41) has ``H = −ωab``); since (39) gives ``h >= 0`` and (43) ``h <= 0``, the
  measured ``sign H`` is ``sign h`` (see :attr:`CandidateSet.preferred_family`);
* with ``h = 0`` the drive direction (1, 1) is an eigenvector of the stiffness, the mass moves
  on a line (``b = 0``) and the procedure cannot identify the suspension from this drive
  (reported as ``"degenerate"``, see :data:`DEGENERATE_RATIO`).

Failures of the data (no real root of (40), no triple common to the tests, a degenerate
line-shaped ellipse) are *results* with a ``status`` and a ``message``, not exceptions.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from vibrogyro_ros.core.params import check_finite, check_positive, check_state

#: Family label of the triples from parametrization (30), eqs. (39)/(40) (``h >= 0``).
FAMILY_30 = 1
#: Family label of the triples from the mirrored parametrization (41), eqs. (43)/(40) (``h <= 0``).
FAMILY_41 = -1
#: The equation that gives each family's ``h``: (30) -> (39), mirrored (41) -> (43).
FAMILY_EQUATION = {FAMILY_30: "39", FAMILY_41: "43"}

#: Ellipses with ``b/a`` below this are treated as lines: (39) would divide by ``a b ≈ 0``.
#: The drive (28) pushes along (1, 1); it moves on a line exactly when (1, 1) is an
#: eigenvector of the stiffness, i.e. when ``h = 0``, so such a suspension is not
#: identifiable from this drive (by either method).
DEGENERATE_RATIO = 1e-8

#: Default relative tolerance for two triples of different tests to count as the same.
DEFAULT_MATCH_TOL = 1e-6


@dataclass(frozen=True, kw_only=True)
class Ellipse:
    """Ellipse of a harmonic motion at frequency ``ω`` through one measured state, eq. (32).

    Parameters
    ----------
    a, b
        Semi-major and semi-minor axes (``a >= b >= 0``).
    phi
        Angle of the major axis from Ox, in ``(−π/2, π/2]``.
    energy
        ``E = (ω²(x² + y²) + ẋ² + ẏ²)/2`` of (31).
    momentum
        ``H = x ẏ − y ẋ`` of (31); ``|H| = ω a b``.
    """

    a: float
    b: float
    phi: float
    energy: float
    momentum: float

    def __post_init__(self) -> None:
        for name in ("a", "b", "phi", "energy", "momentum"):
            check_finite(name, getattr(self, name))
        if self.b < 0.0:
            raise ValueError(f"b: must be >= 0, got {self.b!r}")
        if self.a < self.b:
            raise ValueError(f"a: must be >= b, got a={self.a!r} < b={self.b!r}")


def ellipse_from_state(*, x: float, y: float, vx: float, vy: float, omega: float) -> Ellipse:
    """Semi-axes and orientation of the forced ellipse through the state, eqs. (31)/(32).

    Parameters
    ----------
    x, y, vx, vy
        Measured position and velocity of the mass (case frame).
    omega
        Drive frequency ``ω`` (rad/s), > 0.

    Returns
    -------
    Ellipse
        ``a`` as printed in (32); ``b = |H|/(ω a)``, which equals the printed
        ``sqrt(E − sqrt(E² − ω²H²))/ω`` (their product is ``|H|/ω``) but does not lose
        digits by cancellation when the ellipse is thin; ``φ`` from the atan2 of the printed
        ``sin 2φ`` and ``cos 2φ`` (their common positive denominator drops out).
    """
    w = check_positive("omega", omega)
    xs, ys, us, vs = (check_finite(n, v) for n, v in (("x", x), ("y", y), ("vx", vx), ("vy", vy)))
    energy = 0.5 * (w * w * (xs * xs + ys * ys) + us * us + vs * vs)
    momentum = xs * vs - ys * us
    # E² − ω²H² = ((ω²(x²−y²) + ẋ²−ẏ²)/2)² + (ω²xy + ẋẏ)², a sum of squares: no negative
    # round-off under the root, unlike the printed difference.
    s2 = w * w * xs * ys + us * vs
    c2 = 0.5 * (w * w * (xs * xs - ys * ys) + us * us - vs * vs)
    root = math.hypot(s2, c2)
    a = math.sqrt(energy + root) / w
    b = abs(momentum) / (w * a) if a > 0.0 else 0.0
    phi = 0.5 * math.atan2(s2, c2)
    if phi <= -0.5 * math.pi:  # keep (−π/2, π/2]
        phi += math.pi
    return Ellipse(a=a, b=min(b, a), phi=phi, energy=energy, momentum=momentum)


@dataclass(frozen=True, kw_only=True)
class Triple:
    """One candidate ``(h, ωn², k_xy/m)`` of the paper's procedure, parametrized as in (38).

    Parameters
    ----------
    h
        Stiffness anisotropy ``(k_xx − k_yy)/(2m)`` (rad²/s²).
    omega_n_sq
        Nominal natural frequency squared ``(k_xx + k_yy)/(2m)`` (rad²/s²).
    k_xy
        Cross stiffness per unit mass (rad²/s²).
    family
        :data:`FAMILY_30` (eqs. (30)/(39)) or :data:`FAMILY_41` (mirrored (41)/(43)).
    """

    h: float
    omega_n_sq: float
    k_xy: float
    family: int = FAMILY_30

    def __post_init__(self) -> None:
        for name in ("h", "omega_n_sq", "k_xy"):
            check_finite(name, getattr(self, name))
        if self.family not in (FAMILY_30, FAMILY_41):
            raise ValueError(f"family: must be {FAMILY_30} or {FAMILY_41}, got {self.family!r}")

    @property
    def k_xx(self) -> float:
        """``k_xx/m = ωn² + h``, eq. (38)."""
        return self.omega_n_sq + self.h

    @property
    def k_yy(self) -> float:
        """``k_yy/m = ωn² − h``, eq. (38)."""
        return self.omega_n_sq - self.h

    def distance(self, other: Triple) -> float:
        """Largest component difference, relative to the larger ``|ωn²|`` (at least 1)."""
        scale = max(1.0, abs(self.omega_n_sq), abs(other.omega_n_sq))
        return (
            max(
                abs(self.h - other.h),
                abs(self.omega_n_sq - other.omega_n_sq),
                abs(self.k_xy - other.k_xy),
            )
            / scale
        )


@dataclass(frozen=True, kw_only=True)
class CandidateSet:
    """The candidates of one test at one frequency: eqs. (39), (40), (43).

    Parameters
    ----------
    omega
        Drive frequency of the test (rad/s).
    ellipse
        The measured ellipse the candidates come from.
    triples
        Four triples, family (39) first (``h >= 0``), then (43) (``h <= 0``), each family in
        ascending ``ωn²`` (the paper's table order); empty when ``status != "ok"``.
    discriminant
        Discriminant of the quadratic (40), the same for both families (NaN if degenerate).
    status
        ``"ok"``, ``"no_real_root"`` ((40) has negative discriminant, e.g. noisy a, b, φ)
        or ``"degenerate"`` (``b/a`` below :data:`DEGENERATE_RATIO`: a line or no motion;
        (39) divides by ``ab``).
    message
        Human-readable explanation of ``status``.
    preferred_family
        The parametrization that runs the ellipse in the measured direction, from the sign
        of ``H``: (30) with ``b > 0`` has ``H = +ω a b`` and (41) has ``H = −ω a b``, and the
        true triple lies in that family (checked numerically; the paper does not use this and
        selects with a second test instead). 0 when the sign of ``H`` was not given.
    """

    omega: float
    ellipse: Ellipse
    triples: tuple[Triple, ...]
    discriminant: float
    status: str
    message: str
    preferred_family: int = 0


def _family_quadratic(
    *, a: float, b: float, phi: float, omega: float, eps: float, f: float
) -> tuple[float, float, float, float, float]:
    """Coefficients of (40) for one parametrization, with ``h`` of (39) and the k_xy offset."""
    s2, c2 = math.sin(2.0 * phi), math.cos(2.0 * phi)
    sum2, dif2 = a * a + b * b, a * a - b * b
    ratio = eps * omega / (2.0 * a * b)
    h = ratio * (sum2 - dif2 * s2)
    qa = sum2 + dif2 * s2
    qb = (a**4 - b**4) * eps * omega * c2 / (a * b)
    qc = (
        sum2 * sum2 * eps * eps * omega * omega * (sum2 - dif2 * s2) / (4.0 * a * a * b * b) - f * f
    )
    return h, qa, qb, qc, ratio * dif2 * c2


def _quadratic_roots(qa: float, qb: float, qc: float) -> tuple[float, float] | None:
    disc = qb * qb - 4.0 * qa * qc
    if disc < 0.0:
        return None
    # Cancellation-free form: the root of larger magnitude first, then Vieta.
    q = -0.5 * (qb + math.copysign(math.sqrt(disc), qb))
    if q == 0.0:
        return (0.0, 0.0)
    r1, r2 = q / qa, qc / q
    return (min(r1, r2), max(r1, r2))


def candidates(
    *,
    a: float,
    b: float,
    phi: float,
    omega: float,
    eps: float,
    f: float,
    momentum: float | None = None,
) -> CandidateSet:
    """Return the four triples ``(h, ωn², k_xy/m)`` of one test, eqs. (39), (40) and (43).

    For (30): ``h`` from (39), the two roots ``u = ωn² − ω²`` of (40), then ``k_xy/m`` from
    (39). For the mirrored (41) the same formulas with the angle ``π/2 − φ`` and ``h`` of
    opposite sign (43); ``a``, ``b`` are the same.

    Parameters
    ----------
    a, b, phi
        The measured ellipse, eq. (32) (see :func:`ellipse_from_state`).
    omega, eps, f
        Drive frequency (rad/s), damping of the forcing (1/s) and drive amplitude per unit
        mass, eq. (28); all > 0.
    momentum
        The measured ``H`` of (31), optional: only its sign is used, to set
        :attr:`CandidateSet.preferred_family`.

    Returns
    -------
    CandidateSet
        With ``status`` ``"ok"`` and four triples, or an empty set and a reason.
    """
    w = check_positive("omega", omega)
    e = check_positive("eps", eps)
    ff = check_positive("f", f)
    if momentum is None:
        mom, family = w * a * b, 0
    else:
        mom = check_finite("momentum", momentum)
        family = FAMILY_30 if mom >= 0.0 else FAMILY_41
    ell = Ellipse(a=a, b=b, phi=phi, energy=0.5 * w * w * (a * a + b * b), momentum=mom)
    return _candidates_of(ell, omega=w, eps=e, f=ff, preferred=family)


def _candidates_of(
    ell: Ellipse, *, omega: float, eps: float, f: float, preferred: int
) -> CandidateSet:
    a, b = ell.a, ell.b
    if b <= DEGENERATE_RATIO * a or not math.isfinite(eps * omega / (a * b)):
        return CandidateSet(
            omega=omega,
            ellipse=ell,
            triples=(),
            discriminant=math.nan,
            status="degenerate",
            message=(
                f"omega={omega:g}: the motion is (nearly) a line (a={a:.6g}, b={b:.6g}) and "
                "(39) divides by a*b; the drive along (1, 1) gives a line when h = 0"
            ),
            preferred_family=preferred,
        )
    triples: list[Triple] = []
    disc = math.nan
    for family, angle in ((FAMILY_30, ell.phi), (FAMILY_41, 0.5 * math.pi - ell.phi)):
        h, qa, qb, qc, offset = _family_quadratic(
            a=ell.a, b=ell.b, phi=angle, omega=omega, eps=eps, f=f
        )
        disc = qb * qb - 4.0 * qa * qc
        roots = _quadratic_roots(qa, qb, qc)
        if roots is None:
            return CandidateSet(
                omega=omega,
                ellipse=ell,
                triples=(),
                discriminant=disc,
                status="no_real_root",
                message=(
                    f"omega={omega:g}: eq. (40) has no real root (discriminant {disc:.3e}); "
                    "the measured a, b, phi are not consistent with f and eps (noise?)"
                ),
                preferred_family=preferred,
            )
        for u in roots:
            triples.append(
                Triple(h=family * h, omega_n_sq=u + omega * omega, k_xy=u + offset, family=family)
            )
    return CandidateSet(
        omega=omega,
        ellipse=ell,
        triples=tuple(triples),
        discriminant=disc,
        status="ok",
        message=f"omega={omega:g}: four candidate triples",
        preferred_family=preferred,
    )


def candidates_from_state(*, state: ArrayLike, omega: float, eps: float, f: float) -> CandidateSet:
    """Return the candidates of one test from one measured state ``(x, y, ẋ, ẏ)``.

    Eqs. (31)/(32) then (39), (40), (43): :func:`ellipse_from_state` then :func:`candidates`.
    """
    s = check_state(state, name="state")
    ell = ellipse_from_state(x=s[0], y=s[1], vx=s[2], vy=s[3], omega=omega)
    return candidates(
        a=ell.a, b=ell.b, phi=ell.phi, omega=omega, eps=eps, f=f, momentum=ell.momentum
    )


@dataclass(frozen=True, kw_only=True)
class PaperResult:
    """Outcome of the paper's selection step (item 6 of the procedure).

    Parameters
    ----------
    status
        ``"ok"``; ``"single_test"`` (one frequency: the triple cannot be selected);
        ``"no_real_root"`` / ``"degenerate"`` (a test has no candidates);
        ``"no_common_triple"`` (no triple repeats within ``tol``, e.g. noise);
        ``"ambiguous"`` (more than one triple repeats, e.g. equal frequencies).
    message
        Human-readable explanation of ``status``.
    tests
        The candidate sets of every test, in input order.
    solution
        The repeated triple (mean over the tests) when ``status == "ok"``; for
        ``"no_common_triple"`` and ``"ambiguous"`` the best match, for inspection.
    mismatch
        Largest :meth:`Triple.distance` between the matched triples (NaN if none).
    tol
        The matching tolerance used.
    """

    status: str
    message: str
    tests: tuple[CandidateSet, ...]
    solution: Triple | None
    mismatch: float
    tol: float

    @property
    def ok(self) -> bool:
        """True when a unique triple was selected."""
        return self.status == "ok"


def common_triple(tests: Sequence[CandidateSet], *, tol: float = DEFAULT_MATCH_TOL) -> PaperResult:
    """Select the triple present in every test (item 6 of the paper's procedure).

    Each triple of the first test is matched with its nearest triple (same family) in every
    other test; it repeats when all those distances are at most ``tol`` (relative to ``ωn²``).

    Parameters
    ----------
    tests
        Candidate sets at different frequencies (at least two are needed to select).
    tol
        Relative matching tolerance, > 0 (noise-free data match to ~1e-12).

    Returns
    -------
    PaperResult
        Never raises for bad *data*; only for bad arguments.
    """
    tol = check_positive("tol", tol)
    sets = tuple(tests)
    if not sets:
        raise ValueError("tests: at least one candidate set is needed")
    bad = [t for t in sets if t.status != "ok"]
    if bad:
        return PaperResult(
            status=bad[0].status,
            message="; ".join(t.message for t in bad),
            tests=sets,
            solution=None,
            mismatch=math.nan,
            tol=tol,
        )
    if len(sets) == 1:
        return PaperResult(
            status="single_test",
            message=(
                "one test frequency only: its four triples cannot be told apart "
                "(the paper needs a second omega)"
            ),
            tests=sets,
            solution=None,
            mismatch=math.nan,
            tol=tol,
        )
    scored: list[tuple[float, Triple]] = []
    for cand in sets[0].triples:
        worst = 0.0
        group = [cand]
        for other in sets[1:]:
            same = [t for t in other.triples if t.family == cand.family]
            nearest = min(same, key=cand.distance)
            worst = max(worst, cand.distance(nearest))
            group.append(nearest)
        mean = Triple(
            h=float(np.mean([g.h for g in group])),
            omega_n_sq=float(np.mean([g.omega_n_sq for g in group])),
            k_xy=float(np.mean([g.k_xy for g in group])),
            family=cand.family,
        )
        scored.append((worst, mean))
    scored.sort(key=lambda s: s[0])
    hits = [s for s in scored if s[0] <= tol]
    best_mismatch, best = scored[0]
    if not hits:
        status, message = (
            "no_common_triple",
            f"no triple repeats in all {len(sets)} tests within tol={tol:g} "
            f"(closest mismatch {best_mismatch:.3e}); noisy data, or tests too alike",
        )
    elif len(hits) > 1:
        status, message = (
            "ambiguous",
            f"{len(hits)} triples repeat within tol={tol:g}; use more distinct frequencies",
        )
    else:
        status, message = "ok", f"one triple repeats in all {len(sets)} tests"
    return PaperResult(
        status=status, message=message, tests=sets, solution=best, mismatch=best_mismatch, tol=tol
    )


def mean_ellipse(*, states: ArrayLike, omega: float) -> Ellipse:
    """Average the ellipse over many steady-state samples (the paper's remark on noise).

    With unbiased measurement noise the paper suggests using mean values of ``a``, ``b`` and
    ``φ`` in (39)-(43). ``a``, ``b``, ``E`` and ``H`` are averaged directly; ``φ`` as an axis
    (the mean of ``e^{2iφ}``), since ``φ`` and ``φ ± π`` are the same ellipse.

    Parameters
    ----------
    states
        Samples ``(x, y, ẋ, ẏ)``, shape ``(k, 4)`` with ``k >= 1``, all on the forced ellipse.
    omega
        Drive frequency (rad/s).
    """
    st = np.asarray(states, dtype=np.float64)
    if st.ndim != 2 or st.shape[1] != 4 or st.shape[0] < 1:
        raise ValueError(f"states: need shape (k, 4) with k >= 1, got {st.shape}")
    ells = [ellipse_from_state(x=r[0], y=r[1], vx=r[2], vy=r[3], omega=omega) for r in st]
    two_phi = np.array([2.0 * e.phi for e in ells])
    a = float(np.mean([e.a for e in ells]))
    b = float(np.mean([e.b for e in ells]))
    phi = 0.5 * math.atan2(float(np.mean(np.sin(two_phi))), float(np.mean(np.cos(two_phi))))
    if phi <= -0.5 * math.pi:
        phi += math.pi
    return Ellipse(
        a=a,
        b=min(a, b),
        phi=phi,
        energy=float(np.mean([e.energy for e in ells])),
        momentum=float(np.mean([e.momentum for e in ells])),
    )


def identify_paper(
    *,
    omegas: Sequence[float],
    states: Sequence[ArrayLike],
    eps: float,
    f: float,
    tol: float = DEFAULT_MATCH_TOL,
) -> PaperResult:
    """Run the paper's whole procedure: measured states per test frequency → the triple.

    Parameters
    ----------
    omegas
        Drive frequencies of the tests (rad/s).
    states
        Per frequency, either one measured ``(x, y, ẋ, ẏ)`` after settling (shape ``(4,)``,
        as the paper did) or many steady samples (shape ``(k, 4)``), whose ellipses are
        averaged by :func:`mean_ellipse`. An ``(n, 4)`` array means one state per frequency.
    eps, f
        Damping and drive amplitude of the forcing (28).
    tol
        Relative matching tolerance of :func:`common_triple`.
    """
    w = [check_positive("omegas", v) for v in omegas]
    per_test = [np.asarray(s, dtype=np.float64) for s in states]
    if len(per_test) != len(w):
        raise ValueError(f"states: need one entry per frequency ({len(w)}), got {len(per_test)}")
    sets = []
    for wi, st in zip(w, per_test, strict=True):
        if st.shape == (4,):
            sets.append(candidates_from_state(state=st, omega=wi, eps=eps, f=f))
        elif st.ndim == 2 and st.shape[1] == 4:
            ell = mean_ellipse(states=st, omega=wi)
            sets.append(
                candidates(
                    a=ell.a, b=ell.b, phi=ell.phi, omega=wi, eps=eps, f=f, momentum=ell.momentum
                )
            )
        else:
            raise ValueError(f"states: each entry must have shape (4,) or (k, 4), got {st.shape}")
    return common_triple(sets, tol=tol)
