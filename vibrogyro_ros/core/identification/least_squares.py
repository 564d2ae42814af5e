"""Identification beyond the paper: the phase of the response kept, linear least squares.

The elimination of ``ϑ0`` in (35) throws away the phase of the response against the known
drive. Keeping it (:func:`demodulate`, or :func:`response_from_state`) gives the complex
steady-state amplitudes ``X`` with ``(K − ω² I + iω C) X = F``, which is *linear* in the
stiffness (and damping) entries; :func:`identify_least_squares` solves it over one or several
frequencies and reports residual, rank and condition number. A rank-deficient problem (e.g.
``h = 0``, where the drive along (1, 1) moves the mass on a line) is a result with a
``status``, not an exception.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from vibrogyro_ros.core.params import check_finite, check_positive, check_state


@dataclass(frozen=True, kw_only=True)
class Response:
    """Steady-state complex amplitudes at one drive frequency: ``x(t) = Re(X e^{iωt})``.

    Parameters
    ----------
    omega
        Drive frequency (rad/s).
    x, y
        Complex amplitudes of x and y against ``e^{iωt}`` (drive ``f sin ωt`` is
        ``Re(−i f e^{iωt})``).
    fit_residual
        RMS misfit of the sampled signal to the pure sinusoid (0 for a single state).
    """

    omega: float
    x: complex
    y: complex
    fit_residual: float = 0.0

    def __post_init__(self) -> None:
        check_positive("omega", self.omega)
        for name in ("x", "y"):
            v = complex(getattr(self, name))
            if not (math.isfinite(v.real) and math.isfinite(v.imag)):
                raise ValueError(f"{name}: must be finite, got {v!r}")


def demodulate(*, t: ArrayLike, x: ArrayLike, y: ArrayLike, omega: float) -> Response:
    """Demodulate x and y synchronously against ``cos ωt`` and ``sin ωt``.

    Least-squares fit of ``C cos ωt + S sin ωt`` to each signal; over whole periods of
    uniform samples this equals the classic ``(2/N) Σ x cos ωt``, ``(2/N) Σ x sin ωt``, and it
    stays exact for a pure sinusoid on any grid. Use samples taken after the free motion has
    decayed (it decays as ``e^{−εt/2}``).

    Parameters
    ----------
    t, x, y
        Sample times (s) and positions, equal lengths, at least 3 samples.
    omega
        Drive frequency (rad/s).
    """
    w = check_positive("omega", omega)
    tt = np.asarray(t, dtype=np.float64).reshape(-1)
    xx = np.asarray(x, dtype=np.float64).reshape(-1)
    yy = np.asarray(y, dtype=np.float64).reshape(-1)
    if not (tt.size == xx.size == yy.size):
        raise ValueError(f"t: t, x, y must have equal lengths, got {tt.size}, {xx.size}, {yy.size}")
    if tt.size < 3:
        raise ValueError(f"t: at least 3 samples are needed, got {tt.size}")
    if not (np.all(np.isfinite(tt)) and np.all(np.isfinite(xx)) and np.all(np.isfinite(yy))):
        raise ValueError("t: samples must be finite (NaN or inf found)")
    basis = np.column_stack((np.cos(w * tt), np.sin(w * tt)))
    coef, _, rank, _ = np.linalg.lstsq(basis, np.column_stack((xx, yy)), rcond=None)
    if rank < 2:
        raise ValueError("t: the samples do not resolve the drive (all at the same phase)")
    misfit = np.column_stack((xx, yy)) - basis @ coef
    rms = float(np.sqrt(np.mean(misfit * misfit)))
    # x = C cos ωt + S sin ωt = Re((C − iS) e^{iωt}).
    return Response(
        omega=w,
        x=complex(coef[0, 0], -coef[1, 0]),
        y=complex(coef[0, 1], -coef[1, 1]),
        fit_residual=rms,
    )


def response_from_state(*, state: ArrayLike, t: float, omega: float) -> Response:
    """Return the complex amplitudes from one steady-state sample at a known drive phase ``ωt``.

    ``x − iẋ/ω = X e^{iωt}`` for a pure sinusoid, so one state with its time suffices.
    """
    w = check_positive("omega", omega)
    s = check_state(state, name="state")
    rot = complex(math.cos(w * check_finite("t", t)), -math.sin(w * t))
    return Response(omega=w, x=complex(s[0], -s[2] / w) * rot, y=complex(s[1], -s[3] / w) * rot)


@dataclass(frozen=True, kw_only=True)
class LeastSquaresResult:
    """Stiffness (and optionally damping) from the linear steady-state equations.

    Parameters
    ----------
    status
        ``"ok"``, ``"underdetermined"`` (rank below the number of unknowns: e.g. the damping
        from one frequency) or ``"ill_conditioned"`` (condition number above 1e10).
    message
        Human-readable explanation of ``status``.
    k_xx, k_yy, k_xy
        Stiffness per unit mass (rad²/s²); None unless identifiable.
    c_xx, c_yy, c_xy
        Damping per unit mass (1/s): estimated when ``estimate_damping``, else the assumed
        isotropic ``ε`` (None if not identifiable).
    residual
        2-norm of the equation residual ``(K − ω²I + iωC)X − F`` over all frequencies.
    relative_residual
        ``residual`` divided by the 2-norm of the right-hand side.
    condition
        2-norm condition number of the design matrix (columns scaled to unit norm).
    rank, n_equations, n_unknowns
        Numerical rank and size of the real least-squares problem.
    omegas
        The frequencies used.
    """

    status: str
    message: str
    k_xx: float | None
    k_yy: float | None
    k_xy: float | None
    c_xx: float | None
    c_yy: float | None
    c_xy: float | None
    residual: float
    relative_residual: float
    condition: float
    rank: int
    n_equations: int
    n_unknowns: int
    estimate_damping: bool
    omegas: tuple[float, ...]

    @property
    def ok(self) -> bool:
        """True when the solution is determined."""
        return self.status == "ok"


#: Condition number above which the least-squares result is flagged.
ILL_CONDITIONED = 1e10


def identify_least_squares(
    responses: Sequence[Response],
    *,
    f: float,
    eps: float | None = None,
    estimate_damping: bool = False,
) -> LeastSquaresResult:
    """Identify the suspension by linear least squares from steady-state complex amplitudes.

    Per frequency, ``(K − ω² I + iω C) X = F`` with ``F = −i f (1, 1)`` (the drive
    ``f sin ωt`` of (28) on both axes) gives four real equations, linear in
    ``k_xx, k_yy, k_xy`` (and ``c_xx, c_yy, c_xy``).

    Parameters
    ----------
    responses
        One :class:`Response` per frequency (at least one).
    f
        Drive amplitude per unit mass, > 0.
    eps
        Known isotropic damping ``ε`` (``C = ε I``); required unless ``estimate_damping``.
    estimate_damping
        Also estimate the damping matrix (six unknowns: needs at least two frequencies).
    """
    ff = check_positive("f", f)
    resp = tuple(responses)
    if not resp:
        raise ValueError("responses: at least one frequency is needed")
    if not estimate_damping:
        if eps is None:
            raise ValueError("eps: the damping must be given unless estimate_damping=True")
        e = check_finite("eps", eps)
        if e < 0.0:
            raise ValueError(f"eps: must be >= 0, got {eps!r}")
    rows: list[NDArray[np.complex128]] = []
    rhs: list[complex] = []
    force = -1j * ff
    for r in resp:
        w = r.omega
        amp_x, amp_y = complex(r.x), complex(r.y)
        # Unknowns (k_xx, k_yy, k_xy[, c_xx, c_yy, c_xy]); rows = x and y equations.
        kx = [amp_x, 0.0, amp_y]
        ky = [0.0, amp_y, amp_x]
        if estimate_damping:
            rows.append(np.array(kx + [1j * w * v for v in kx], dtype=np.complex128))
            rows.append(np.array(ky + [1j * w * v for v in ky], dtype=np.complex128))
            rhs += [force + w * w * amp_x, force + w * w * amp_y]
        else:
            rows.append(np.array(kx, dtype=np.complex128))
            rows.append(np.array(ky, dtype=np.complex128))
            rhs += [force + (w * w - 1j * w * e) * amp_x, force + (w * w - 1j * w * e) * amp_y]
    design_complex = np.array(rows)
    rhs_complex = np.array(rhs, dtype=np.complex128)
    design = np.vstack((design_complex.real, design_complex.imag))
    bvec = np.concatenate((rhs_complex.real, rhs_complex.imag))
    n_unknowns = design.shape[1]
    norms = np.linalg.norm(design, axis=0)
    norms[norms == 0.0] = 1.0
    scaled = design / norms  # unit columns: the condition number then measures identifiability
    sol_s, _, rank, sv = np.linalg.lstsq(scaled, bvec, rcond=None)
    sol = sol_s / norms
    cond = float(sv[0] / sv[-1]) if sv.size and sv[-1] > 0.0 else math.inf
    res = float(np.linalg.norm(design @ sol - bvec))
    bnorm = float(np.linalg.norm(bvec))
    omegas = tuple(r.omega for r in resp)
    base = {
        "residual": res,
        "relative_residual": res / bnorm if bnorm > 0.0 else math.inf,
        "condition": cond,
        "rank": int(rank),
        "n_equations": int(design.shape[0]),
        "n_unknowns": int(n_unknowns),
        "estimate_damping": estimate_damping,
        "omegas": omegas,
    }
    if rank < n_unknowns:
        need = " (damping needs at least two frequencies)" if estimate_damping else ""
        return LeastSquaresResult(
            status="underdetermined",
            message=f"rank {rank} < {n_unknowns} unknowns{need}",
            k_xx=None,
            k_yy=None,
            k_xy=None,
            c_xx=None,
            c_yy=None,
            c_xy=None,
            **base,  # type: ignore[arg-type]
        )
    status, message = "ok", f"{design.shape[0]} equations, {n_unknowns} unknowns"
    if not (math.isfinite(cond) and bool(np.all(np.isfinite(sol)))):
        # responses at extreme magnitudes (overflow or underflow in the products): no
        # solution to report as one
        status, message = "ill_conditioned", "the solution is not finite (responses too extreme)"
    elif cond > ILL_CONDITIONED:
        status, message = "ill_conditioned", f"condition number {cond:.3e} > {ILL_CONDITIONED:g}"
    if estimate_damping:
        c_xx, c_yy, c_xy = (float(v) for v in sol[3:6])
    else:
        c_xx, c_yy, c_xy = e, e, 0.0
    return LeastSquaresResult(
        status=status,
        message=message,
        k_xx=float(sol[0]),
        k_yy=float(sol[1]),
        k_xy=float(sol[2]),
        c_xx=c_xx,
        c_yy=c_yy,
        c_xy=c_xy,
        **base,  # type: ignore[arg-type]
    )
