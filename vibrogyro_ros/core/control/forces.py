"""Forces held over one control interval: sinusoids of fixed amplitude, phase, frequency.

Over an interval starting at local time 0 the force per unit mass on each axis is
``Re[U e^{i(θ0 + ω t)}]``, i.e. ``|U| sin(ω t + θ0 + arg U + π/2)``: a
:class:`~vibrogyro_ros.core.params.Drive`, which the general propagator path integrates
exactly.
"""

from __future__ import annotations

import cmath
import math
from dataclasses import dataclass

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
