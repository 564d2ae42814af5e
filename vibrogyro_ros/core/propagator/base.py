"""Base class of the solution paths, and what the stepper hands them for a block."""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass
from typing import ClassVar, Literal

from vibrogyro_ros.core.arrays import ComplexArray, FloatArray
from vibrogyro_ros.core.gaussian import NormalSource
from vibrogyro_ros.core.params import Drive, ResonatorParams, ThermalNoise

#: Names of the solution paths, as :attr:`Propagator.path` and the benchmarks report them.
PathName = Literal["inertial", "complex", "general"]


@dataclass(slots=True)
class BlockInputs:
    """What the stepper hands a path for one block of ``N ≥ 1`` samples (read-only).

    The start is the stepper's own state (the values it holds, not copies); the rest is
    prepared by :meth:`Propagator.step`. A plain slotted class, not a frozen one: it is
    made once per block, and a frozen dataclass costs microseconds a block to build.

    Attributes
    ----------
    state
        Case-frame state ``x, y, ẋ, ẏ`` at the start, shape ``(4,)``.
    t
        Time at the start (s), ``t0 + n·dt``.
    omega_z
        Ωz at the start (rad/s).
    phi0
        Case rotation angle φ at the start (rad).
    w
        Ωz at the start and at the N samples, shape ``(N + 1,)``: linear in between.
    phi
        φ at the N samples (the exact integral of ``w``), shape ``(N,)``.
    gain
        Drive error ``g`` (complex), one per hold, or ``None``.
    hold, offset
        Samples per value of ``gain``, and how many of the first hold lay before the block.
    nominal
        ``e^{iωt}`` of the drive at the samples as rows ``(cos, sin)``, shape ``(N, 2)``,
        or ``None`` without a drive.
    drive_state
        ``nominal`` turned by ``1 + g`` (``nominal`` itself without a drive error).
    """

    state: FloatArray
    t: float
    omega_z: float
    phi0: float
    w: FloatArray
    phi: FloatArray
    gain: ComplexArray | None
    hold: int
    offset: int
    nominal: FloatArray | None
    drive_state: FloatArray | None


class PathSolver(ABC):
    """One way of solving eq. (1) over a block, for the models it is chosen for.

    The :class:`~vibrogyro_ros.core.propagator.Propagator` validates its arguments, picks
    the path by :func:`~vibrogyro_ros.core.propagator.stepper.select_path` and the class
    from :data:`~vibrogyro_ros.core.propagator.stepper.PATHS`, holds the time, state and
    rate, and calls :meth:`advance` once per non-empty block. A subclass:

    1. Sets ``name``, its :data:`PathName` (the key of its entry in ``PATHS``).
    2. Takes the constructor's arguments as the base class does (validated by the
       propagator: ``drive`` is ``None`` for a zero drive, ``rng`` a checked source or
       ``None``) and calls ``super().__init__``; it derives what it needs once, here.
    3. Implements :meth:`advance`: the case-frame states ``(N, 4)`` at the block's samples
       from its :class:`BlockInputs`, without changing them or the arrays they hold (the
       propagator moves its own state on). ``N`` is at least 1.
    4. Draws its thermal noise from ``rng`` in sample order, one request per block, so
       that a run's draws do not depend on how it is split into blocks.
    5. May keep state across blocks only as a memo of values that the inputs determine
       (an exponential per constant rate, say, through :meth:`memo`): splitting a run
       into blocks changes its states by rounding at most.
    6. Is exact where the docstring of its class says so, and otherwise keeps the local
       relative error of its steps below ``rtol`` (:meth:`substeps`).
    """

    name: ClassVar[PathName]

    def __init__(
        self,
        params: ResonatorParams,
        *,
        dt: float,
        drive: Drive | None,
        thermal: ThermalNoise | None,
        rng: NormalSource | None,
        rtol: float,
    ) -> None:
        self.params = params
        self.dt = dt
        self.drive = drive
        self.thermal = thermal
        self.rng = rng
        self.rtol = rtol
        self._held: dict[tuple[str, float, float], FloatArray] = {}

    @abstractmethod
    def advance(self, block: BlockInputs) -> FloatArray:
        """Case-frame states ``x, y, ẋ, ẏ`` at the block's N samples, shape ``(N, 4)``."""

    def memo(self, key: tuple[str, float, float], make: Callable[[], FloatArray]) -> FloatArray:
        """``make()`` once per key (kind, rate, slope), then the held (read-only) result.

        A run at one constant rate reuses its step exponential and noise root in every
        block instead of rebuilding them (~0.2 ms a block, more than a short block's
        samples cost). A few keys at most are held.
        """
        value = self._held.get(key)
        if value is None:
            if len(self._held) >= 8:
                self._held.clear()
            value = make()
            value.setflags(write=False)
            self._held[key] = value
        return value

    def substeps(self, *, scale: float) -> int:
        """Sub-steps per sample so that ``h^5 · scale / 720 <= rtol`` (relative)."""
        if scale <= 0.0:
            return 1
        h = self.dt
        err = h**5 * scale / 720.0
        if err <= self.rtol:
            return 1
        return min(64, int(math.ceil((err / self.rtol) ** 0.25)))
