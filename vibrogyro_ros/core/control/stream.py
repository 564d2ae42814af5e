"""The closed loop as a stream: rate samples in, samples and loop states out, any block size.

What a simulator node needs: :meth:`ClosedLoopStream.step` advances by the samples of one
block, whatever their number. Control intervals run across block boundaries: the part of
an interval in a block is propagated with the interval's held forces continued (their
carrier advanced by the samples already done), and the loops update when the interval's
last sample is in. So a run is the same, to rounding, however it is cut into blocks
(tested), and :func:`~vibrogyro_ros.core.control.closed_loop.run_closed_loop` is this stream
stepped one interval at a time (or many, at constant parameters and rate). Whole intervals
of a block at a constant rate with no ``measure`` take the batched path of
:mod:`~vibrogyro_ros.core.control.batch` (the same run to rounding, several times faster).
With ``pickoffs`` the controller reads measured samples, which the block also returns
(:mod:`~vibrogyro_ros.core.control.measured`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike

from vibrogyro_ros.core.arrays import ComplexArray, FloatArray
from vibrogyro_ros.core.control.batch import IntervalBatch
from vibrogyro_ros.core.control.controller import LOOP_STATES, ControlConfig, Controller
from vibrogyro_ros.core.control.forces import HeldForces, HeldSeries
from vibrogyro_ros.core.control.harmonic import HarmonicStepper
from vibrogyro_ros.core.control.measured import MeasuredController, Pickoffs
from vibrogyro_ros.core.gaussian import NormalSource, check_source
from vibrogyro_ros.core.params import ResonatorParams, ThermalNoise, check_state
from vibrogyro_ros.core.propagator import Propagator

Method = Literal["harmonic", "general"]


@dataclass(frozen=True)
class StreamBlock:
    """What one :meth:`ClosedLoopStream.step` produced.

    ``state`` ``(N, 4)``, ``force`` ``(N, 2)`` and ``phi`` ``(N,)`` at the block's samples;
    ``rows`` the loop states (:data:`LOOP_STATES` columns) of the intervals completed in the
    block, ``t_update`` their end times; ``held`` the forces of the intervals begun in it.
    ``measured`` (with ``pickoffs``) the readings of the block's samples: what the
    controller read.
    """

    state: FloatArray
    force: FloatArray
    phi: FloatArray
    rows: FloatArray
    t_update: FloatArray
    held: HeldSeries
    measured: FloatArray | None = None


class ClosedLoopStream:
    """The controller and the resonator, advanced block by block (see the module).

    Parameters as :func:`~vibrogyro_ros.core.control.run_closed_loop`'s; ``omega_z0`` is Ωz
    at the start (the first sample of the piecewise-linear profile). ``pickoffs``: the
    readout the controller reads through (not with ``measure``).
    """

    def __init__(
        self,
        config: ControlConfig,
        *,
        dt: float,
        state0: ArrayLike = (0.0, 0.0, 0.0, 0.0),
        omega_z0: float = 0.0,
        method: Method = "harmonic",
        thermal: ThermalNoise | None = None,
        rng: NormalSource | None = None,
        measure: Callable[[FloatArray], FloatArray] | None = None,
        pickoffs: Pickoffs | None = None,
    ) -> None:
        if measure is not None and pickoffs is not None:
            raise ValueError("pickoffs: not with measure (one readout of the states)")
        if method not in ("harmonic", "general"):
            raise ValueError(f"method: must be harmonic or general, got {method!r}")
        if thermal is not None and rng is None:
            raise ValueError("rng: a numpy.random.Generator is required with thermal noise")
        self.dt = dt
        self.thermal = thermal
        self.source = None if rng is None else check_source(rng)
        self.harmonic = (
            HarmonicStepper(dt, thermal=thermal, rng=self.source) if method == "harmonic" else None
        )
        self.measure = measure
        self.pickoffs = pickoffs
        self.controller = (
            Controller(config, dt=dt) if pickoffs is None else MeasuredController(config, dt=dt)
        )
        self.per_update = config.samples_per_update
        self.state = check_state(state0)
        self.omega_z = float(omega_z0)
        self.phi = 0.0
        self.n_samples = 0
        self._done = 0  # samples of the current interval already propagated
        self._states: list[FloatArray] = []
        self._rots: list[ComplexArray | None] = []
        self._batch: IntervalBatch | None = None

    def _piece(
        self, p: ResonatorParams, w: FloatArray, held: HeldForces
    ) -> tuple[FloatArray, FloatArray, FloatArray, ComplexArray | None]:
        """Propagate ``len(w)`` samples under ``held``: states, forces, φ, carrier or None."""
        n = int(w.shape[0])
        w0 = self.omega_z
        if self.harmonic is not None and bool((w == w0).all()):
            fast = self.harmonic.step(p, omega_z=w0, state0=self.state, held=held, n=n)
            if fast is not None:
                st, fo, rot = fast
                phi: FloatArray = self.phi + w0 * self.dt * np.arange(1, n + 1, dtype=np.float64)
                return st, fo, phi, rot
        prop = Propagator(
            p, dt=self.dt, state0=self.state, omega_z0=w0, phi0=self.phi, drive=held.drive(),
            thermal=self.thermal, rng=self.source,
        )  # fmt: skip
        blk = prop.step(w)
        return blk.state, blk.force, blk.phi, None

    def _batchable(self, p: ResonatorParams, w: FloatArray) -> bool:
        """Whether whole intervals over rates ``w`` can take the batched path."""
        return (
            self.harmonic is not None
            and self.measure is None
            and (self.pickoffs is None or self.pickoffs.additive)
            and not p.has_base_extras
            and bool((w == self.omega_z).all())
        )

    def _batched(
        self,
        p: ResonatorParams,
        count: int,
        i: int,
        states: FloatArray,
        forces: FloatArray,
        phis: FloatArray,
        rows: list[FloatArray],
        t_update: list[FloatArray],
        begun: list[HeldSeries],
        errors: FloatArray | None = None,
    ) -> int:
        """Up to ``count`` whole intervals from sample ``i`` of the block; how many were done."""
        assert self.harmonic is not None
        n, wz = self.per_update, self.omega_z
        batch = self._batch
        if batch is None or batch.n != n or batch.wz != wz or batch.p != p:
            batch = self._batch = IntervalBatch(self.harmonic, p, wz, n)
        ctl = self.controller
        if errors is not None and isinstance(ctl, MeasuredController):
            ctl.correct(errors[i:])  # the loop reads true + errors: demod is linear
        corrected = None
        try:
            new_rows, held = batch.run(ctl, self.state, count, states[i:], forces[i:])
        finally:
            if isinstance(ctl, MeasuredController):
                corrected = ctl.stop()
        k = len(new_rows)
        if errors is not None and corrected != k:
            # (a batched loop that does not update through the controller would close the
            # loop on the true states: wrong, not slow)
            raise RuntimeError(
                f"pickoffs: the batched path corrected {corrected} of {k} updates for the "
                "pick-off errors"
            )
        if k == 0:
            return 0
        m = k * n
        phis[i : i + m] = self.phi + wz * self.dt * np.arange(1, m + 1, dtype=np.float64)
        self.state, self.phi = states[i + m - 1].copy(), float(phis[i + m - 1])
        rows.append(new_rows)
        base = self.n_samples + i
        t_update.append((base + n * np.arange(1, k + 1, dtype=np.float64)) * self.dt)
        begun.append(held)
        return k

    def step(self, params: ResonatorParams, omega_z: ArrayLike) -> StreamBlock:
        """Advance by ``len(omega_z)`` samples (Ωz at each) with the resonator ``params``."""
        w_all = np.asarray(omega_z, dtype=np.float64).reshape(-1)
        total = int(w_all.shape[0])
        n_int = self.per_update
        states, forces, phis = np.empty((total, 4)), np.empty((total, 2)), np.empty(total)
        rows: list[FloatArray] = []  # (k, len(LOOP_STATES)) tables, in time order
        t_update: list[FloatArray] = []
        begun: list[HeldSeries] = []
        pick = self.pickoffs
        # the block's pick-off errors first, in sample order (whatever path each sample takes)
        errors = None if pick is None else pick.errors(total)
        measured = None if pick is None else np.empty((total, 4))
        i = 0
        while i < total:
            whole = (total - i) // n_int if self._done == 0 else 0
            if whole and self._batchable(params, w_all[i : i + whole * n_int]):
                k = self._batched(
                    params, whole, i, states, forces, phis, rows, t_update, begun, errors
                )
                if measured is not None and errors is not None and pick is not None and k:
                    m = k * n_int
                    measured[i : i + m] = pick.read(states[i : i + m], errors[i : i + m])
                i += k * n_int
                if k == whole:
                    continue
            m = min(n_int - self._done, total - i)
            held = self.controller.held
            if self._done == 0:
                begun.append(HeldSeries.of([held]))
            # the interval's forces continued past the samples already done
            piece = HeldForces(
                omega=held.omega, theta0=held.theta0 + held.omega * self._done * self.dt,
                ux=held.ux, uy=held.uy,
            )  # fmt: skip
            w = w_all[i : i + m]
            st, fo, ph, rot = self._piece(params, w, piece)
            states[i : i + m], forces[i : i + m], phis[i : i + m] = st, fo, ph
            self.state, self.omega_z, self.phi = st[-1], float(w[-1]), float(ph[-1])
            if measured is not None and errors is not None and pick is not None:
                st = measured[i : i + m] = pick.read(st, errors[i : i + m])
            self._states.append(st)
            self._rots.append(rot)
            self._done += m
            i += m
            if self._done == n_int:
                meas = self._states[0] if len(self._states) == 1 else np.vstack(self._states)
                rots = self._rots
                carrier: ComplexArray | None = None
                if all(r is not None for r in rots):
                    carrier = rots[0] if len(rots) == 1 else np.concatenate(rots)  # type: ignore[arg-type]
                read = meas if self.measure is None else self.measure(meas)
                rows.append(np.array([self.controller.update(read, carrier)]))
                t_update.append(np.array([(self.n_samples + i) * self.dt]))
                self._done, self._states, self._rots = 0, [], []
        self.n_samples += total
        return StreamBlock(
            state=states, force=forces, phi=phis,
            rows=np.concatenate(rows) if rows else np.empty((0, len(LOOP_STATES))),
            t_update=np.concatenate(t_update) if t_update else np.empty(0),
            held=HeldSeries.concat(begun), measured=measured,
        )  # fmt: skip
