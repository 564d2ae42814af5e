"""The test devices of the closed-loop tests: 10 kHz, 32 samples a period, a µm amplitude."""

from __future__ import annotations

import math

from vibrogyro_ros.core.control import ControlConfig
from vibrogyro_ros.core.params import ResonatorParams

OMEGA_N = 2.0 * math.pi * 1.0e4
SPP = 32
DT = 2.0 * math.pi / OMEGA_N / SPP
AMPLITUDE = 1e-6
PERIOD = SPP * DT


def isotropic(q: float, **extra: float) -> ResonatorParams:
    """The isotropic resonator at Q = ``q``, with ``extra`` fields replaced."""
    eps = OMEGA_N / q
    fields = {"k_xx": OMEGA_N**2, "k_yy": OMEGA_N**2, "c_xx": eps, "c_yy": eps}
    fields.update(extra)
    return ResonatorParams(**fields)


def config(mode: str, q: float, **extra: object) -> ControlConfig:
    """The controller for the Q = ``q`` device in ``mode``."""
    return ControlConfig(
        mode=mode,  # type: ignore[arg-type]
        amplitude=AMPLITUDE,
        omega_center=OMEGA_N,
        eps=OMEGA_N / q,
        **extra,  # type: ignore[arg-type]
    )
