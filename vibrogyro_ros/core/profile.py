"""Angular-rate profiles Ωz(t) and the streaming profile follower of the simulator.

Two halves, both pure (no rclpy):

* **Generators** — frozen, validated dataclasses (:class:`ConstantProfile`,
  :class:`StepsProfile`, :class:`RampProfile`, :class:`SineProfile`, :class:`ChirpProfile`,
  :class:`TableProfile`) evaluating Ωz at arbitrary times. ``profile_node`` samples one of them
  on a knot grid (:func:`knot_times`) and publishes the knots.
* **Follower** — :class:`ProfileFollower` receives knots ``(t_k, Ωz_k)`` one by one,
  rejects bad ones with a reason (non-finite, ``|Ωz| >= ωmin``, stamps going backwards, a
  re-sent knot or another value at an accepted stamp) and
  resamples the accepted ones to the simulator's sample times by linear interpolation. It
  never extrapolates past the latest knot: the simulator may only integrate a block once the
  knots covering it have arrived, which is what makes a run independent of DDS timing.

Equal consecutive stamps are accepted and mean a jump (the value is right-continuous), so a
step profile is reproduced exactly rather than as a ramp over one knot period.
"""

from __future__ import annotations

import bisect
import csv
import io
import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Protocol

import numpy as np
from numpy.typing import ArrayLike

from vibrogyro_ros.core.arrays import FloatArray
from vibrogyro_ros.core.files import MAX_TABLE_BYTES, read_text
from vibrogyro_ros.core.params import check_finite as _finite
from vibrogyro_ros.core.params import check_positive as _positive

#: Profile kinds understood by :func:`make_profile` (the ``profile`` parameter of profile_node).
PROFILE_KINDS = ("constant", "steps", "ramp", "sine", "chirp", "table")
#: Largest step between received knots (s): about 11 days of simulation.
MAX_KNOT_GAP = 1.0e6
#: Codes of :meth:`ProfileFollower.refusal`: non-finite stamp or value, ``|Ωz| >= ωmin``, a
#: first stamp after the start, a step beyond ``max_gap``, a stamp before the latest with no
#: knot there, a knot already accepted (a re-send), another value at an accepted stamp.
FOLLOWER_REFUSALS = (
    "nonfinite",
    "rate_limit",
    "late_start",
    "gap",
    "backwards",
    "duplicate",
    "conflict",
)


def _finite_tuple(name: str, values: Sequence[float]) -> tuple[float, ...]:
    out = tuple(float(v) for v in values)
    if not all(math.isfinite(v) for v in out):
        raise ValueError(f"{name}: must be finite, got {list(values)!r}")
    return out


def _times(t: ArrayLike) -> FloatArray:
    """``t`` as a float array; ValueError for a time that is NaN or infinite."""
    tt = np.asarray(t, dtype=np.float64)
    if not np.all(np.isfinite(tt)):
        raise ValueError("t: times must be finite (NaN or inf found)")
    return tt


class RateProfile(Protocol):
    """Anything that evaluates Ωz (rad/s) at an array of times (s)."""

    def omega_z(self, t: ArrayLike) -> FloatArray:
        """Ωz at times ``t`` (same shape as ``t``)."""
        ...


@dataclass(frozen=True, kw_only=True)
class ConstantProfile:
    """Constant rate ``Ωz(t) = value``."""

    value: float = 0.0

    def __post_init__(self) -> None:
        _finite("value", self.value)

    def omega_z(self, t: ArrayLike) -> FloatArray:
        """Ωz at times ``t``."""
        return np.full(_times(t).shape, float(self.value))


@dataclass(frozen=True, kw_only=True)
class StepsProfile:
    """Piecewise-constant rate: ``values[i]`` from ``times[i]`` on, ``initial`` before.

    Parameters
    ----------
    times, values
        Step times (strictly increasing) and the levels that start there.
    initial
        Level before ``times[0]``.
    """

    times: tuple[float, ...]
    values: tuple[float, ...]
    initial: float = 0.0

    def __post_init__(self) -> None:
        t = _finite_tuple("times", self.times)
        v = _finite_tuple("values", self.values)
        if len(t) != len(v):
            raise ValueError(f"times: {len(t)} step times but {len(v)} values")
        if any(b <= a for a, b in itertools.pairwise(t)):
            raise ValueError("times: step times must be strictly increasing")
        _finite("initial", self.initial)

    def omega_z(self, t: ArrayLike) -> FloatArray:
        """Ωz at times ``t``."""
        tt = _times(t)
        levels = np.concatenate(([self.initial], np.asarray(self.values, dtype=np.float64)))
        idx = np.searchsorted(np.asarray(self.times, dtype=np.float64), tt, side="right")
        return np.asarray(levels[idx], dtype=np.float64)

    def jump_times(self) -> tuple[float, ...]:
        """Return the times where the profile jumps (knots are doubled there)."""
        return self.times


