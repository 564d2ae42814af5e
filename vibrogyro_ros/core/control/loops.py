"""The loop primitives: a PI controller with conditional integration, a type-3 PLL.

Both integrate with the control interval ``T`` they are given (forward Euler on the
averaged variables, which change little over one interval at the bandwidths of
:mod:`~vibrogyro_ros.core.control.gains`).
"""

from __future__ import annotations

import math

from vibrogyro_ros.core.control.gains import PiGains, PllGains, pll_gains


def wrap_pi(angle: float) -> float:
    """``angle`` wrapped into ``(−π, π]``."""
    return angle - 2.0 * math.pi * math.floor((angle + math.pi) / (2.0 * math.pi))


class PiLoop:
    """``u = feedforward + kp e + I``, ``I += ki T e``; ``u`` clamped to ``[lo, hi]``.

    Conditional integration (anti-windup): while the output is clamped, the integrator only
    moves back towards the range. ``saturated`` says whether the last output was clamped.
    """

    def __init__(self, gains: PiGains, *, lo: float, hi: float, feedforward: float = 0.0) -> None:
        self.gains = gains
        self.lo = lo
        self.hi = hi
        self.feedforward = feedforward
        self.integral = 0.0
        self.output = min(max(feedforward, lo), hi)
        self.saturated = False

    def update(self, error: float, interval: float) -> float:
        """The new output for ``error`` measured over the last interval of ``interval`` s."""
        g = self.gains
        step = g.ki * interval * error
        raw = self.feedforward + g.kp * error + self.integral + step
        if raw > self.hi:
            self.saturated = True
            if step < 0.0:
                self.integral += step
            out = self.hi
        elif raw < self.lo:
            self.saturated = True
            if step > 0.0:
                self.integral += step
            out = self.lo
        else:
            self.saturated = False
            self.integral += step
            out = raw
        self.output = out
        return out


class PhaseLockedLoop:
    """Type-3 PLL: carrier phase θ and frequency ``ω = ω_c + kp ψ + I1``.

    ``I1 += T (ki ψ + I2)``, ``I2 += T kii ψ``. ``theta`` is the carrier phase at the start
    of the next interval (kept in ``(−π, π]``); ``omega`` its frequency over that interval,
    held within ``[omega_lo, omega_hi]`` (``saturated`` when clamped).
    """

    def __init__(
        self,
        gains: PllGains,
        *,
        omega_center: float,
        omega_lo: float,
        omega_hi: float,
        theta0: float = 0.0,
    ) -> None:
        self.gains = gains
        self.omega_center = omega_center
        self.omega_lo = omega_lo
        self.omega_hi = omega_hi
        self.omega = omega_center
        self.theta = theta0
        self.i1 = 0.0
        self.i2 = 0.0
        self.saturated = False

    @classmethod
    def centred(cls, bandwidth: float, omega_center: float, omega_range: float) -> PhaseLockedLoop:
        """Gains for ``bandwidth``, range ``omega_center (1 ± omega_range)``."""
        return cls(
            pll_gains(bandwidth),
            omega_center=omega_center,
            omega_lo=omega_center * (1.0 - omega_range),
            omega_hi=omega_center * (1.0 + omega_range),
        )

    def advance(self, interval: float) -> None:
        """Move the carrier phase over one interval at the held frequency."""
        self.theta = wrap_pi(self.theta + self.omega * interval)

    def update(self, psi: float, interval: float) -> None:
        """New frequency from the phase error ``psi`` (rad) of the last interval."""
        g = self.gains
        i2 = self.i2 + interval * g.kii * psi
        i1 = self.i1 + interval * (g.ki * psi + self.i2)
        raw = self.omega_center + g.kp * psi + i1
        if self.omega_lo <= raw <= self.omega_hi:
            self.i1, self.i2, self.saturated = i1, i2, False
            self.omega = raw
        else:
            self.saturated = True
            self.omega = min(max(raw, self.omega_lo), self.omega_hi)
