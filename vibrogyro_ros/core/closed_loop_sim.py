"""The simulated device in closed loop: the controller inside the simulator, block by block.

In modes ``ftr`` and ``whole_angle`` sim_node's :class:`~vibrogyro_ros.core.sim_stream.SimCore`
advances a :class:`~vibrogyro_ros.core.control.ClosedLoopStream` instead of an open-loop
propagator: the controller reads the pick-offs, holds its forces as sinusoids over each
control interval, and reports its loop states at every update. The forces it applied are
the ``fx, fy`` columns of ``mass_state_batch``; its loop states are the ``loop_state`` topic,
one row per update, laid out as :data:`LOOP_FIELDS`:

``t`` (s)
    the update time: the last sample of the control interval the row measured;
then :data:`~vibrogyro_ros.core.control.LOOP_STATES` in their order (PLL frequency
``omega`` and phase ``theta``, ``amplitude``, ``phase``, AGC/energy force ``gain``,
``rebalance`` and ``quadrature`` forces, ``minor``, ``energy``, ``angle``, ``rate``,
``k_xy``, ``saturated``; units and meanings there).

On the wire the rows are a ``std_msgs/Float64MultiArray`` with ``dim[0] =
(LOOP_ROWS_LABEL, N, N·M)``, ``dim[1] = (LOOP_LABEL, M, M)`` (``M = len(LOOP_FIELDS)``),
no data offset, data row-major: :func:`check_loop_rows` validates what a reader decoded.

The run stays a pure function of the parameters (and of the profile knots): the controller
has no clock or randomness of its own, and the thermal noise is drawn in sample order from
the run's thermal stream, so the rows do not depend on the batch size.

**Pick-offs.** With pick-off noise or an ADC (:attr:`SimConfig.measures`) the controller
reads what the instrument measures, as the open-loop modes publish it: the true state plus
white pick-off noise (:func:`~vibrogyro_ros.core.noise.add_pickoff_noise`, drawn in
sample order from the run's pick-off stream), then the ADC
(:func:`~vibrogyro_ros.core.noise.quantize`).
:class:`~vibrogyro_ros.core.pickoff_readout.NoisyPickoffs` is that readout, the same
numbers bit for bit as :func:`~vibrogyro_ros.core.noise.measure` of the true states
(tested). The block's ``state`` is the very array the controller demodulated
(:mod:`~vibrogyro_ros.core.control.measured`); ``true_state`` the resonator's motion.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from vibrogyro_ros.core.arrays import FloatArray
from vibrogyro_ros.core.control import LOOP_STATES, ClosedLoopStream, ControlConfig
from vibrogyro_ros.core.control.measured import Pickoffs
from vibrogyro_ros.core.gaussian import NormalSource
from vibrogyro_ros.core.params import ResonatorParams, ThermalNoise

#: Columns of a ``loop_state`` row: the update time, then the controller's loop states.
LOOP_FIELDS: tuple[str, ...] = ("t", *LOOP_STATES)
#: Label of the second dimension of a ``loop_state`` message.
LOOP_LABEL = ",".join(LOOP_FIELDS)
#: Label of its first dimension.
LOOP_ROWS_LABEL = "updates"
#: Column index of each field of :data:`LOOP_FIELDS`.
COLUMN = {name: i for i, name in enumerate(LOOP_FIELDS)}


def check_loop_rows(labels: Sequence[str], data: Sequence[float] | FloatArray) -> FloatArray:
    """The rows of a decoded ``loop_state`` message (ValueError naming what is wrong).

    ``labels`` are the labels of the layout's dimensions, ``data`` its flat data.
    """
    if tuple(labels) != (LOOP_ROWS_LABEL, LOOP_LABEL):
        raise ValueError(
            f"layout: expected dimensions ({LOOP_ROWS_LABEL!r}, {LOOP_LABEL!r}), "
            f"got {tuple(labels)}"
        )
    flat = np.asarray(data, dtype=np.float64).reshape(-1)
    m = len(LOOP_FIELDS)
    if flat.size % m:
        raise ValueError(f"data: {flat.size} values are not rows of {m}")
    rows = flat.reshape(-1, m)
    if not np.all(np.isfinite(rows)):
        raise ValueError("data: loop states contain NaN or inf")
    return rows


@dataclass(frozen=True)
class ClosedLoopBlock:
    """Samples of one block (as :class:`~vibrogyro_ros.core.sim_stream.SimBlock`'s) and rows.

    ``state`` is what the controller read (the readings, with ``pickoffs``; else the true
    state), ``true_state`` the true state when that differs.
    """

    state: FloatArray
    force: FloatArray
    phi: FloatArray
    loop: FloatArray  # (K, len(LOOP_FIELDS)) rows of the updates completed in the block
    true_state: FloatArray | None = None


class ClosedLoopSim:
    """The controller and the resonator from sample 0 on: the closed-loop half of SimCore.

    ``start`` takes the first block (sample 0 is ``state0`` itself, the block's other
    samples are steps), :meth:`step` the following ones; ``omega_z`` is Ωz at each sample.
    ``pickoffs`` (a :class:`~vibrogyro_ros.core.pickoff_readout.NoisyPickoffs`) is what the
    controller reads through.
    """

    def __init__(
        self,
        config: ControlConfig,
        *,
        dt: float,
        state0: Sequence[float],
        omega_z0: float,
        thermal: ThermalNoise | None,
        rng: NormalSource | None,
        pickoffs: Pickoffs | None = None,
    ) -> None:
        self.stream = ClosedLoopStream(
            config, dt=dt, state0=state0, omega_z0=omega_z0, thermal=thermal, rng=rng,
            pickoffs=pickoffs,
        )  # fmt: skip
        self.pickoffs = pickoffs
        self.dt = dt
        self.state0 = np.asarray(state0, dtype=np.float64)
        self._first_held = self.stream.controller.held  # the forces at sample 0

    def start(self, params: ResonatorParams, omega_z: FloatArray) -> ClosedLoopBlock:
        """The first block: ``state0`` at sample 0, then ``len(omega_z) − 1`` steps."""
        s0 = self.state0[None, :]
        pick = self.pickoffs
        # sample 0's reading draws before the steps' (sample order)
        read0 = None if pick is None else pick.read(s0, pick.errors(1))
        rest = self.step(params, omega_z[1:])
        # sample 0: the initial state, under the first interval's forces at t = 0
        f0 = self._first_force()
        true = None
        if read0 is not None and rest.true_state is not None:
            true = np.vstack((s0, rest.true_state))
        return ClosedLoopBlock(
            state=np.vstack((s0 if read0 is None else read0, rest.state)),
            force=np.vstack((f0, rest.force)),
            phi=np.concatenate(([0.0], rest.phi)),
            loop=rest.loop,
            true_state=true,
        )

    def _first_force(self) -> FloatArray:
        return self._first_held.at(np.zeros(1))

    def step(self, params: ResonatorParams, omega_z: FloatArray) -> ClosedLoopBlock:
        """The next ``len(omega_z)`` samples (steps from the last one)."""
        blk = self.stream.step(params, omega_z)
        loop = np.column_stack((blk.t_update, blk.rows)) if blk.rows.shape[0] else _no_rows()
        if blk.measured is None:
            return ClosedLoopBlock(state=blk.state, force=blk.force, phi=blk.phi, loop=loop)
        return ClosedLoopBlock(
            state=blk.measured, force=blk.force, phi=blk.phi, loop=loop, true_state=blk.state
        )


def _no_rows() -> FloatArray:
    return np.empty((0, len(LOOP_FIELDS)))