@dataclass(frozen=True, kw_only=True)
class RampProfile:
    """Linear ramp from ``start`` at ``t_start`` to ``end`` at ``t_end``, constant outside."""

    start: float = 0.0
    end: float = 1.0
    t_start: float = 0.0
    t_end: float = 1.0

    def __post_init__(self) -> None:
        for name in ("start", "end", "t_start", "t_end"):
            _finite(name, getattr(self, name))
        if self.t_end <= self.t_start:
            raise ValueError(f"t_end: must be > t_start, got {self.t_end!r} <= {self.t_start!r}")

    def omega_z(self, t: ArrayLike) -> FloatArray:
        """Ωz at times ``t``."""
        tt = _times(t)
        return np.asarray(
            np.interp(tt, [self.t_start, self.t_end], [self.start, self.end]), dtype=np.float64
        )


@dataclass(frozen=True, kw_only=True)
class SineProfile:
    """``Ωz(t) = offset + amplitude sin(2π frequency t + phase)``."""

    amplitude: float = 1.0
    frequency: float = 1.0
    offset: float = 0.0
    phase: float = 0.0

    def __post_init__(self) -> None:
        for name in ("amplitude", "offset", "phase"):
            _finite(name, getattr(self, name))
        _positive("frequency", self.frequency)

    def omega_z(self, t: ArrayLike) -> FloatArray:
        """Ωz at times ``t``."""
        tt = _times(t)
        w = 2.0 * math.pi * self.frequency
        return np.asarray(self.offset + self.amplitude * np.sin(w * tt + self.phase))


@dataclass(frozen=True, kw_only=True)
class ChirpProfile:
    """Linear chirp: ``offset + amplitude sin(2π (f0 t + (f1 − f0) t² / (2 T)))`` for t ≤ T.

    After ``duration`` T the frequency stays at ``f1`` (the phase stays continuous).
    """

    amplitude: float = 1.0
    f0: float = 0.1
    f1: float = 10.0
    duration: float = 10.0
    offset: float = 0.0

    def __post_init__(self) -> None:
        for name in ("amplitude", "offset"):
            _finite(name, getattr(self, name))
        _positive("f0", self.f0)
        _positive("f1", self.f1)
        _positive("duration", self.duration)

    def omega_z(self, t: ArrayLike) -> FloatArray:
        """Ωz at times ``t``."""
        tt = _times(t)
        T = self.duration
        tc = np.minimum(tt, T)
        cycles = self.f0 * tc + (self.f1 - self.f0) * tc * tc / (2.0 * T)
        cycles = cycles + self.f1 * np.maximum(tt - T, 0.0)
        return np.asarray(self.offset + self.amplitude * np.sin(2.0 * math.pi * cycles))


@dataclass(frozen=True, kw_only=True)
class TableProfile:
    """Piecewise-linear table ``(times[i], values[i])``, held constant outside its range.

    Repeated times are allowed and mean a jump (right-continuous).
    """

    times: tuple[float, ...]
    values: tuple[float, ...]

    def __post_init__(self) -> None:
        t = _finite_tuple("times", self.times)
        v = _finite_tuple("values", self.values)
        if len(t) == 0:
            raise ValueError("times: table is empty")
        if len(t) != len(v):
            raise ValueError(f"times: {len(t)} times but {len(v)} values")
        if any(b < a for a, b in itertools.pairwise(t)):
            raise ValueError("times: table times must be non-decreasing")

    @classmethod
    def from_csv(cls, path: str | Path) -> TableProfile:
        """Read a two-column CSV ``t, omega_z`` (a non-numeric first row is a header)."""
        times: list[float] = []
        values: list[float] = []
        # a regular file under the cap: a FIFO or /dev/zero is refused, never read
        text = read_text(path, what="table_file", cap=MAX_TABLE_BYTES)
        with io.StringIO(text, newline="") as fh:
            for lineno, row in enumerate(csv.reader(fh), start=1):
                cells = [c.strip() for c in row if c.strip()]
                if not cells or cells[0].startswith("#"):
                    continue
                if len(cells) < 2:
                    raise ValueError(f"table_file: {path}:{lineno}: expected 't, omega_z'")
                try:
                    times.append(float(cells[0]))
                    values.append(float(cells[1]))
                except ValueError:
                    if not times and lineno == 1:
                        continue  # header row
                    raise ValueError(
                        f"table_file: {path}:{lineno}: not a number in {row!r}"
                    ) from None
        return cls(times=tuple(times), values=tuple(values))

    def omega_z(self, t: ArrayLike) -> FloatArray:
        """Ωz at times ``t``."""
        return _interp_right(
            _times(t),
            np.asarray(self.times, dtype=np.float64),
            np.asarray(self.values, dtype=np.float64),
        )

    def jump_times(self) -> tuple[float, ...]:
        """Return the times where the table jumps (they appear twice)."""
        return tuple(a for a, b in itertools.pairwise(self.times) if a == b)


