"""The pick-off readout: the open-loop modes' noise and ADC for the closed loop; the delay.

sim_node's :class:`~vibrogyro_ros.core.sim_stream.SimCore` gives a :class:`NoisyPickoffs` to
the closed loop (:class:`~vibrogyro_ros.core.closed_loop_sim.ClosedLoopSim`) when pick-off
noise or an ADC is configured. It is the open-loop readout, taken apart into its draws
and its sum so that the controller can read a block's samples as they are made
(:mod:`~vibrogyro_ros.core.control.measured`): the noise by
:func:`~vibrogyro_ros.core.noise.add_pickoff_noise` from the run's pick-off stream, in
sample order, the ADC by :func:`~vibrogyro_ros.core.noise.quantize`. The readings are the
numbers :func:`~vibrogyro_ros.core.noise.measure` gives for the same true states and
stream, bit for bit (tested).

``pickoff_delay`` (:class:`DelayLine`, every mode) is the readout's latency in samples: the
reading at sample ``k`` is of the true state at ``k − D`` (before sample 0, of sample 0),
with the noise drawn for the reading ``k``. So ``mass_state_batch`` carries, and the
controller reads, the state as the electronics see it ``D dt`` late.
"""

from __future__ import annotations

import numpy as np

from vibrogyro_ros.core.arrays import FloatArray
from vibrogyro_ros.core.gaussian import NormalSource
from vibrogyro_ros.core.noise import NoiseConfig, add_pickoff_noise, quantize


class DelayLine:
    """The true states ``delay`` samples late, fed in sample order (sample 0 first).

    Before sample 0 the line holds sample 0 (the readout's first conversion).
    """

    def __init__(self, delay: int) -> None:
        if isinstance(delay, bool) or not isinstance(delay, int) or delay < 1:
            raise ValueError(f"pickoff_delay: must be an integer >= 1, got {delay!r}")
        self.delay = delay
        self._held: FloatArray | None = None  # the last ``delay`` true states

    def shift(self, true: FloatArray) -> FloatArray:
        """The states of ``true``'s samples ``delay`` samples back (a new array)."""
        if true.shape[0] == 0:
            empty: FloatArray = np.array(true, dtype=np.float64, copy=True)
            return empty
        if self._held is None:
            self._held = np.repeat(true[:1], self.delay, axis=0)
        both: FloatArray = np.vstack((self._held, true))
        self._held = both[-self.delay :].copy()
        out: FloatArray = both[: true.shape[0]].copy()
        return out


class NoisyPickoffs:
    """The open-loop modes' pick-off noise and ADC (and the delay) as the closed loop's readout.

    :meth:`errors` draws the white pick-off noise of the next samples from ``rng`` by
    :func:`~vibrogyro_ros.core.noise.add_pickoff_noise` (as :func:`measure` does, in sample
    order); :meth:`read` adds it as that function does (the noise-free channels copied,
    so a ``-0.0`` stays one) and applies :func:`~vibrogyro_ros.core.noise.quantize`.
    """

    def __init__(self, noise: NoiseConfig, *, dt: float, rng: NormalSource, delay: int = 0) -> None:
        self.dt, self.rng = dt, rng
        self.delay = DelayLine(delay) if delay else None
        self.configure(noise)

    def configure(self, noise: NoiseConfig) -> None:
        """New densities or ADC from the next samples on (the stream carries on)."""
        self.noise = noise
        sig = noise.pickoff.sigmas(dt=self.dt)
        self._cols = [j for j in range(4) if sig[j] > 0.0]

    @property
    def additive(self) -> bool:
        """True without an ADC or a delay: a reading is the true state plus its error."""
        return self.noise.adc.is_identity and self.delay is None

    def errors(self, n: int) -> FloatArray:
        """The pick-off noise of the next ``n`` samples (zeros on noise-free channels)."""
        zero = np.zeros((n, 4))
        if not self._cols or n == 0:
            return zero
        # (``out`` must not be the state: the draws are added to it)
        out = np.empty((n, 4))
        return add_pickoff_noise(zero, self.noise.pickoff, dt=self.dt, rng=self.rng, out=out)

    def read(self, true: FloatArray, errors: FloatArray) -> FloatArray:
        """What the instrument reads: ``true`` (delayed) plus ``errors``, then the ADC.

        With a delay, each call's ``true`` are the next samples after the last call's.
        """
        if self.delay is not None:
            true = self.delay.shift(true)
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
