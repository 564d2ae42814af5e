"""The controller: its configuration and the loops of each mode behind one interface.

:class:`ControlConfig` is the device's electronics (mode, set point, interval, limits);
:class:`Controller` holds the loops of its mode, gives the forces to hold over the next
interval and takes the interval's pick-offs (:data:`LOOP_STATES` is what it reports at each
update). The driver that propagates the resonator between updates is
:mod:`~vibrogyro_ros.core.control.stream` (and
:func:`~vibrogyro_ros.core.control.closed_loop.run_closed_loop` over it).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np

from vibrogyro_ros.core.arrays import ComplexArray, FloatArray
from vibrogyro_ros.core.control.demod import carrier, demodulate
from vibrogyro_ros.core.control.drive_loop import DriveLoop
from vibrogyro_ros.core.control.forces import HeldForces
from vibrogyro_ros.core.control.gains import default_bandwidth
from vibrogyro_ros.core.control.rebalance import RebalanceLoop
from vibrogyro_ros.core.control.whole_angle import WholeAngleLoop
from vibrogyro_ros.core.params import (
    check_field_types,
    check_finite,
    check_int,
    check_nonneg,
    check_positive,
)

ControlMode = Literal["drive", "ftr", "whole_angle"]
CONTROL_MODES: tuple[ControlMode, ...] = ("drive", "ftr", "whole_angle")

#: Loop states recorded at every update, in the order of :attr:`ClosedLoopRun.loop`'s keys.
LOOP_STATES = (
    "omega",  # PLL frequency over the interval (rad/s)
    "theta",  # carrier phase at the interval's start (rad)
    "amplitude",  # drive amplitude |Y| or pattern a measured over the interval (m)
    "phase",  # measured phase of the response against the carrier (rad)
    "gain",  # AGC / energy force (m/s²)
    "rebalance",  # FTR in-phase force (m/s²)
    "quadrature",  # FTR quadrature force or whole-angle quadrature force (m/s²)
    "minor",  # whole angle: minor amplitude q (m); FTR: |X|/|Y|
    "energy",  # a² + q² (m²)
    "angle",  # whole angle: pattern angle θ (rad)
    "rate",  # rate estimate (rad/s)
    "k_xy",  # FTR: quadrature stiffness estimate (rad²/s²)
    "saturated",  # 1 when a loop was clamped at this update
)


@dataclass(frozen=True, kw_only=True)
class ControlConfig:
    """The device's electronics: mode, set point, loop timing and limits.

    Parameters
    ----------
    mode
        ``drive`` (PLL + AGC on y, x free), ``ftr`` (drive loop + rebalance of x) or
        ``whole_angle`` (PLL, energy and quadrature control of a free pattern).
    amplitude
        Set point of the drive amplitude or of the pattern's √E (m).
    omega_center
        PLL centre frequency (rad/s), normally the nominal ωn.
    eps
        The model's damping ε (1/s) the gains are designed for.
    samples_per_update
        Samples per control interval (32 at 32 samples a period: one update per period).
    bandwidth
        Loop bandwidth ω_L (rad/s); 0 for 2 % of the update rate.
    max_force
        Largest force amplitude per axis per unit mass (m/s²); 0 for the larger of 20 ε ω A
        (the drive from rest) and 2.5 ω A ``rate_range`` (the rebalance of that rate).
    rate_range
        Largest rate the FTR loop must rebalance (rad/s); 0 for 10 √(ε ω): ten times the
        open-loop forced mode's linear range.
    theta0
        Whole angle: the pattern angle the loop starts from (rad).
    """

    mode: ControlMode
    amplitude: float
    omega_center: float
    eps: float
    samples_per_update: int = 32
    bandwidth: float = 0.0
    max_force: float = 0.0
    rate_range: float = 0.0
    theta0: float = 0.0

    def __post_init__(self) -> None:
        if self.mode not in CONTROL_MODES:
            raise ValueError(f"mode: must be one of {', '.join(CONTROL_MODES)}, got {self.mode!r}")
        check_field_types(self)
        check_positive("amplitude", self.amplitude)
        check_positive("omega_center", self.omega_center)
        for name in ("eps", "bandwidth", "max_force", "rate_range"):
            check_nonneg(name, getattr(self, name))
        check_finite("theta0", self.theta0)
        check_int("samples_per_update", self.samples_per_update, 1)

    def interval(self, dt: float) -> float:
        """The control interval (s) at sample step ``dt``."""
        return self.samples_per_update * dt

    def loop_bandwidth(self, dt: float) -> float:
        """ω_L (rad/s): the given one, or the default for the interval."""
        return self.bandwidth or default_bandwidth(self.interval(dt))

    def max_rate(self) -> float:
        """The rate range (rad/s): the given one, or 10 √(ε ω)."""
        return self.rate_range or 10.0 * math.sqrt(self.eps * self.omega_center)

    def force_limit(self) -> float:
        """The force limit per axis (m/s²): the given one, or what the default covers."""
        if self.max_force:
            return self.max_force
        eps = self.eps or self.omega_center / 1e4
        drive = 20.0 * eps * self.omega_center * self.amplitude
        return max(drive, 2.5 * self.max_rate() * self.omega_center * self.amplitude)


class Controller:
    """The loops of one mode behind one interface: forces out, amplitudes in."""

    def __init__(self, config: ControlConfig, *, dt: float) -> None:
        self.config = config
        self.interval = config.interval(dt)
        self.dt = dt
        bw = config.loop_bandwidth(dt)
        fmax = config.force_limit()
        c = config
        self.drive: DriveLoop | None = None
        self.rebalance: RebalanceLoop | None = None
        self.whole: WholeAngleLoop | None = None
        if c.mode == "whole_angle":
            self.whole = WholeAngleLoop(
                amplitude=c.amplitude, omega_center=c.omega_center, eps=c.eps,
                bandwidth=bw, max_force=fmax, theta0=c.theta0,
            )  # fmt: skip
        else:
            self.drive = DriveLoop(
                amplitude=c.amplitude, omega_center=c.omega_center, eps=c.eps,
                bandwidth=bw, max_force=fmax,
            )  # fmt: skip
            if c.mode == "ftr":
                self.rebalance = RebalanceLoop(
                    eps=c.eps, omega=c.omega_center, bandwidth=bw, max_force=fmax
                )
        self.held = self.forces()

    def _drive(self) -> DriveLoop:
        assert self.drive is not None
        return self.drive

    def forces(self) -> HeldForces:
        """The forces to hold over the next interval."""
        if self.whole is not None:
            ux, uy = self.whole.force()
            return HeldForces(omega=self.whole.pll.omega, theta0=self.whole.pll.theta, ux=ux, uy=uy)
        d = self._drive()
        rb = self.rebalance
        if rb is None:
            return HeldForces(omega=d.pll.omega, theta0=d.pll.theta, ux=0j, uy=d.force())
        ux = rb.force(d.applied_phase)
        uy = d.force() + rb.decoupling(d.pll.omega)
        return HeldForces(omega=d.pll.omega, theta0=d.pll.theta, ux=ux, uy=uy)

    def update(self, measured: FloatArray, carrier_exp: ComplexArray | None = None) -> list[float]:
        """Demodulate the interval's pick-offs, update the loops; the loop states.

        ``carrier_exp`` is ``e^{iθ}`` of the held forces at the samples, if known.
        """
        held = self.held
        theta = (
            carrier(held.theta0, held.omega, self.dt, measured.shape[0])
            if carrier_exp is None
            else np.empty(0)
        )
        rate = self.whole.rate if self.whole is not None else 0.0
        zx, zy = demodulate(measured, theta, held.omega, omega_z=rate, carrier_exp=carrier_exp)
        return self.update_amplitudes(zx, zy)

    def update_amplitudes(self, zx: complex, zy: complex) -> list[float]:
        """Update the loops from the interval's demodulated amplitudes; the loop states.

        ``zx, zy`` as :func:`~vibrogyro_ros.core.control.demod.demodulate` gives them for
        the held forces' carrier (in whole-angle mode with the velocities taken at the
        rate estimate before this update).
        """
        held = self.held
        if self.whole is not None:
            w = self.whole
            w.update(
                zx, zy, self.interval, lead=self.interval - 0.5 * self.dt,
                mid=0.5 * self.interval,
            )  # fmt: skip
            row = [
                held.omega, held.theta0, w.a, w.phase, w.energy.output, 0.0, w.quad.output,
                w.q, w.a * w.a + w.q * w.q, w.theta, w.rate, 0.0, float(w.saturated),
            ]  # fmt: skip
        else:
            d = self._drive()
            drive_phase = d.applied_phase
            d.update(zy, self.interval)
            rb = self.rebalance
            if rb is not None:
                rb.update(
                    zx, zy, held.ux, omega=held.omega, drive_phase=drive_phase,
                    interval=self.interval,
                )  # fmt: skip
            sat = d.saturated or (rb is not None and rb.saturated)
            row = [
                held.omega, held.theta0, d.amplitude, d.phase, d.agc.output,
                0.0 if rb is None else rb.in_phase.output,
                0.0 if rb is None else rb.quadrature.output,
                0.0 if rb is None else rb.residual, d.amplitude**2, 0.0,
                0.0 if rb is None else rb.rate, 0.0 if rb is None else rb.k_xy, float(sat),
            ]  # fmt: skip
        self.held = self.forces()
        return row
