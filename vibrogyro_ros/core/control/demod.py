"""Synchronous demodulation of the pick-offs over one control interval.

Against the carrier ``θ_j`` at the interval's samples, the complex amplitude of a channel
is the mean of ``(q_j − i q̇_j/ω) e^{−iθ_j}``: for a sinusoid ``q = Re[Q e^{iθ}]`` at the
carrier frequency ω this is ``Q`` exactly at every sample, whatever the interval's length
(no 2ω ripple, no need for a whole number of periods); the mean only averages the noise and
the slow change of the envelope (the result refers to the interval's middle).
"""

from __future__ import annotations

import numpy as np

from vibrogyro_ros.core.arrays import ComplexArray, FloatArray


def carrier(theta0: float, omega: float, dt: float, n: int) -> FloatArray:
    """Carrier phase at the ``n`` samples of an interval: ``θ0 + ω j dt``, ``j = 1..n``."""
    return theta0 + omega * dt * np.arange(1, n + 1, dtype=np.float64)


def demodulate(
    states: FloatArray,
    theta: FloatArray,
    omega: float,
    *,
    omega_z: float = 0.0,
    carrier_exp: ComplexArray | None = None,
) -> tuple[complex, complex]:
    """Complex amplitudes ``(X, Y)`` of x and y over an interval's states ``(N, 4)``.

    With ``omega_z`` (a rate estimate) the velocities are taken in inertial axes,
    ``ẋ − Ωz y, ẏ + Ωz x``: a pattern fixed in inertial space precesses in the case frame,
    and with case-frame velocities its amplitudes carry a false quadrature ``a Ωz/(2ω)``
    and an amplitude error of the same order (digest, notes on eq. (8)). ``carrier_exp``,
    when the caller has it, is ``e^{iθ}`` at the samples (saves the exponentials).
    """
    rot = np.exp(-1j * theta) if carrier_exp is None else carrier_exp.conj()
    inv = 1.0 / omega
    vx, vy = states[:, 2], states[:, 3]
    if omega_z:
        vx = vx - omega_z * states[:, 1]
        vy = vy + omega_z * states[:, 0]
    zx = (states[:, 0] - 1j * inv * vx) @ rot
    zy = (states[:, 1] - 1j * inv * vy) @ rot
    n = states.shape[0]
    return complex(zx) / n, complex(zy) / n