def _interp_right(t: FloatArray, kt: FloatArray, kv: FloatArray) -> FloatArray:
    """Linear interpolation through knots with possibly repeated times (right-continuous)."""
    idx = np.searchsorted(kt, t, side="right") - 1
    idx = np.clip(idx, 0, kt.size - 1)
    nxt = np.minimum(idx + 1, kt.size - 1)
    t0, t1 = kt[idx], kt[nxt]
    span = t1 - t0
    # where span is 0 (last knot, or t before the first knot) the left knot's value holds
    w = np.where(span > 0.0, (t - t0) / np.where(span > 0.0, span, 1.0), 0.0)
    w = np.clip(w, 0.0, 1.0)
    return np.asarray(kv[idx] + w * (kv[nxt] - kv[idx]), dtype=np.float64)


def make_profile(
    kind: str,
    *,
    value: float = 0.0,
    amplitude: float = 1.0,
    frequency: float = 1.0,
    offset: float = 0.0,
    phase: float = 0.0,
    f0: float = 0.1,
    f1: float = 10.0,
    duration: float = 10.0,
    t_start: float = 0.0,
    t_end: float = 1.0,
    start: float = 0.0,
    end: float = 1.0,
    step_times: Sequence[float] = (),
    step_values: Sequence[float] = (),
    table_file: str = "",
) -> RateProfile:
    """Build a profile from the flat parameter set of profile_node.

    Raises
    ------
    ValueError
        Unknown ``kind`` (message starts with ``profile``) or invalid values for that kind.
    """
    if kind == "constant":
        return ConstantProfile(value=value)
    if kind == "steps":
        return StepsProfile(times=tuple(step_times), values=tuple(step_values), initial=value)
    if kind == "ramp":
        return RampProfile(start=start, end=end, t_start=t_start, t_end=t_end)
    if kind == "sine":
        return SineProfile(amplitude=amplitude, frequency=frequency, offset=offset, phase=phase)
    if kind == "chirp":
        return ChirpProfile(amplitude=amplitude, f0=f0, f1=f1, duration=duration, offset=offset)
    if kind == "table":
        if not table_file:
            raise ValueError("table_file: required for profile 'table'")
        return TableProfile.from_csv(table_file)
    raise ValueError(f"profile: unknown kind {kind!r}, expected one of {', '.join(PROFILE_KINDS)}")


def knot_times(profile: RateProfile, *, t_from: float, t_to: float, spacing: float) -> FloatArray:
    """Knot times in ``[t_from, t_to)`` on the grid ``k·spacing``, plus doubled jump times.

    The grid is absolute (``k·spacing``, not ``t_from + k·spacing``) so that chunks published
    one after another join without duplicates or drift.
    """
    _positive("spacing", spacing)
    k0 = math.ceil(t_from / spacing - 1e-9)
    k1 = math.ceil(t_to / spacing - 1e-9)
    grid = np.arange(k0, k1, dtype=np.float64) * spacing
    jumps = getattr(profile, "jump_times", None)
    if jumps is None:
        return grid
    jt = np.asarray([j for j in jumps() if t_from <= j < t_to], dtype=np.float64)
    if jt.size == 0:
        return grid
    # a grid knot (nearly) on a jump would make a third knot at the same stamp once rounded
    near = np.min(np.abs(grid[:, None] - jt[None, :]), axis=1) < 1e-6 * spacing
    grid = grid[~near] if grid.size else grid
    # A jump is two knots at the same stamp: the left limit then the new value.
    return np.sort(np.concatenate((grid, jt, jt)), kind="stable")


