"""Forces held over one control interval: sinusoids of fixed amplitude, phase, frequency.

Over an interval starting at local time 0 the force per unit mass on each axis is
``Re[U e^{i(θ0 + ω t)}]``, i.e. ``|U| sin(ω t + θ0 + arg U + π/2)``: a
:class:`~vibrogyro_ros.core.params.Drive`, which the general propagator path integrates
exactly. :class:`HeldSeries` is the forces of consecutive intervals as one table.
"""

from __future__ import annotations

import cmath
import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import overload

import numpy as np

from vibrogyro_ros.core.arrays import FloatArray
from vibrogyro_ros.core.params import Drive


@dataclass(frozen=True, slots=True)
class HeldForces:
    """``F_x/m = Re[ux e^{iθ(t)}]``, ``F_y/m = Re[uy e^{iθ(t)}]``, θ = θ0 + ω (t − t_start)."""

    omega: float
    theta0: float
    ux: complex
    uy: complex

    def drive(self) -> Drive:
        """The same forces as a :class:`Drive` in the interval's local time."""
        return Drive(
            omega=self.omega,
            amp_x=abs(self.ux),
            phase_x=self.theta0 + cmath.phase(self.ux) + 0.5 * math.pi,
            amp_y=abs(self.uy),
            phase_y=self.theta0 + cmath.phase(self.uy) + 0.5 * math.pi,
        )

    def at(self, tau: FloatArray) -> FloatArray:
        """The forces ``(N, 2)`` at local times ``tau`` (s since the interval's start)."""
        c = np.exp(1j * (self.theta0 + self.omega * np.asarray(tau, dtype=np.float64)))
        return np.stack(((self.ux * c).real, (self.uy * c).real), axis=-1)


class HeldSeries(Sequence[HeldForces]):
    """The held forces of consecutive intervals: a ``(k, 6)`` table, items made on access.

    Columns ``ω, θ0, Re ux, Im ux, Re uy, Im uy``. The batched closed loop produces one
    interval's forces every µs or two; a :class:`HeldForces` object each would cost as much
    again, and a run's forces are mostly kept, not read.
    """

    __slots__ = ("table",)

    def __init__(self, table: FloatArray) -> None:
        self.table = np.asarray(table, dtype=np.float64).reshape(-1, 6)

    @classmethod
    def of(cls, items: Iterable[HeldForces]) -> HeldSeries:
        """The series of ``items``."""
        rows = [(h.omega, h.theta0, h.ux.real, h.ux.imag, h.uy.real, h.uy.imag) for h in items]
        return cls(np.array(rows, dtype=np.float64).reshape(len(rows), 6))

    @classmethod
    def concat(cls, parts: Sequence[HeldSeries]) -> HeldSeries:
        """The series of ``parts`` one after the other."""
        if not parts:
            return cls(np.empty((0, 6)))
        return parts[0] if len(parts) == 1 else cls(np.concatenate([p.table for p in parts]))

    def __len__(self) -> int:
        return int(self.table.shape[0])

    @overload
    def __getitem__(self, index: int) -> HeldForces: ...
    @overload
    def __getitem__(self, index: slice) -> HeldSeries: ...
    def __getitem__(self, index: int | slice) -> HeldForces | HeldSeries:
        if isinstance(index, slice):
            return HeldSeries(self.table[index])
        w, t, xr, xi, yr, yi = self.table[index].tolist()
        return HeldForces(omega=w, theta0=t, ux=complex(xr, xi), uy=complex(yr, yi))
