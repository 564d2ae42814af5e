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

A run is a pure function of its inputs: the controller has no clock or randomness of its
own (``measure`` carries any noise, from a Generator of the caller's).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike

from vibrogyro_ros.core.arrays import ComplexArray, FloatArray
from vibrogyro_ros.core.control.demod import carrier, demodulate
from vibrogyro_ros.core.control.drive_loop import DriveLoop
from vibrogyro_ros.core.control.forces import HeldForces
from vibrogyro_ros.core.control.gains import default_bandwidth
from vibrogyro_ros.core.control.harmonic import HarmonicStepper
from vibrogyro_ros.core.control.rebalance import RebalanceLoop
from vibrogyro_ros.core.control.whole_angle import WholeAngleLoop
from vibrogyro_ros.core.gaussian import NormalSource, check_source
from vibrogyro_ros.core.params import (
    ResonatorParams,
    ThermalNoise,
    check_field_types,
    check_finite,
    check_int,
    check_nonneg,
    check_positive,
    check_state,
)
from vibrogyro_ros.core.propagator import Propagator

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
        if self.whole is not None:
            w = self.whole
            w.update(zx, zy, self.interval, lead=self.interval - 0.5 * self.dt)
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
    held: list[HeldForces] = field(repr=False)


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
    if method not in ("harmonic", "general"):
        raise ValueError(f"method: must be harmonic or general, got {method!r}")
    if thermal is not None and rng is None:
        raise ValueError("rng: a numpy.random.Generator is required with thermal noise")
    source = None if rng is None else check_source(rng)
    harmonic = HarmonicStepper(dt, thermal=thermal, rng=source) if method == "harmonic" else None
    ctrl = Controller(config, dt=dt)
    n = config.samples_per_update
    rows: list[list[float]] = []
    held: list[HeldForces] = []
    state = check_state(state0)
    rate_of = omega_z
    w_prev = float(rate_of(np.zeros(1))[0]) if callable(rate_of) else float(rate_of)
    phi = 0.0
    total = n * n_upd if keep_samples else n
    states = np.empty((total, 4))
    forces = np.empty((total, 2))
    rates = np.empty(total)
    phis = np.empty(total)
    tau = dt * np.arange(1, n + 1, dtype=np.float64)
    constant = not callable(rate_of)
    for k in range(n_upd):
        t0 = k * n * dt
        p = params(t0) if callable(params) else params
        h = ctrl.held
        held.append(h)
        w = rate_of(t0 + tau) if callable(rate_of) else np.full(n, float(rate_of))
        fast = None
        if harmonic is not None and (constant or bool((w == w_prev).all())):
            fast = harmonic.step(p, omega_z=w_prev, state0=state, held=h, n=n)
        rot: ComplexArray | None = None
        if fast is not None:
            block_state, block_force, rot = fast
            block_phi = phi + w_prev * tau
        else:
            prop = Propagator(
                p, dt=dt, state0=state, omega_z0=w_prev, phi0=phi, drive=h.drive(),
                thermal=thermal, rng=source,
            )  # fmt: skip
            blk = prop.step(w)
            block_state, block_force, block_phi = blk.state, blk.force, blk.phi
        state = block_state[-1]
        w_prev = float(w[-1])
        phi = float(block_phi[-1])
        rows.append(ctrl.update(block_state if measure is None else measure(block_state), rot))
        j = k * n if keep_samples else 0
        states[j : j + n] = block_state
        forces[j : j + n] = block_force
        rates[j : j + n] = w
        phis[j : j + n] = block_phi
    t = dt * np.arange(1, total + 1, dtype=np.float64)
    if not keep_samples:
        t = t + (n_upd - 1) * n * dt
    table = np.asarray(rows, dtype=np.float64)
    loop = {name: table[:, i] for i, name in enumerate(LOOP_STATES)}
    return ClosedLoopRun(
        t=t, state=states, force=forces, omega_z=rates, phi=phis,
        t_update=n * dt * np.arange(1, n_upd + 1, dtype=np.float64), loop=loop, held=held,
    )  # fmt: skip
