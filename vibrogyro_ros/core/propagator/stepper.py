"""The stepper: :class:`Propagator` holds time, state and rate and advances them by blocks.

It validates its arguments, picks the solution path once by :func:`select_path` and the
class from :data:`PATHS` (as scipy's ``solve_ivp`` picks an ``OdeSolver`` from its
``METHODS``), prepares each block's inputs (the rate profile, the exact case angle, the
drive carrier and its error) and hands them to the path; :func:`simulate` is one block on
a given time grid.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from vibrogyro_ros.core.arrays import ComplexArray, FloatArray
from vibrogyro_ros.core.gaussian import NormalSource, check_source
from vibrogyro_ros.core.params import (
    Drive,
    ResonatorParams,
    ThermalNoise,
    check_int,
    check_state,
    check_time_grid,
    rotated_drive_state,
)
from vibrogyro_ros.core.propagator.base import BlockInputs, PathName, PathSolver
from vibrogyro_ros.core.propagator.complex_form import ComplexPath
from vibrogyro_ros.core.propagator.general import GeneralPath
from vibrogyro_ros.core.propagator.inertial import InertialPath
from vibrogyro_ros.core.propagator.turns import unit_carrier

#: The solution path of each name.
PATHS: dict[PathName, type[PathSolver]] = {
    "inertial": InertialPath,
    "complex": ComplexPath,
    "general": GeneralPath,
}


def select_path(params: ResonatorParams, drive: Drive | None) -> PathName:
    """The path for ``params`` and ``drive`` (``None`` for no drive or a zero one).

    ``inertial`` for the undamped isotropic resonator without drive or base extras,
    ``complex`` for the damped one, ``general`` for anything else.
    """
    p = params
    simple = p.is_isotropic_stiffness and p.is_isotropic_damping and not p.has_base_extras
    if simple and drive is None:
        return "inertial" if p.c_xx == 0.0 else "complex"
    return "general"


@dataclass(frozen=True)
class Block:
    """Samples produced by one :meth:`Propagator.step` (or by :func:`simulate`).

    Attributes
    ----------
    t
        Sample times (s), shape ``(N,)``.
    state
        Case-frame state ``x, y, ẋ, ẏ`` per sample, shape ``(N, 4)``.
    omega_z
        True Ωz at the samples (rad/s), shape ``(N,)``.
    phi
        True case rotation angle φ = ∫Ωz dt (rad), shape ``(N,)``.
    force
        External (drive) force per unit mass at the samples, shape ``(N, 2)``.
    """

    t: FloatArray
    state: FloatArray
    omega_z: FloatArray
    phi: FloatArray
    force: FloatArray

    def __len__(self) -> int:
        return int(self.t.shape[0])


def _cumulative_angle(phi0: float, w: FloatArray, dt: float) -> FloatArray:
    """φ at the block's samples: exact integral of the piecewise-linear Ωz (trapezoid)."""
    return phi0 + np.cumsum(0.5 * dt * (w[:-1] + w[1:]))