def knot_values(profile: RateProfile, times: FloatArray) -> FloatArray:
    """Ωz at the knots of :func:`knot_times`; at a doubled time the first is the left limit."""
    values = profile.omega_z(times)
    if times.size > 1:
        dup = np.flatnonzero(times[1:] == times[:-1])
        if dup.size:
            # the first of each pair takes the value just before the jump
            left = np.nextafter(times[dup], -np.inf)
            values = values.copy()
            values[dup] = profile.omega_z(left)
    return values


@dataclass(frozen=True, kw_only=True)
class FollowerConfig:
    """Limits of :class:`ProfileFollower`.

    Parameters
    ----------
    omega_limit
        Knots with ``|Ωz| >= omega_limit`` are rejected: the lowest natural frequency of the
        resonator, beyond which the model of eq. (2) loses its meaning.
    t_start
        The simulation's first sample time. The first knot must not be later: knots only go
        forward, so the samples before it could never be covered (a stack stamping its
        knots with wall-clock time, or a clock started elsewhere, would stall the run).
    max_gap
        Largest step (s) from the latest knot to the next: a stamp beyond it (``2**31 − 1``
        as a sentinel, a wall-clock time) would be interpolated towards for as long, and
        every sane knot after it refused as going backwards.
    """

    omega_limit: float
    t_start: float = 0.0
    max_gap: float = MAX_KNOT_GAP

    def __post_init__(self) -> None:
        _positive("omega_limit", self.omega_limit)
        if not math.isfinite(self.t_start):
            raise ValueError(f"t_start: must be finite, got {self.t_start!r}")
        _positive("max_gap", self.max_gap)


