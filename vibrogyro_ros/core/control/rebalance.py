"""Force-to-rebalance: null the sense (x) motion; the in-phase force is the rate.

With the drive ``y = Re[A e^{iψ} e^{iθ}]`` and ``x ≡ 0``, the x equation of (1) leaves

    F_x/m = (k_xy − Ω̇z) y − 2 Ωz ẏ  =  Re[(k_xy − Ω̇z − 2iωΩz) A e^{iψ} e^{iθ}]

so the force that holds x at zero carries the rate in its velocity phase and the
quadrature ``k_xy`` in its displacement phase, exactly (no resonance curve, so no scale
factor from ε or ωn). On the averaged plant ``Ẋ' = −(ε/2) X' − i u/(2ω) + ΩzA +
i k_xy A/(2ω)`` (``X' = X e^{−iψ}``) the force ``u = i v`` with a PI ``v`` on each part of
``−X'`` (:func:`~vibrogyro_ros.core.control.gains.amplitude_gains`) nulls X' with both
poles at ``−ω_L``: the rebalance loop (velocity phase) and the quadrature loop
(displacement phase).
"""

from __future__ import annotations

import cmath
import math

from vibrogyro_ros.core.control.gains import amplitude_gains
from vibrogyro_ros.core.control.loops import PiLoop


class RebalanceLoop:
    """PI loops nulling the in-phase and quadrature parts of x against the drive."""

    def __init__(self, *, eps: float, omega: float, bandwidth: float, max_force: float) -> None:
        gains = amplitude_gains(bandwidth=bandwidth, eps=eps, omega=omega)
        self.in_phase = PiLoop(gains, lo=-max_force, hi=max_force)
        self.quadrature = PiLoop(gains, lo=-max_force, hi=max_force)
        self.max_force = max_force
        self.rate = 0.0
        self.k_xy = 0.0
        self.residual = 0.0
        self.zx = 0j

    def force(self, drive_phase: float) -> complex:
        """Complex force on x for the next interval, against the carrier."""
        v = complex(self.in_phase.output, self.quadrature.output)
        return 1j * v * cmath.exp(1j * drive_phase)

    def update(
        self,
        zx: complex,
        zy: complex,
        applied: complex,
        *,
        omega: float,
        drive_phase: float,
        interval: float,
    ) -> None:
        """Update from the last interval's amplitudes and the x force ``applied`` over it.

        The rate and quadrature estimates are those of the force that held x over that
        interval: ``Ωz = −Im(U_x Ȳ)/(2ω|Y|²)``, ``k_xy = Re(U_x Ȳ)/|Y|²``.
        """
        a2 = abs(zy) ** 2
        if a2 > 0.0:
            p = applied * zy.conjugate()
            self.rate = -p.imag / (2.0 * omega * a2)
            self.k_xy = p.real / a2
        self.zx = zx
        xr = zx * cmath.exp(-1j * drive_phase)
        self.residual = abs(zx) / math.sqrt(a2) if a2 > 0.0 else 0.0
        self.in_phase.update(-xr.real, interval)
        self.quadrature.update(-xr.imag, interval)

    def decoupling(self, omega: float) -> complex:
        """Force on y cancelling the Coriolis force of the residual x: ``2 Ω̂ ẋ``.

        Without it the residual X feeds Y at −Ωz X and Y feeds X back at Ωz Y: above
        |Ωz| ≈ ω_L the pair precesses faster than the loops can null it, which limited the
        linear range to the loop bandwidth (at 10 kHz, Q = 10³: a 1e-3 scale-factor error
        at 3 √(εωn), none at all at 10 √(εωn)).
        """
        return 2j * omega * self.rate * self.zx

    @property
    def saturated(self) -> bool:
        """True when the last update clamped either force."""
        return self.in_phase.saturated or self.quadrature.saturated
