"""The loop closed on measured pick-offs: the samples the device's electronics actually read.

A :class:`~vibrogyro_ros.core.control.stream.ClosedLoopStream` given a :class:`Pickoffs`
makes, for each block, the additive pick-off errors of its samples first
(:meth:`Pickoffs.errors`, drawn in sample order), then reads every sample through them
(:meth:`Pickoffs.read`: true state plus error, then whatever the readout does that is not
additive, the ADC). The controller demodulates those readings, and the stream hands the
same array out as the block's ``measured`` samples: what the controller read and what the
simulator publishes are one array, not two computations.

The batched path (:mod:`~vibrogyro_ros.core.control.batch`) closes the loop on the
amplitudes of the interval's exact solution, without the samples. Demodulation is linear,
``demod(true + e) = demod(true) + demod(e)``, so with additive errors only
(:attr:`Pickoffs.additive`) the stream keeps that path and :class:`MeasuredController`
adds ``demod(e)`` of each interval's errors to the amplitudes before its loops update (one
carrier and one demodulation of ``N`` samples per update); the compiled loop
(:mod:`~vibrogyro_ros.core.control.kernel`) takes the same errors
(:meth:`MeasuredController.pending`) and adds their demodulation in its own sums, so noisy
runs stay compiled. A non-additive readout (an ADC)
needs the true samples before the update and takes the per-sample path.
"""

from __future__ import annotations

import cmath
from typing import Protocol

import numpy as np

from vibrogyro_ros.core.arrays import ComplexArray, FloatArray
from vibrogyro_ros.core.control.controller import ControlConfig, Controller


class Pickoffs(Protocol):
    """What the pick-offs make of the true states (the readout of a :class:`ClosedLoopStream`).

    ``errors(n)`` gives the additive errors ``(n, 4)`` of the next ``n`` samples, drawn in
    sample order (so the values do not depend on how a run is cut into blocks);
    ``read(true, errors)`` the readings ``(n, 4)`` of the next true states with those
    errors (a new array; ``true`` is left as it is; called once per sample, in order, so a
    readout may hold states back: a latency). ``additive`` is True when ``read`` is
    ``true + errors`` exactly, to rounding (no ADC, no latency).
    """

    @property
    def additive(self) -> bool:
        """Whether the readout is the true state plus the errors (no ADC)."""
        ...

    def errors(self, n: int) -> FloatArray:
        """The additive errors of the next ``n`` samples."""
        ...

    def read(self, true: FloatArray, errors: FloatArray) -> FloatArray:
        """The readings of ``true`` with ``errors``."""
        ...


class MeasuredController(Controller):
    """A :class:`Controller` whose batched updates add the demodulated pick-off errors.

    Between :meth:`correct` and :meth:`stop`, every :meth:`update_amplitudes` (the batched
    path's update) takes the next interval's rows of the errors given, demodulates them
    against the held forces' carrier (in whole-angle mode with the velocities at the rate
    estimate, as the amplitudes it is given) and adds them. Outside, it is the controller.
    A batched loop must update it through :meth:`update_amplitudes`, or add the errors of
    :meth:`pending` itself and :meth:`advance` (the compiled loop,
    :mod:`~vibrogyro_ros.core.control.kernel`); the stream checks that every update was
    corrected.
    """

    #: a batched loop must call :meth:`update_amplitudes` or add :meth:`pending` itself
    corrects_amplitudes = True

    def __init__(self, config: ControlConfig, *, dt: float) -> None:
        super().__init__(config, dt=dt)
        n = config.samples_per_update
        self._errors: ComplexArray | None = None  # (intervals, 4, N): channels by sample
        self._real: FloatArray = np.zeros((0, n, 4))  # the same (intervals, N, 4), as given
        self._next = 0
        self._minus_i_steps = -1j * dt * np.arange(1, n + 1, dtype=np.float64)

    def correct(self, errors: FloatArray) -> None:
        """Add ``errors``' intervals, ``N`` rows each from row 0, to the next updates."""
        n = self.config.samples_per_update
        k = errors.shape[0] // n
        self._real = np.ascontiguousarray(errors[: k * n].reshape(k, n, 4))
        self._errors = self._real.transpose(0, 2, 1).astype(np.complex128)
        self._next = 0

    def pending(self, count: int) -> FloatArray | None:
        """The errors ``(≤ count, N, 4)`` of the next updates (a compiled loop's), or None.

        None outside :meth:`correct`; a loop that adds them itself calls :meth:`advance`.
        """
        if self._errors is None:
            return None
        return self._real[self._next : self._next + count]

    def advance(self, k: int) -> None:
        """Count ``k`` updates as corrected (by a loop that added :meth:`pending` itself)."""
        self._next += k

    def stop(self) -> int:
        """Back to the plain controller; how many updates were corrected since :meth:`correct`.

        (The per-sample path demodulates the readings themselves.)
        """
        self._errors = None
        return self._next

    def update_amplitudes(self, zx: complex, zy: complex) -> list[float]:
        """The controller's update, from the amplitudes plus the interval's errors'.

        The errors' demodulation of :func:`~vibrogyro_ros.core.control.demod.demodulate`:
        ``Σ_j e_j Ē_j`` per channel (``Ē_j = e^{−iωj dt}``) by one product, then the
        carrier's start ``e^{−iθ0}``, the velocities over ω (at the rate estimate).
        """
        errors = self._errors
        if errors is not None:
            held = self.held
            w = held.omega
            b0, b1, b2, b3 = (errors[self._next] @ np.exp(w * self._minus_i_steps)).tolist()
            self._next += 1
            rate = self.whole.rate if self.whole is not None else 0.0
            scale = cmath.exp(-1j * held.theta0) / errors.shape[2]
            inv = 1.0 / w
            zx += scale * (b0 - 1j * inv * (b2 - rate * b1))
            zy += scale * (b1 - 1j * inv * (b3 + rate * b0))
        return super().update_amplitudes(zx, zy)