@dataclass(kw_only=True)
class ProfileFollower:
    """Streaming, non-extrapolating resampler of received rate knots.

    Not frozen: it is a stream state, owned by one node. Knots older than the simulator's
    consumed time are dropped by :meth:`release` so memory stays bounded.
    """

    config: FollowerConfig
    _t: list[float] = field(default_factory=list)
    _v: list[float] = field(default_factory=list)
    _any: bool = False  # a knot has been accepted (the first-stamp rule is over)

    def check(self, t: float, omega_z: float) -> str | None:
        """Reason why the knot ``(t, Ωz)`` would be rejected, or None when it is acceptable."""
        refused = self.refusal(t, omega_z)
        return None if refused is None else refused[1]

    def refusal(self, t: float, omega_z: float) -> tuple[str, str] | None:
        """``(code, reason)`` why the knot would be rejected, or None when it is acceptable.

        The code is one of :data:`FOLLOWER_REFUSALS` (a counter's key), the reason a sentence.
        """
        return self._value_reason(t, omega_z) or self._stamp_reason(t, omega_z)

    def _value_reason(self, t: float, omega_z: float) -> tuple[str, str] | None:
        if not math.isfinite(t):
            return "nonfinite", f"stamp {t!r} is not finite"
        if not math.isfinite(omega_z):
            return "nonfinite", f"Ωz {omega_z!r} at t={t!r} is not finite"
        if abs(omega_z) >= self.config.omega_limit:
            return "rate_limit", (
                f"|Ωz| = {abs(omega_z):.6g} rad/s at t={t!r} is not below the lowest natural "
                f"frequency {self.config.omega_limit:.6g} rad/s"
            )
        return None

    def _stamp_reason(self, t: float, omega_z: float) -> tuple[str, str] | None:
        kt = self._t
        if not kt:
            if not self._any and t > self.config.t_start:
                return "late_start", (
                    f"first stamp t={t!r} is after the simulation's start "
                    f"t={self.config.t_start!r}: the samples before it could never be covered "
                    "(stamps are simulation time)"
                )
            return None
        latest = kt[-1]
        if t - latest > self.config.max_gap:
            return "gap", (
                f"stamp t={t!r} is {t - latest:.6g} s after the latest knot, more than "
                f"{self.config.max_gap:.6g} s"
            )
        if t > latest or (t == latest and (len(kt) < 2 or kt[-2] != t)):
            return None  # forward, or the second knot of a jump
        return self._repeat_reason(t, omega_z)

    def _repeat_reason(self, t: float, omega_z: float) -> tuple[str, str]:
        """A stamp at or before the latest knot that is no jump: a re-send, a conflict or late."""
        kt = self._t
        i = bisect.bisect_left(kt, t)
        same = [self._v[j] for j in range(i, min(i + 2, len(kt))) if kt[j] == t]
        if not same:
            return "backwards", f"stamp t={t!r} goes backwards (latest knot at t={kt[-1]!r})"
        if float(omega_z) in same:
            return "duplicate", f"knot (t={t!r}, Ωz={omega_z!r}) was already accepted"
        return "conflict", (
            f"knot at t={t!r} with Ωz={omega_z!r} conflicts with the accepted "
            f"Ωz={' then '.join(repr(v) for v in same)} there"
        )

    def push(self, t: float, omega_z: float) -> str | None:
        """Accept the knot ``(t, Ωz)``; return None, or the rejection reason (state unchanged)."""
        refused = self.refusal(t, omega_z)
        if refused is None:
            self.accept(t, omega_z)
            return None
        return refused[1]

    def accept(self, t: float, omega_z: float) -> None:
        """Append a knot :meth:`refusal` found acceptable (no checks)."""
        self._t.append(float(t))
        self._v.append(float(omega_z))
        self._any = True

    def __len__(self) -> int:
        """Knots held."""
        return len(self._t)

    def max_abs(self) -> float:
        """Largest ``|Ωz|`` of the knots held (0 with none)."""
        return max((abs(v) for v in self._v), default=0.0)

    def limit_to(self, omega_limit: float) -> None:
        """Apply a new ``omega_limit`` (the resonator changed), refused below a held knot."""
        if not self.max_abs() < omega_limit:
            raise ValueError(
                f"omega_limit: {omega_limit:.6g} rad/s is not above |Ωz| = {self.max_abs():.6g} "
                "of a knot held"
            )
        self.config = replace(self.config, omega_limit=omega_limit)

    @property
    def first(self) -> float | None:
        """Stamp of the oldest knot held, or None."""
        return self._t[0] if self._t else None

    @property
    def latest(self) -> float | None:
        """Stamp of the newest knot received (the horizon the simulator may reach), or None."""
        return self._t[-1] if self._t else None

    def covers(self, t_from: float, t_to: float) -> bool:
        """Tell whether the knots span ``[t_from, t_to]`` (interpolation, no extrapolation)."""
        return bool(self._t) and self._t[0] <= t_from and t_to <= self._t[-1]

    def sample(self, t: ArrayLike) -> FloatArray:
        """Ωz at times ``t`` by linear interpolation of the knots.

        Raises
        ------
        ValueError
            If any time lies outside the received knots (the follower never extrapolates).
        """
        tt = _times(t)
        if not self._t:
            raise ValueError("t: no profile knots received yet")
        if tt.size and (float(tt.min()) < self._t[0] or float(tt.max()) > self._t[-1]):
            raise ValueError(
                f"t: [{float(tt.min())!r}, {float(tt.max())!r}] outside the received knots "
                f"[{self._t[0]!r}, {self._t[-1]!r}] (no extrapolation)"
            )
        return _interp_right(tt, np.asarray(self._t), np.asarray(self._v))

    def release(self, t: float) -> None:
        """Forget knots no longer needed to sample times ``>= t`` (keeps the bracketing one)."""
        if not math.isfinite(t):
            raise ValueError(f"t: must be finite, got {t!r}")
        kt = self._t
        # index of the last knot at or before t: everything before it is never needed again
        i = int(np.searchsorted(np.asarray(kt), t, side="right")) - 1
        if i > 0:
            del self._t[:i]
            del self._v[:i]


@dataclass(kw_only=True)
class KnotStream:
    """Publishing side of the profile: knots of a generator, released up to a horizon.

    ``advance(horizon)`` returns the knots not yet released on the absolute grid
    ``k·spacing`` up to and including the first one at or after ``horizon``, so a follower
    holding them covers ``[0, horizon]``. profile_node advances it to ``clock + lookahead``.
    """

    profile: RateProfile
    spacing: float
    _k: int = 0  # grid knots with index < _k were released

    def __post_init__(self) -> None:
        _positive("spacing", self.spacing)

    @property
    def released_until(self) -> float:
        """Time of the newest knot released (-inf before the first)."""
        return (self._k - 1) * self.spacing if self._k else -math.inf

    def advance(self, horizon: float) -> tuple[FloatArray, FloatArray]:
        """Release the knots ``(times, values)`` up to the horizon to ``horizon``."""
        k_need = max(0, math.ceil(horizon / self.spacing - 1e-9))
        if k_need < self._k:
            return np.empty(0), np.empty(0)
        times = knot_times(
            self.profile,
            t_from=self._k * self.spacing,
            t_to=(k_need + 0.5) * self.spacing,
            spacing=self.spacing,
        )
        self._k = k_need + 1
        return times, knot_values(self.profile, times)