class Propagator:
    """Stepper for eq. (1): explicit time, state and rate; :meth:`step` advances a block.

    Parameters
    ----------
    params
        Suspension, damping and base motion.
    dt
        Sample step (s); at least 8 samples per period of the fastest mode.
    state0
        Initial case-frame state ``(x, y, ẋ, ẏ)``.
    t0
        Initial time (s).
    omega_z0
        Ωz at ``t0`` (rad/s): the first sample of the piecewise-linear profile.
    phi0
        Case rotation angle at ``t0`` (rad).
    drive
        Sinusoidal external force per unit mass, or ``None``.
    thermal
        Thermomechanical force noise (fluctuation–dissipation), or ``None``. It needs
        damping (undamped resonators are noise-free) and an ``rng``.
    rng
        Source of the thermal draws: a Generator, or a
        :class:`~vibrogyro_ros.core.gaussian.NormalStream` (one stream shared by the
        propagators of a run); required with ``thermal`` (no hidden seeds).
    rtol
        Target local relative error of the Magnus steps (``complex``/``general`` paths
        with varying Ωz); the ``inertial`` path and constant-Ωz blocks are exact.
    """

    def __init__(
        self,
        params: ResonatorParams,
        *,
        dt: float,
        state0: ArrayLike = (0.0, 0.0, 0.0, 0.0),
        t0: float = 0.0,
        omega_z0: float = 0.0,
        phi0: float = 0.0,
        drive: Drive | None = None,
        thermal: ThermalNoise | None = None,
        rng: NormalSource | None = None,
        rtol: float = 1e-13,
    ) -> None:
        self.params = params
        self.dt = params.check_sample_step(dt)
        self.drive = None if drive is None or drive.is_zero else drive
        self.rtol = float(rtol)
        if not (self.rtol > 0.0 and math.isfinite(self.rtol)):
            raise ValueError(f"rtol: must be a positive finite number, got {rtol!r}")
        self.t0 = float(t0)
        if not math.isfinite(self.t0):
            raise ValueError(f"t0: must be finite, got {t0!r}")
        self.state = check_state(state0)
        self.omega_z = float(params.check_rate(omega_z0, name="omega_z0"))
        self.phi = float(phi0)
        if not math.isfinite(self.phi):
            raise ValueError(f"phi0: must be finite, got {phi0!r}")
        self.thermal = thermal
        if thermal is not None and rng is None:
            raise ValueError("rng: a numpy.random.Generator is required with thermal noise")
        self.rng = None if rng is None else check_source(rng)
        self.n_samples = 0
        self.path: PathName = select_path(params, self.drive)
        self.solver: PathSolver = PATHS[self.path](
            params, dt=self.dt, drive=self.drive, thermal=thermal, rng=self.rng, rtol=self.rtol
        )

    @property
    def t(self) -> float:
        """Current time (s): ``t0 + n·dt`` (no accumulated round-off)."""
        return self.t0 + self.n_samples * self.dt

    def step(
        self,
        omega_z: ArrayLike,
        *,
        drive_error: ArrayLike | None = None,
        drive_error_hold: int = 1,
        drive_error_offset: int = 0,
    ) -> Block:
        """Advance by ``len(omega_z)`` samples; ``omega_z[k]`` is Ωz at ``t + (k+1)·dt``.

        ``drive_error`` (complex, one per sample) perturbs the drive over the step into
        each sample: ``F/m = f (1 + α) sin(ω t + p + β)`` is ``Im[f (1 + g) e^{i(ωt + p)}]``
        with ``g = (1 + α) e^{iβ} − 1``, held over the step and integrated exactly. It enters
        the linear system as an input, like the thermal noise, so a per-sample drive noise
        costs two products per sample, not a new propagator per value. With
        ``drive_error_hold`` = h, ``drive_error`` holds one value per h samples (⌈N/h⌉
        values, the last one possibly over fewer), each held over its samples: the same as
        repeating each value h times, without the per-sample array. ``drive_error_offset``
        = o (0 ≤ o < h) says the first hold began o samples before this step, so its value
        covers only the first h − o samples (⌈(N + o)/h⌉ values): a caller stepping in
        blocks that do not start on a hold passes the held values all the same.
        """
        w_new = self.params.check_rate(np.asarray(omega_z, dtype=np.float64).reshape(-1))
        n = int(w_new.shape[0])
        hold = check_int("drive_error_hold", drive_error_hold, 1)
        offset = check_int("drive_error_offset", drive_error_offset, 0)
        if offset >= hold:
            raise ValueError(
                f"drive_error_offset: must be < drive_error_hold ({hold}), got {offset!r}"
            )
        gain = self._check_drive_error(drive_error, -(-(n + offset) // hold))
        k = np.arange(self.n_samples + 1, self.n_samples + n + 1, dtype=np.float64)
        t = self.t0 + k * self.dt
        w = np.concatenate(([self.omega_z], w_new))
        phi = _cumulative_angle(self.phi, w, self.dt)
        nominal = drive_state = None
        if self.drive is not None:
            # e^{iωt} at the samples as (N, 2) reals, then rotated by 1 + g: the force and
            # the propagation share it.
            nominal = unit_carrier(
                self.drive.omega, t0=self.t0, dt=self.dt, k0=self.n_samples + 1, n=n
            )
            drive_state = (
                nominal
                if gain is None
                else rotated_drive_state(nominal, gain, hold=hold, offset=offset)
            )
        if n == 0:
            state = np.empty((0, 4))
        else:
            block = BlockInputs(
                self.state, self.t, self.omega_z, self.phi, w, phi,
                gain, hold, offset, nominal, drive_state,
            )  # fmt: skip
            state = self.solver.advance(block)
        if self.drive is not None and drive_state is not None:
            force = self.drive.force_at_state(drive_state)
        else:
            force = np.zeros((n, 2))
        if n:
            self.state = state[-1].copy()
            self.omega_z = float(w_new[-1])
            self.phi = float(phi[-1])
            self.n_samples += n
        return Block(t=t, state=state, omega_z=w_new, phi=phi, force=force)

    def _check_drive_error(self, drive_error: ArrayLike | None, n: int) -> ComplexArray | None:
        if drive_error is None:
            return None
        g = np.asarray(drive_error, dtype=np.complex128).reshape(-1)
        if g.shape[0] != n:
            raise ValueError(f"drive_error: needs one value per hold ({n}), got {g.shape[0]}")
        if self.drive is None:
            raise ValueError("drive_error: the propagator has no drive to perturb")
        # One sum over the real view: NaN and inf propagate (and absurd 1e308s overflow).
        if not math.isfinite(float(np.sum(g.view(np.float64)))):
            raise ValueError("drive_error: values must be finite (NaN or inf found)")
        return g


def simulate(
    params: ResonatorParams,
    *,
    t: ArrayLike,
    omega_z: ArrayLike,
    state0: ArrayLike,
    drive: Drive | None = None,
    phi0: float = 0.0,
) -> Block:
    """Simulate on a uniform time grid ``t`` with Ωz sampled on the same grid.

    The returned block includes the initial sample at ``t[0]``.
    """
    tt = check_time_grid(t)
    w = params.check_rate(np.asarray(omega_z, dtype=np.float64).reshape(-1))
    if w.shape != tt.shape:
        raise ValueError(f"omega_z: needs one sample per time ({tt.size}), got {w.size}")
    if tt.size > 1:
        steps = np.diff(tt)
        dt = float(tt[-1] - tt[0]) / (tt.size - 1)
        if float(np.max(np.abs(steps - dt))) > 1e-9 * dt:
            raise ValueError("t: time grid must be uniform (use Propagator for other grids)")
    else:
        dt = params.check_sample_step(2.0 * math.pi / params.omega_max / 16.0)
    prop = Propagator(
        params, dt=dt, state0=state0, t0=float(tt[0]), omega_z0=float(w[0]), phi0=phi0, drive=drive
    )
    blk = prop.step(w[1:])
    s0 = check_state(state0)
    f0 = drive.force(tt[:1]) if drive is not None else np.zeros((1, 2))
    return Block(
        t=np.concatenate((tt[:1], blk.t)),
        state=np.vstack((s0[None, :], blk.state)),
        omega_z=w,
        phi=np.concatenate(([phi0], blk.phi)),
        force=np.vstack((f0, blk.force)),
    )
