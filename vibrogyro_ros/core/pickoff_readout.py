"""The pick-off readout of the closed-loop modes: the open-loop modes' noise and ADC.

sim_node's :class:`~vibrogyro_ros.core.sim_stream.SimCore` gives a :class:`NoisyPickoffs` to
the closed loop (:class:`~vibrogyro_ros.core.closed_loop_sim.ClosedLoopSim`) when pick-off
noise or an ADC is configured. It is the open-loop readout, taken apart into its draws
and its sum so that the controller can read a block's samples as they are made
(:mod:`~vibrogyro_ros.core.control.measured`): the noise by
:func:`~vibrogyro_ros.core.noise.add_pickoff_noise` from the run's pick-off stream, in
sample order, the ADC by :func:`~vibrogyro_ros.core.noise.quantize`. The readings are the
numbers :func:`~vibrogyro_ros.core.noise.measure` gives for the same true states and
stream, bit for bit (tested).
"""

from __future__ import annotations

import numpy as np

from vibrogyro_ros.core.arrays import FloatArray
from vibrogyro_ros.core.gaussian import NormalSource
from vibrogyro_ros.core.noise import NoiseConfig, add_pickoff_noise, quantize


class NoisyPickoffs:
    """The open-loop modes' pick-off noise and ADC as the closed loop's readout.

    :meth:`errors` draws the white pick-off noise of the next samples from ``rng`` by
    :func:`~vibrogyro_ros.core.noise.add_pickoff_noise` (as :func:`measure` does, in sample
    order); :meth:`read` adds it as that function does (the noise-free channels copied,
    so a ``-0.0`` stays one) and applies :func:`~vibrogyro_ros.core.noise.quantize`.
    """

    def __init__(self, noise: NoiseConfig, *, dt: float, rng: NormalSource) -> None:
        self.dt, self.rng = dt, rng
        self.configure(noise)

    def configure(self, noise: NoiseConfig) -> None:
        """New densities or ADC from the next samples on (the stream carries on)."""
        self.noise = noise
        sig = noise.pickoff.sigmas(dt=self.dt)
        self._cols = [j for j in range(4) if sig[j] > 0.0]

    @property
    def additive(self) -> bool:
        """True without an ADC: a reading is the true state plus its error."""
        return self.noise.adc.is_identity

    def errors(self, n: int) -> FloatArray:
        """The pick-off noise of the next ``n`` samples (zeros on noise-free channels)."""
        zero = np.zeros((n, 4))
        if not self._cols or n == 0:
            return zero
        # (``out`` must not be the state: the draws are added to it)
        out = np.empty((n, 4))
        return add_pickoff_noise(zero, self.noise.pickoff, dt=self.dt, rng=self.rng, out=out)

    def read(self, true: FloatArray, errors: FloatArray) -> FloatArray:
        """What the instrument reads: ``true`` plus ``errors``, then the ADC."""
        cols = self._cols
        if len(cols) == 4:
            out = true + errors
        else:
            out = np.array(true, dtype=np.float64, copy=True)
            if cols:
                out[:, cols] += errors[:, cols]
        if not self.noise.adc.is_identity:
            quantize(out, self.noise.adc, in_place=True)
        return out
