"""The drive loop: a PLL on the drive mode's phase and an AGC on its amplitude.

The drive axis is y, as in the open-loop forced mode (eq. 3). Over each interval the force
on y is ``Re[i g e^{iψ} e^{iθ}]``: along the velocity of the response ``Y = A e^{iψ}``
measured over the last interval, so the force leads the displacement by 90° (the drive
mode's resonance) whatever the carrier's phase error, and the averaged plant is
``Ȧ = −(ε/2) A + g/(2ω)``, ``ψ̇ = ωn − ω`` (:mod:`~vibrogyro_ros.core.control.gains`). The
PLL moves ω until ψ stops moving, i.e. to the drive mode's resonance; the AGC's ``g``
holds ``A`` at its set point, from rest (at zero amplitude there is no phase, and the
drive pumps at the centre frequency).
"""

from __future__ import annotations

import cmath

from vibrogyro_ros.core.control.gains import amplitude_gains
from vibrogyro_ros.core.control.loops import PhaseLockedLoop, PiLoop


class DriveLoop:
    """PLL + AGC holding the y-mode at ``amplitude`` (m) on its resonance.

    Parameters
    ----------
    amplitude
        Set point of ``|Y|`` (m).
    omega_center
        PLL centre and starting frequency (rad/s).
    eps
        The model's damping ε (1/s), for the gains and the AGC's feed-forward ``ε ω A``.
    bandwidth
        Loop bandwidth ω_L (rad/s) of both loops.
    max_force
        Largest drive force amplitude per unit mass (m/s²).
    omega_range
        Relative half-width of the PLL's frequency range around ``omega_center``.
    """

    def __init__(
        self,
        *,
        amplitude: float,
        omega_center: float,
        eps: float,
        bandwidth: float,
        max_force: float,
        omega_range: float = 0.2,
    ) -> None:
        self.amplitude_set = amplitude
        self.pll = PhaseLockedLoop.centred(bandwidth, omega_center, omega_range)
        self.agc = PiLoop(
            amplitude_gains(bandwidth=bandwidth, eps=eps, omega=omega_center),
            lo=-max_force,
            hi=max_force,
            feedforward=eps * omega_center * amplitude,
        )
        self.amplitude = 0.0
        self.phase = 0.0
        #: ψ of the last interval relative to the phase the force was applied in (rad).
        self.phase_error = 0.0
        self.applied_phase = 0.0

    @property
    def locked_floor(self) -> float:
        """Below this amplitude the response's phase is not used (1e-3 of the set point)."""
        return 1e-3 * self.amplitude_set

    def force(self) -> complex:
        """Complex force on y for the next interval, against the carrier."""
        return 1j * self.agc.output * cmath.exp(1j * self.applied_phase)

    def update(self, zy: complex, interval: float) -> None:
        """Loop update from the y amplitude ``zy`` measured over the last interval."""
        a = abs(zy)
        self.amplitude = a
        psi = cmath.phase(zy) if a > self.locked_floor else 0.0
        self.phase_error = psi - self.applied_phase
        self.phase = psi
        self.pll.advance(interval)
        self.pll.update(psi, interval)
        self.agc.update(self.amplitude_set - a, interval)
        self.applied_phase = psi

    @property
    def saturated(self) -> bool:
        """True when the last update clamped the AGC's force or the PLL's frequency."""
        return self.agc.saturated or self.pll.saturated
