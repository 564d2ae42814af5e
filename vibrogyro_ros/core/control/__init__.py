"""Closed-loop operation: the device's electronics around the resonator.

- ``demod``: complex amplitudes of the pick-offs over one control interval;
- ``gains``: loop gains from the averaged dynamics (Park et al. 2009, Lynch);
- ``loops``: the PI and type-3 PLL primitives;
- ``drive_loop``: PLL + AGC on the drive mode (y);
- ``rebalance``: force-to-rebalance of the sense mode (x): rate and quadrature;
- ``whole_angle``: energy and quadrature control of a free pattern;
- ``forces``: forces held as sinusoids over an interval, as a propagator drive, and a
  run's as one table (``HeldSeries``);
- ``harmonic``: exact propagation of a constant-rate interval (particular + free response);
- ``batch``: whole intervals at a constant rate with the loop closed on the amplitudes of
  that solution (the stream's fast path);
- ``kernel``, ``compiled_loop``: that loop compiled with numba when it is installed (the
  controller's state packed into an array; the same math to 1e-12);
- ``controller``: :class:`ControlConfig` and the :class:`Controller` of each mode;
- ``stream``: :class:`ClosedLoopStream`, the closed loop block by block (any block size);
- ``closed_loop``: :func:`run_closed_loop`, the stream over a run.
"""

from __future__ import annotations

from vibrogyro_ros.core.control.closed_loop import ClosedLoopRun, run_closed_loop
from vibrogyro_ros.core.control.controller import (
    CONTROL_MODES,
    LOOP_STATES,
    ControlConfig,
    Controller,
    ControlMode,
)
from vibrogyro_ros.core.control.forces import HeldForces, HeldSeries
from vibrogyro_ros.core.control.stream import ClosedLoopStream, StreamBlock

__all__ = [
    "CONTROL_MODES",
    "LOOP_STATES",
    "ClosedLoopRun",
    "ClosedLoopStream",
    "ControlConfig",
    "ControlMode",
    "Controller",
    "HeldForces",
    "HeldSeries",
    "StreamBlock",
    "run_closed_loop",
]
