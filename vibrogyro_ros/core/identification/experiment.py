"""Simulation of one identification test run, the forced motion (27)/(28) with the base at rest.

:func:`simulate_forced` runs the general model through the propagator (exact matrix exponential
for these constant coefficients) on a grid of whole drive periods; :func:`min_samples_per_period`
is the coarsest grid the propagator accepts for a suspension and drive.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from vibrogyro_ros.core.params import (
    MIN_SAMPLES_PER_PERIOD,
    Drive,
    ResonatorParams,
    check_positive,
    check_state,
)
from vibrogyro_ros.core.propagator import simulate


@dataclass(frozen=True, kw_only=True)
class ForcedRun:
    """Samples of one simulated identification test.

    Parameters
    ----------
    t
        Sample times (s), shape ``(N,)``, from 0 to ``periods · 2π/ω`` inclusive.
    state
        ``(x, y, ẋ, ẏ)`` at the samples, shape ``(N, 4)``.
    omega
        Drive frequency (rad/s).
    samples_per_period
        Samples per drive period.
    """

    t: NDArray[np.float64]
    state: NDArray[np.float64]
    omega: float
    samples_per_period: int

    def last_periods(self, n: int) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """``(t, state)`` over the last ``n`` whole drive periods (one sample per phase)."""
        if n < 1:
            raise ValueError(f"n: must be >= 1, got {n!r}")
        count = min(n * self.samples_per_period, self.t.size - 1)
        # Drop the final sample: it repeats the phase of the first one of the window.
        return self.t[-count - 1 : -1], self.state[-count - 1 : -1]


#: Most samples per drive period :func:`min_samples_per_period` returns (exact in float64).
_MAX_SAMPLES_PER_PERIOD = float(2**53)


def min_samples_per_period(params: ResonatorParams, *, omega: float) -> int:
    """Fewest samples per drive period the propagator accepts for this suspension.

    The propagator needs at least :data:`MIN_SAMPLES_PER_PERIOD` samples per period of the
    fastest resonance ``ω_max``; a drive slower than the resonance needs proportionally more.
    """
    w = check_positive("omega", omega)
    need = MIN_SAMPLES_PER_PERIOD * params.omega_max / w * (1.0 + 1e-12)
    # a drive 1e300 times slower than the resonance: no grid of ints holds it (the ceil of
    # an infinite need would overflow)
    if not need <= _MAX_SAMPLES_PER_PERIOD:
        raise ValueError(
            f"omega: {w:g} rad/s is too slow for this suspension: it needs {need:.3g} samples "
            f"per period (more than {_MAX_SAMPLES_PER_PERIOD:.0e})"
        )
    return max(3, math.ceil(need))


def simulate_forced(
    params: ResonatorParams,
    *,
    drive: Drive,
    periods: int,
    samples_per_period: int = 64,
    state0: ArrayLike = (0.0, 0.0, 0.0, 0.0),
) -> ForcedRun:
    """Simulate one identification test, the model (27)/(28), base at rest (Ωz = 0).

    Runs the general model through :func:`vibrogyro_ros.core.propagator.simulate`; with
    constant coefficients its step is the exact matrix exponential of the system augmented
    with the drive oscillator, so the grid only sets where the state is reported.

    Parameters
    ----------
    params
        Suspension and damping (``ResonatorParams.identification`` for (27)/(28));
        Ωx, Ωy and W must be zero (base at rest).
    drive
        The sinusoidal forcing (``Drive.identification`` for (28)).
    periods
        Whole drive periods to simulate, >= 1.
    samples_per_period
        Samples per drive period, at least :func:`min_samples_per_period`.
    state0
        Initial ``(x, y, ẋ, ẏ)`` (the paper: zero).
    """
    if params.has_base_extras:
        raise ValueError("params: the identification test needs the base at rest (Ωx=Ωy=W=0)")
    if isinstance(periods, bool) or int(periods) != periods or periods < 1:
        raise ValueError(f"periods: must be a whole number >= 1, got {periods!r}")
    w = check_positive("drive.omega", drive.omega)
    need = min_samples_per_period(params, omega=w)
    if (
        isinstance(samples_per_period, bool)
        or int(samples_per_period) != samples_per_period
        or samples_per_period < need
    ):
        raise ValueError(
            f"samples_per_period: must be a whole number >= {need} (at least "
            f"{MIN_SAMPLES_PER_PERIOD:g} per period of the fastest resonance, "
            f"{params.omega_max:.6g} rad/s, at the drive {w:.6g} rad/s), "
            f"got {samples_per_period!r}"
        )
    s0 = check_state(state0)
    m = int(samples_per_period)
    n = int(periods) * m
    # Integer multiples of one step: every period ends exactly on a whole period.
    t = np.arange(n + 1, dtype=np.float64) * (2.0 * math.pi / w / m)
    blk = simulate(params, t=t, omega_z=np.zeros(n + 1), state0=s0, drive=drive)
    return ForcedRun(t=blk.t, state=blk.state, omega=w, samples_per_period=m)
