"""Whole-angle control: energy and quadrature loops keep a free pattern alive.

The motion ``(x, y) = Re[(X, Y) e^{iθ_c}]`` against the carrier θ_c is a pattern of major
amplitude ``a``, minor ``q``, axis angle θ and temporal phase φ:

    (X, Y) = e^{iφ} (a n − i q m),   n = (cos θ, sin θ),  m = (−sin θ, cos θ)

(the ellipse (29)/(30) of the paper; θ is the angle of eq. (8)). From ``E = |X|² + |Y|² =
a² + q²``, ``R = |X|² − |Y|² = (a² − q²) cos 2θ``, ``S = 2 Re(X̄Y) = (a² − q²) sin 2θ``
and ``2aq = −2 Im(X̄Y)`` all four follow. With forces ``(U_x, U_y) = e^{iφ}(i g n + k m)``
the averaged dynamics (Lynch) are ``ȧ = −(ε/2) a + g/(2ω)`` (energy),
``q̇ = −(ε/2) q + k/(2ω)`` (quadrature), ``φ̇ = ωn − ω`` (PLL), and θ is left free: it
precesses at −Ωz plus the drift of the imperfections, e.g. ``¼(ε_x − ε_y) sin 2(θ − θ_ε)``
for damping anisotropy. The angle estimate is θ (the case turned by −(θ − θ0)); the rate
its negative derivative.
"""

from __future__ import annotations

import cmath
import math

from vibrogyro_ros.core.control.gains import amplitude_gains
from vibrogyro_ros.core.control.loops import PhaseLockedLoop, PiLoop


def pattern(zx: complex, zy: complex) -> tuple[float, float, float, float]:
    """``(a, q, θ, φ)`` of the amplitudes, θ in ``(−π/2, π/2]``."""
    e = abs(zx) ** 2 + abs(zy) ** 2
    p = zx.conjugate() * zy
    r = abs(zx) ** 2 - abs(zy) ** 2
    s = 2.0 * p.real
    theta = 0.5 * math.atan2(s, r)
    two_aq = -2.0 * p.imag
    d = math.sqrt(max(e * e - two_aq * two_aq, 0.0))
    a = math.sqrt(0.5 * (e + d))
    q = two_aq / (2.0 * a) if a > 0.0 else 0.0
    phi = cmath.phase(zx * math.cos(theta) + zy * math.sin(theta))
    return a, q, theta, phi


class WholeAngleLoop:
    """PLL, energy and quadrature loops of whole-angle operation.

    ``theta`` is followed continuously (a change of more than π/2 between updates is taken
    the short way), so it counts turns of the pattern.
    """

    def __init__(
        self,
        *,
        amplitude: float,
        omega_center: float,
        eps: float,
        bandwidth: float,
        max_force: float,
        theta0: float = 0.0,
        omega_range: float = 0.2,
    ) -> None:
        self.amplitude_set = amplitude
        self.pll = PhaseLockedLoop.centred(bandwidth, omega_center, omega_range)
        gains = amplitude_gains(bandwidth=bandwidth, eps=eps, omega=omega_center)
        self.energy = PiLoop(
            gains, lo=-max_force, hi=max_force, feedforward=eps * omega_center * amplitude
        )
        self.quad = PiLoop(gains, lo=-max_force, hi=max_force)
        self.theta = theta0
        self.lead = 0.0
        self.mid = 0.0
        self.phase = 0.0
        self.a = 0.0
        self.q = 0.0
        self.rate = 0.0
        self.started = False

    def force(self) -> tuple[complex, complex]:
        """Complex forces on x and y for the next interval, against the carrier.

        Along the pattern predicted to the next interval's middle (θ measured at the last
        one's, moved on by the rate): a force along an axis that lags the precessing
        pattern by δθ has a velocity-phase part across it, which turns the pattern at
        (ε/2) δθ (0.3 % of the rate at Q = 10³ with a delay of one interval).

        And turned by ``Ω̂ sin(2β)/(2ω)``, β the oscillation's phase ``θ_c + φ`` at the
        interval's middle. The held axis is fixed while the pattern turns through it, so
        the force's part across the pattern goes linearly through zero over the interval;
        the turning it causes is that part times ``1 − cos 2(ωt + φ)``, whose average over
        whole periods is not zero but ``−Ω̂ sin(2β)/(2ω)`` of misalignment. Uncorrected,
        that is a scale-factor error of ``sin(2β)/(4Q)``, which depends on where the
        oscillation's phase falls on the update grid: up to 2.5e-4 (1.6e-3 rad a turn at
        Q = 10³, Ωz = 100 rad/s, β = 45°); with the correction below 1e-8 rad a turn at
        every β (``vibrogyro bench core --whole-angle-seconds``).
        """
        theta = self.theta - self.rate * self.lead
        # the axis against the twice-frequency part of the turning (class docstring)
        osc = self.pll.theta + self.pll.omega * self.mid + self.phase
        theta += self.rate * math.sin(2.0 * osc) / (2.0 * self.pll.omega)
        c, s = math.cos(theta), math.sin(theta)
        g, k = self.energy.output, self.quad.output
        rot = cmath.exp(1j * self.phase)
        return rot * (1j * g * c - k * s), rot * (1j * g * s + k * c)

    def update(
        self, zx: complex, zy: complex, interval: float, *, lead: float, mid: float = 0.0
    ) -> None:
        """Loop update from the amplitudes measured over the last interval.

        ``lead`` is the time from the measurement (the mean of the interval's samples) to
        the middle of the next interval's forces: ``interval − dt/2``; ``mid`` the time
        from the next interval's start to its middle (``interval/2``; 0 leaves the axis
        uncorrected for the oscillation's phase, the former behaviour, to first order).
        """
        a, q, theta, _ = pattern(zx, zy)
        # The nearest branch of θ (mod π) to the last one; φ follows the branch.
        theta = self.theta + (theta - self.theta + 0.5 * math.pi) % math.pi - 0.5 * math.pi
        phi = cmath.phase(zx * math.cos(theta) + zy * math.sin(theta))
        if self.started:
            self.rate = -(theta - self.theta) / interval
        self.started = True
        self.lead, self.mid = lead, mid
        self.theta, self.a, self.q, self.phase = theta, a, q, phi
        self.pll.advance(interval)
        self.pll.update(phi, interval)
        self.energy.update(self.amplitude_set - math.hypot(a, q), interval)
        self.quad.update(-q, interval)

    @property
    def saturated(self) -> bool:
        """True when the last update clamped a force or the PLL's frequency."""
        return self.energy.saturated or self.quad.saturated or self.pll.saturated
