"""Loop gains from the averaged dynamics of the resonator (first-order averaging).

With ``z = Re[Z e^{iθ}]`` on an axis of natural frequency ωn, damping ε and force
``Re[U e^{iθ}]`` held at the carrier frequency ω = θ̇, averaging over a period gives

    Ż = −(ε/2) Z + iΔ Z − i U / (2ω),    Δ = (ωn² − ω²) / (2ω)

(Park, Tan, Kim & Hong 2009, the amplitude and phase equations of the drive loop; Lynch's
averaging for whole-angle operation, the same equation per axis). Each loop here acts on
one real slow variable of that equation:

- the **PLL** on the phase error ψ of the response relative to the carrier. The forces are
  applied in the measured phase, so ψ̇ = Δ ≈ ωn − ω: a pure integrator of the frequency
  error. A type-3 loop (two integrators behind a proportional path) tracks a frequency ramp
  (ωn through a temperature ramp) with no steady phase error; its three poles are put at
  ``−ω_L``: ``s³ + 3ω_L s² + 3ω_L² s + ω_L³``.
- the **AGC**, the energy loop, the rebalance and the quadrature loops on a plant
  ``ẋ = −(ε/2) x + u / (2ω)``: a PI controller with both closed-loop poles at ``−ω_L``:
  ``s² + (ε/2 + kp/(2ω)) s + ki/(2ω) = (s + ω_L)²``.

ω_L is a fraction of the update rate (the loops run once per control interval, with a
delay of about 1.5 intervals from the averaging and the hold), by default 2 %: ω_L T =
0.126 rad, which leaves the continuous design's margins within ~11° of phase.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

#: Loop bandwidth as a fraction of the update rate 2π/T when none is given.
DEFAULT_BANDWIDTH_FRACTION = 0.02


@dataclass(frozen=True, slots=True)
class PiGains:
    """``u = kp e + ki ∫e`` for the plant ``ẋ = −pole x + gain u``."""

    kp: float
    ki: float


@dataclass(frozen=True, slots=True)
class PllGains:
    """``ω = ω_c + kp ψ + ∫(ki ψ + ∫ kii ψ)`` for the plant ``ψ̇ = ωn − ω``."""

    kp: float
    ki: float
    kii: float


def default_bandwidth(update_interval: float) -> float:
    """ω_L (rad/s) for a control interval ``update_interval`` (s)."""
    return DEFAULT_BANDWIDTH_FRACTION * 2.0 * math.pi / update_interval


def pll_gains(bandwidth: float) -> PllGains:
    """Type-3 PLL with a triple pole at ``−bandwidth`` (rad/s)."""
    w = bandwidth
    return PllGains(kp=3.0 * w, ki=3.0 * w * w, kii=w**3)


def amplitude_gains(*, bandwidth: float, eps: float, omega: float) -> PiGains:
    """PI gains for ``ẋ = −(ε/2) x + u/(2ω)`` with a double pole at ``−bandwidth``."""
    b = 1.0 / (2.0 * omega)
    return PiGains(kp=(2.0 * bandwidth - 0.5 * eps) / b, ki=bandwidth * bandwidth / b)


def closed_loop_poles_pi(gains: PiGains, *, eps: float, omega: float) -> tuple[complex, complex]:
    """Poles of the averaged PI loop (both at ``−ω_L`` by design): for stability checks."""
    b = 1.0 / (2.0 * omega)
    c1 = 0.5 * eps + b * gains.kp
    c0 = b * gains.ki
    disc = complex(c1 * c1 - 4.0 * c0) ** 0.5
    return (-c1 + disc) / 2.0, (-c1 - disc) / 2.0
