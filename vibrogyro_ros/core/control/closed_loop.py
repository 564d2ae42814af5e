"""The closed-loop propagation driver: the controller and the resonator, interval by interval.

Each control interval of ``samples_per_update`` samples:

1. the controller's forces for the interval, held as sinusoids
   (:class:`~vibrogyro_ros.core.control.forces.HeldForces`);
2. the interval propagated exactly by the general path of
   :class:`~vibrogyro_ros.core.propagator.Propagator` (the forces as its sinusoidal drive,
   the resonator's parameters and Ωz at the samples as given for that interval), or, at a
   constant rate, by the same solution split into its particular and homogeneous parts
   (:mod:`~vibrogyro_ros.core.control.harmonic`, several times faster);
3. the pick-offs (the true states, or what ``measure`` makes of them: noise, ADC, delay)
   demodulated against the carrier (:mod:`~vibrogyro_ros.core.control.demod`);
4. the loops updated from the amplitudes.

At a constant rate with no ``measure``, steps 2 and 3 are done together from the interval's
solution (:mod:`~vibrogyro_ros.core.control.batch`: the amplitudes without the samples,
the samples of many intervals afterwards), the same to rounding.

A run is a pure function of its inputs: the controller has no clock or randomness of its
own (``measure`` carries any noise, from a Generator of the caller's).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike

from vibrogyro_ros.core.arrays import FloatArray
from vibrogyro_ros.core.control.controller import LOOP_STATES, ControlConfig
from vibrogyro_ros.core.control.forces import HeldSeries
from vibrogyro_ros.core.control.stream import ClosedLoopStream
from vibrogyro_ros.core.gaussian import NormalSource
from vibrogyro_ros.core.params import ResonatorParams, ThermalNoise, check_int

#: Intervals per stream step at constant parameters and rate (bounds the block's memory).
_INTERVALS_PER_STEP = 2048


@dataclass(frozen=True)
class ClosedLoopRun:
    """Samples and loop states of a closed-loop run.

    ``t, state, force, omega_z, phi`` per sample (as a propagator :class:`Block`);
    ``t_update`` the end of each interval; ``loop`` the states of :data:`LOOP_STATES` at
    each update (the measurement refers to the interval before ``t_update``); ``held`` the
    forces of every interval (for an independent re-integration).
    """

    t: FloatArray
    state: FloatArray
    force: FloatArray
    omega_z: FloatArray
    phi: FloatArray
    t_update: FloatArray
    loop: dict[str, FloatArray]
    held: HeldSeries = field(repr=False)


ParamsOf = ResonatorParams | Callable[[float], ResonatorParams]
RateOf = float | Callable[[FloatArray], FloatArray]


def run_closed_loop(
    params: ParamsOf,
    config: ControlConfig,
    *,
    dt: float,
    n_updates: int,
    omega_z: RateOf = 0.0,
    state0: ArrayLike = (0.0, 0.0, 0.0, 0.0),
    measure: Callable[[FloatArray], FloatArray] | None = None,
    keep_samples: bool = True,
    method: Literal["harmonic", "general"] = "harmonic",
    thermal: ThermalNoise | None = None,
    rng: NormalSource | None = None,
) -> ClosedLoopRun:
    """Run ``n_updates`` control intervals from ``state0`` at rest time 0.

    ``params`` is the resonator, or a function of the interval's start time giving it
    (held over the interval: a temperature ramp as steps). ``omega_z`` is a constant or a
    function of the sample times (linear between samples, as the propagator takes it).
    ``measure`` maps an interval's true states ``(N, 4)`` to the pick-offs. With
    ``keep_samples`` False only the loop states (and the last state) are kept.

    ``method`` ``harmonic`` propagates the intervals at a constant rate by their particular
    and homogeneous parts (:mod:`~vibrogyro_ros.core.control.harmonic`) and the others by the
    general path; ``general`` uses the general path of :class:`Propagator` for all. Both are
    exact; they agree to rounding. ``thermal`` adds the thermomechanical force noise, drawn
    from ``rng`` (four normals a sample, in sample order, by either method).
    """
    n_upd = check_int("n_updates", n_updates, 1)
    n = config.samples_per_update
    rate_of = omega_z
    w0 = float(rate_of(np.zeros(1))[0]) if callable(rate_of) else float(rate_of)
    stream = ClosedLoopStream(
        config, dt=dt, state0=state0, omega_z0=w0, method=method, thermal=thermal, rng=rng,
        measure=measure,
    )  # fmt: skip
    rows: list[FloatArray] = []
    held: list[HeldSeries] = []
    total = n * n_upd if keep_samples else n
    states = np.empty((total, 4))
    forces = np.empty((total, 2))
    rates = np.empty(total)
    phis = np.empty(total)
    # Constant parameters and rate: the stream takes many intervals a step (its batched path).
    per_step = 1 if callable(params) or callable(rate_of) else _INTERVALS_PER_STEP
    tau = dt * np.arange(1, n * per_step + 1, dtype=np.float64)
    k = 0
    while k < n_upd:
        c = min(per_step, n_upd - k)
        t0 = k * n * dt
        p = params(t0) if callable(params) else params
        w = rate_of(t0 + tau[: c * n]) if callable(rate_of) else np.full(c * n, w0)
        blk = stream.step(p, w)
        rows.append(blk.rows)
        held.append(blk.held)
        if keep_samples:
            j, m = k * n, c * n
            states[j : j + m], forces[j : j + m] = blk.state, blk.force
            rates[j : j + m], phis[j : j + m] = w, blk.phi
        else:
            states[:], forces[:] = blk.state[-n:], blk.force[-n:]
            rates[:], phis[:] = w[-n:], blk.phi[-n:]
        k += c
    t = dt * np.arange(1, total + 1, dtype=np.float64)
    if not keep_samples:
        t = t + (n_upd - 1) * n * dt
    table = np.vstack(rows)
    loop = {name: table[:, i] for i, name in enumerate(LOOP_STATES)}
    return ClosedLoopRun(
        t=t, state=states, force=forces, omega_z=rates, phi=phis,
        t_update=n * dt * np.arange(1, n_upd + 1, dtype=np.float64), loop=loop,
        held=HeldSeries.concat(held),
    )  # fmt: skip
