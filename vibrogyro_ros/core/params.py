"""Validated, immutable parameters of the resonator model, eq. (1) of Bugrov (2005).

All quantities are *per unit mass* and in SI-consistent units (rad/s, rad²/s², 1/s, m/s²):
the model never needs the mass itself except for noise (see :mod:`vibrogyro_ros.core.noise`).

Every dataclass validates itself on construction and raises :class:`ValueError` whose
message starts with the offending field name, so that a ROS parameter callback can reuse
the same check and hand the message back as ``SetParametersResult.reason``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, fields
from typing import Any, TypeGuard

import numpy as np
from numpy.typing import ArrayLike, NDArray

#: Fewest samples per resonance period accepted by the propagator and the estimators.
MIN_SAMPLES_PER_PERIOD = 8.0

#: Boltzmann constant (J/K), exact in the 2019 SI.
BOLTZMANN = 1.380649e-23


def is_real(v: object) -> bool:
    """A real number (int or float, numpy's too), not a bool."""
    return isinstance(v, int | float | np.integer | np.floating) and not isinstance(v, bool)


def _is_int(v: object) -> TypeGuard[int | np.integer[Any]]:
    # a bool is an int subclass, and no integer here
    return isinstance(v, int | np.integer) and not isinstance(v, bool)


#: What each annotated field kind must hold, as :func:`check_field_types` says it.
_KINDS = {
    "float": "a number",
    "int": "an integer",
    "bool": "true or false",
    "str": "a string",
    "tuple[float, ...]": "a list of numbers",
    "tuple[float, float, float, float]": "a list of numbers",
}


def check_field_types(obj: Any) -> None:
    """``ValueError`` naming the first field of dataclass ``obj`` not of its annotated kind.

    Parameter files and recordings are YAML and JSON, where a value can arrive as null, a
    word or a list where a number is meant (``float()`` then raised a TypeError or an
    unnamed ValueError). Annotations are the strings of ``from __future__ import
    annotations``; fields of other kinds are left to their own checks.
    """
    for f in fields(obj):
        kind = f.type if isinstance(f.type, str) else getattr(f.type, "__name__", "")
        if kind not in _KINDS:
            continue
        v = getattr(obj, f.name)
        if kind == "float":
            ok = is_real(v)
        elif kind == "int":
            ok = _is_int(v)
        elif kind == "bool":
            ok = isinstance(v, bool | np.bool_)
        elif kind == "str":
            ok = isinstance(v, str)
        else:
            ok = isinstance(v, tuple | list) and all(is_real(x) for x in v)
        if not ok:
            raise ValueError(f"{f.name}: must be {_KINDS[kind]}, got {v!r}")


def format_number(v: float) -> str:
    """A range bound as messages and docs print it: an integer whole, a float in ``g`` form."""
    return str(v) if isinstance(v, int) else f"{v:g}"


def check_ranges(values: Mapping[str, Any], ranges: Mapping[str, tuple[float, float]]) -> None:
    """``ValueError`` naming the first of ``values`` outside its ``[lo, hi]`` in ``ranges``.

    A list value has each element checked; NaN is outside every range, and a value that is
    not a number is refused too. Names absent from ``values`` are skipped. The one range
    check of the configurations and the nodes alike, with the parameter table's ranges
    (:func:`vibrogyro_ros.core.parameters.ranges`).
    """
    for name, (lo, hi) in ranges.items():
        if name not in values:
            continue
        v = values[name]
        for x in v if isinstance(v, tuple | list) else (v,):
            if not is_real(x):
                raise ValueError(f"{name}: must be a number, got {x!r}")
            if not lo <= x <= hi:
                raise ValueError(
                    f"{name}: must be in [{format_number(lo)}, {format_number(hi)}], got {x!r}"
                )


def check_finite(name: str, value: float) -> float:
    """Return ``value`` as a float; ``ValueError`` naming ``name`` if NaN or infinite."""
    v = float(value)
    if not math.isfinite(v):
        raise ValueError(f"{name}: must be finite, got {value!r}")
    return v


def check_nonneg(name: str, value: float) -> float:
    """Return ``value`` as a float; ``ValueError`` naming ``name`` unless finite and >= 0."""
    v = check_finite(name, value)
    if v < 0.0:
        raise ValueError(f"{name}: must be >= 0, got {value!r}")
    return v


def check_int(name: str, value: object, lo: int, hi: int | None = None) -> int:
    """Return ``value`` as an int; ``ValueError`` naming ``name`` unless in ``[lo, hi]``.

    ``hi`` None means no upper bound. Python and numpy integers pass; a bool (an int
    subclass) does not.
    """
    if not _is_int(value) or int(value) < lo:
        raise ValueError(f"{name}: must be an integer >= {lo}, got {value!r}")
    if hi is not None and int(value) > hi:
        raise ValueError(f"{name}: must be at most {hi}, got {value!r}")
    return int(value)


#: Largest ``|value|`` of a state or force the estimators and the simulator's set-up take.
#: Eq. (22) weights by r⁴ and the forced estimator multiplies amplitudes, so states of 1e80
#: gave NaN rates through overflow; 1e30 leaves 60 orders of magnitude for those powers
#: and is no physical gyro in any unit.
MAX_ABS_VALUE = 1e30


def check_bounded(name: str, values: ArrayLike) -> NDArray[np.float64]:
    """``values`` as a float array; ``ValueError`` naming ``name`` unless within the bound.

    Finite and within ``±MAX_ABS_VALUE``, checked in one pass (the largest ``|value|``).
    """
    a = np.asarray(values, dtype=np.float64)
    top = float(np.max(np.abs(a))) if a.size else 0.0
    if not math.isfinite(top):
        raise ValueError(f"{name}: must be finite (NaN or inf found)")
    if top > MAX_ABS_VALUE:
        raise ValueError(f"{name}: |values| must be <= {MAX_ABS_VALUE:.0e}, got {top:.6g}")
    return a


def check_time_resolution(name: str, t_max: float, dt: float) -> None:
    """``ValueError`` naming ``name`` when float64 times near ``t_max`` cannot resolve ``dt``.

    The grid tolerances grow with ``|t|`` (a few ulp of it); beyond ``dt / 64`` ulp they
    would let repeated or reversed stamps pass as steps of ``dt``.
    """
    if not dt > 64.0 * float(np.spacing(abs(t_max))):
        raise ValueError(
            f"{name}: times of {t_max:.6g} s cannot resolve the step dt = {dt:.3g} s "
            "in float64 (start the stream nearer t = 0)"
        )


def check_time_steps(name: str, t: NDArray[np.float64], dt: float) -> float:
    """``ValueError`` naming ``name`` unless the times ``t`` step by ``dt``, in order.

    Within ``1e-6 dt`` plus a few ulp of the largest ``|t|`` (:func:`check_time_resolution`
    first: beyond it those ulp would pass any stamps). Returns that tolerance, for a
    caller's own continuity check against the previous block.
    """
    t_max = float(np.max(np.abs(t))) if t.size else 0.0
    check_time_resolution(name, t_max, dt)
    tol = 1e-6 * dt + 8.0 * float(np.finfo(float).eps) * t_max
    if t.size > 1:
        steps = np.diff(t)
        off = ~(np.abs(steps - dt) <= tol)  # NaN is off too
        if np.any(off):
            bad = int(np.flatnonzero(off)[0])
            raise ValueError(
                f"{name}: times must step by dt = {dt!r} s in order; step {bad} is "
                f"{float(steps[bad])!r} s"
            )
    return tol


def check_positive(name: str, value: float) -> float:
    """Return ``value`` as a float; ``ValueError`` naming ``name`` unless finite and > 0."""
    v = check_finite(name, value)
    if v <= 0.0:
        raise ValueError(f"{name}: must be > 0, got {value!r}")
    return v


# The shared validators, under the short names used throughout this module.
_finite, _nonneg, _positive = check_finite, check_nonneg, check_positive


@dataclass(frozen=True, kw_only=True)
class ResonatorParams:
    """Suspension, damping and constant base motion of the proof mass, eq. (1).

    Parameters
    ----------
    k_xx, k_yy, k_xy
        Stiffness per unit mass (rad²/s²); the stiffness matrix must be positive definite.
    c_xx, c_yy, c_xy
        Viscous damping per unit mass (1/s) acting on case-frame velocities; the damping
        matrix must be positive semi-definite. ``c_xx = c_yy = ε`` is the paper's isotropic
        damping of eq. (2); ``c_xy`` models cross-damping.
    omega_x, omega_y
        Constant in-plane components of the base rate (rad/s), eq. (1).
    accel_x, accel_y
        Constant linear acceleration of the case origin, W (m/s²), eq. (1).
    """

    k_xx: float
    k_yy: float
    k_xy: float = 0.0
    c_xx: float = 0.0
    c_yy: float = 0.0
    c_xy: float = 0.0
    omega_x: float = 0.0
    omega_y: float = 0.0
    accel_x: float = 0.0
    accel_y: float = 0.0

    def __post_init__(self) -> None:
        for f in fields(self):
            _finite(f.name, getattr(self, f.name))
        _positive("k_xx", self.k_xx)
        _positive("k_yy", self.k_yy)
        # |k_xy| < √k_xx √k_yy: the same test as k_xx k_yy > k_xy², without overflowing
        if abs(self.k_xy) >= math.sqrt(self.k_xx) * math.sqrt(self.k_yy):
            raise ValueError(
                "k_xy: stiffness matrix must be positive definite "
                f"(k_xx*k_yy > k_xy^2), got k_xy={self.k_xy!r}"
            )
        _nonneg("c_xx", self.c_xx)
        _nonneg("c_yy", self.c_yy)
        if abs(self.c_xy) > math.sqrt(self.c_xx) * math.sqrt(self.c_yy):
            raise ValueError(
                "c_xy: damping matrix must be positive semi-definite "
                f"(c_xx*c_yy >= c_xy^2), got c_xy={self.c_xy!r}"
            )

    @classmethod
    def isotropic(cls, *, omega_n: float, eps: float = 0.0) -> ResonatorParams:
        """Isotropic suspension of eq. (2): ``k/m = ωn²``, ``r/m = ε``."""
        w = _positive("omega_n", omega_n)
        return cls(k_xx=w * w, k_yy=w * w, c_xx=eps, c_yy=eps)

    @classmethod
    def identification(
        cls, *, h: float, omega_n_sq: float, k_xy: float, eps: float
    ) -> ResonatorParams:
        """Identification set-up of eqs. (27)/(28), parametrized as in (38).

        ``k_xx/m = ωn² + h``, ``k_yy/m = ωn² − h``; the ``−ε ẋ`` part of the forcing (28)
        is isotropic damping ``c_xx = c_yy = ε``.
        """
        return cls(k_xx=omega_n_sq + h, k_yy=omega_n_sq - h, k_xy=k_xy, c_xx=eps, c_yy=eps)

    @property
    def omega_n(self) -> float:
        """Mean natural frequency, ``sqrt((k_xx + k_yy)/2)`` (rad/s), eq. (38)."""
        return math.sqrt(0.5 * (self.k_xx + self.k_yy))

    @property
    def omega_min(self) -> float:
        """Lowest natural frequency, sqrt of the smallest eigenvalue of the stiffness."""
        mean = 0.5 * (self.k_xx + self.k_yy)
        half = math.hypot(0.5 * (self.k_xx - self.k_yy), self.k_xy)
        return math.sqrt(mean - half)

    @property
    def omega_max(self) -> float:
        """Highest natural frequency, sqrt of the largest eigenvalue of the stiffness."""
        mean = 0.5 * (self.k_xx + self.k_yy)
        half = math.hypot(0.5 * (self.k_xx - self.k_yy), self.k_xy)
        return math.sqrt(mean + half)

    @property
    def is_isotropic_stiffness(self) -> bool:
        """True for ``k_xx == k_yy`` and ``k_xy == 0`` (the ideal suspension (26))."""
        return self.k_xx == self.k_yy and self.k_xy == 0.0

    @property
    def is_isotropic_damping(self) -> bool:
        """True for ``c_xx == c_yy`` and ``c_xy == 0``."""
        return self.c_xx == self.c_yy and self.c_xy == 0.0

    @property
    def has_base_extras(self) -> bool:
        """True when Ωx, Ωy or W is non-zero (terms beyond eq. (2))."""
        return any(v != 0.0 for v in (self.omega_x, self.omega_y, self.accel_x, self.accel_y))

    def check_sample_step(self, dt: float, *, name: str = "dt") -> float:
        """Validate a sample step against the fastest resonance; return it as float."""
        step = _positive(name, dt)
        period = 2.0 * math.pi / self.omega_max
        if step > period / MIN_SAMPLES_PER_PERIOD:
            raise ValueError(
                f"{name}: {step!r} s gives {period / step:.3g} samples per resonance period; "
                f"at least {MIN_SAMPLES_PER_PERIOD:g} are needed (dt <= {period / 8:.6g} s)"
            )
        return step

    def check_rate(self, omega_z: ArrayLike, *, name: str = "omega_z") -> NDArray[np.float64]:
        """Validate rate samples: finite and ``|Ωz| < ωmin``; return them as a float array."""
        w = np.asarray(omega_z, dtype=np.float64)
        # One reduction on the hot path: NaN propagates through max, inf fails the bound.
        peak = float(np.max(np.abs(w))) if w.size else 0.0
        if not peak < self.omega_min:
            if not np.all(np.isfinite(w)):
                raise ValueError(f"{name}: rate samples must be finite (NaN or inf found)")
            raise ValueError(
                f"{name}: |Ωz| reaches {peak:.6g} rad/s, not below the lowest natural "
                f"frequency {self.omega_min:.6g} rad/s (model loses its meaning)"
            )
        return w


@dataclass(frozen=True, kw_only=True)
class Drive:
    """Sinusoidal external force per unit mass, ``F/m = a sin(ω t + p)`` on each axis.

    The forced-oscillation mode (3) drives y only; the identification forcing (28) drives
    both axes in phase with equal amplitude ``f``.
    """

    omega: float
    amp_x: float = 0.0
    phase_x: float = 0.0
    amp_y: float = 0.0
    phase_y: float = 0.0

    def __post_init__(self) -> None:
        for f in fields(self):
            _finite(f.name, getattr(self, f.name))
        _nonneg("omega", self.omega)

    @classmethod
    def identification(cls, *, omega: float, f: float) -> Drive:
        """The sinusoidal part of the forcing (28): ``f sin ωt`` on both axes."""
        return cls(omega=_positive("omega", omega), amp_x=f, amp_y=f)

    @classmethod
    def forced_y(cls, *, omega: float, f: float, phase: float = 0.0) -> Drive:
        """The forced mode's drive (3): ``Fy/m = f sin(ω t + φ1)``, ``Fx = 0``."""
        return cls(omega=_positive("omega", omega), amp_y=f, phase_y=phase)

    @property
    def is_zero(self) -> bool:
        """True when the drive applies no force."""
        return self.amp_x == 0.0 and self.amp_y == 0.0

    def force(
        self, t: ArrayLike, *, gain: NDArray[np.complex128] | None = None
    ) -> NDArray[np.float64]:
        """Force per unit mass at times ``t``: array of shape ``(len(t), 2)``.

        With ``gain`` (complex, one per time) the drive is ``(1 + g)`` times the nominal
        one: ``Im[(1 + g) a e^{i(ωt + p)}]``, amplitude and phase errors exactly.
        """
        tt = np.asarray(t, dtype=np.float64).reshape(-1)
        theta = self.omega * tt
        state = np.empty((tt.shape[0], 2))
        np.cos(theta, out=state[:, 0])
        np.sin(theta, out=state[:, 1])
        if gain is not None:
            state = rotated_drive_state(state, gain)
        return self.force_at_state(state)

    def force_at_state(self, state: NDArray[np.float64]) -> NDArray[np.float64]:
        """Force per unit mass, shape ``(N, 2)``, for drive states ``(Re, Im)`` of e^{iωt}.

        ``state`` (N, 2) holds ``cos ωt, sin ωt``, or ``(1 + g) e^{iωt}`` for a perturbed
        drive; ``a sin(ωt + p) = a sin p · cos ωt + a cos p · sin ωt`` is its real part
        times ``a sin p`` plus its imaginary part times ``a cos p``.
        """
        out = np.empty((state.shape[0], 2))
        c, s = state[:, 0], state[:, 1]
        for axis, amp, phase in ((0, self.amp_x, self.phase_x), (1, self.amp_y, self.phase_y)):
            col = out[:, axis]
            if amp == 0.0:
                col[:] = 0.0
                continue
            np.multiply(c, amp * math.sin(phase), out=col)
            col += (amp * math.cos(phase)) * s
        return out


def rotated_drive_state(
    state: NDArray[np.float64],
    gain: NDArray[np.complex128],
    *,
    hold: int = 1,
    offset: int = 0,
) -> NDArray[np.float64]:
    """``(1 + g) · state`` for (N, 2) drive states read as complex numbers (a new array).

    ``gain`` has one value per ``hold`` samples (the last may cover fewer): a held gain is
    broadcast over its samples, not repeated into a per-sample array first. With
    ``offset`` = o the first value's hold began o samples before the first state, so it
    covers only the first ``hold − o`` states.
    """
    c = state.view(np.complex128)[:, 0]
    factor = gain + 1.0
    if hold == 1:
        out = c * factor
    else:
        n = c.shape[0]
        out = np.empty_like(c)
        head = min(hold - offset, n) if offset else 0
        if head:
            np.multiply(c[:head], factor[0], out=out[:head])
            if head == n:  # a short block inside one hold
                return out.view(np.float64).reshape(-1, 2)
        body, rest, f = c[head:], out[head:], factor[1 if head else 0 :]
        full = body.shape[0] // hold
        np.multiply(
            body[: full * hold].reshape(full, hold),
            f[:full, None],
            out=rest[: full * hold].reshape(full, hold),
        )
        if full * hold < body.shape[0]:
            np.multiply(body[full * hold :], f[full], out=rest[full * hold :])
    return out.view(np.float64).reshape(-1, 2)


@dataclass(frozen=True, kw_only=True)
class ThermalNoise:
    """Thermomechanical (Brownian) force noise from the fluctuation–dissipation theorem.

    The viscous force ``r v`` of the suspension comes with a random force whose one-sided
    PSD is ``4 k_B T r``; per unit mass, with the damping ``c = r/m`` of
    :class:`ResonatorParams`, the force noise per unit mass has the one-sided PSD
    ``4 k_B T c / m`` ((m/s²)²/Hz), i.e. the two-sided white level ``2 k_B T c / m``.
    With a damping matrix ``C`` the noise covariance density is ``2 k_B T C / m``.

    Parameters
    ----------
    temperature
        Absolute temperature (K), > 0.
    mass
        Proof mass (kg), > 0.
    """

    temperature: float
    mass: float

    def __post_init__(self) -> None:
        _positive("temperature", self.temperature)
        _positive("mass", self.mass)

    def two_sided_density(self, damping: float) -> float:
        """Two-sided white PSD ``2 k_B T c / m`` of the force per unit mass for damping ``c``."""
        return 2.0 * BOLTZMANN * self.temperature * float(damping) / self.mass

    def one_sided_density(self, damping: float) -> float:
        """One-sided PSD ``4 k_B T c / m`` ((m/s²)²/Hz) for damping ``c``."""
        return 2.0 * self.two_sided_density(damping)


def check_state(state: ArrayLike, *, name: str = "state0") -> NDArray[np.float64]:
    """Validate a mass state ``(x, y, ẋ, ẏ)`` (case frame); return a float copy."""
    s = np.array(state, dtype=np.float64).reshape(-1)
    if s.shape != (4,):
        raise ValueError(f"{name}: must hold 4 values (x, y, vx, vy), got {s.size}")
    if not np.all(np.isfinite(s)):
        raise ValueError(f"{name}: must be finite, got {s.tolist()!r}")
    return s


def check_time_grid(t: ArrayLike, *, name: str = "t") -> NDArray[np.float64]:
    """Validate a strictly increasing, finite time grid; return it as a float array."""
    tt = np.asarray(t, dtype=np.float64).reshape(-1)
    if tt.size == 0:
        raise ValueError(f"{name}: time grid is empty")
    if not np.all(np.isfinite(tt)):
        raise ValueError(f"{name}: time grid must be finite")
    if tt.size > 1 and not np.all(np.diff(tt) > 0.0):
        raise ValueError(f"{name}: time grid must be strictly increasing")
    return tt


def as_dict(obj: Any) -> dict[str, float]:
    """Flat ``{field: value}`` of a parameter dataclass (for recordings and ROS params)."""
    return {f.name: float(getattr(obj, f.name)) for f in fields(obj)}
