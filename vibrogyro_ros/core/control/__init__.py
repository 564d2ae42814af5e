"""Closed-loop operation: the device's electronics around the resonator.

- ``demod``: complex amplitudes of the pick-offs over one control interval;
- ``gains``: loop gains from the averaged dynamics (Park et al. 2009, Lynch);
- ``loops``: the PI and type-3 PLL primitives;
- ``drive_loop``: PLL + AGC on the drive mode (y);
- ``rebalance``: force-to-rebalance of the sense mode (x): rate and quadrature;
- ``whole_angle``: energy and quadrature control of a free pattern;
- ``forces``: forces held as sinusoids over an interval, as a propagator drive;
- ``closed_loop``: the interval-by-interval driver, :func:`run_closed_loop`.
"""

from __future__ import annotations

from vibrogyro_ros.core.control.closed_loop import (
    CONTROL_MODES,
    LOOP_STATES,
    ClosedLoopRun,
    ControlConfig,
    Controller,
    ControlMode,
    run_closed_loop,
)
from vibrogyro_ros.core.control.forces import HeldForces

__all__ = [
    "CONTROL_MODES",
    "LOOP_STATES",
    "ClosedLoopRun",
    "ControlConfig",
    "ControlMode",
    "Controller",
    "HeldForces",
    "run_closed_loop",
]
