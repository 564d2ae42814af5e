"""What the estimators output: :class:`Estimates` (rate, angle, variances) and :class:`Flag`."""

from __future__ import annotations

import enum
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from vibrogyro_ros.core.arrays import FloatArray

__all__ = ["NOT_PROVIDED", "Estimates", "Flag"]

#: A variance of this value means "not provided" (REP 145: element 0 of the covariance set to
#: −1): the estimator has no usable estimate of that quantity at that output (forced mode not
#: settled, an amplitude decayed below what eq. (22) can use). The value itself is still given.
NOT_PROVIDED = -1.0


class Flag(enum.IntFlag):
    """Bit flags attached to every output sample (``Estimates.flags``)."""

    #: The rate fit has (almost) no signal: the mass is (nearly) at rest.
    ILL_CONDITIONED = 1
    #: Pattern nearly circular (a ≈ b): the angle of eq. (8) is ill-defined.
    NEAR_CIRCULAR = 2
    #: |Ωz| below half the frequency split: the pattern can lock to a stiffness axis.
    LOCK_IN = 4
    #: Anisotropic stiffness or damping: whole-angle imperfections affect the angle.
    IMPERFECT = 8
    #: Forced mode: less than ``ForcedEstimatorConfig.settling_time`` since the start (rate
    #: and angle :data:`NOT_PROVIDED`).
    UNSETTLED = 16
    #: Forced mode: amplitude ratio outside the invertible branch of eq. (4).
    OUT_OF_RANGE = 32
    #: Free mode: the amplitude has decayed so far that eq. (22)'s rate σ exceeds
    #: ``FreeEstimatorConfig.max_rate_sigma``: the rate (and the angle read with it) is
    #: not provided; the resonator must be re-excited.
    DECAYED = 64


@dataclass(frozen=True, kw_only=True)
class Estimates:
    """Output samples of an estimator (all arrays of equal length K).

    Attributes
    ----------
    t
        Simulation time of the state each estimate refers to (s).
    rate
        Estimated Ωz (rad/s); NaN where :attr:`Flag.ILL_CONDITIONED`.
    angle
        Estimated case rotation angle φ (rad).
    rate_var, angle_var
        Variances (rad²/s², rad²) of the errors (for Imu covariances): the noise seen in the
        estimator's residuals, the start's and the carried momentum's uncertainty, and a floor
        from the numerical error (never 0 for a provided value). :data:`NOT_PROVIDED` (−1)
        where the estimator cannot estimate the quantity (see :class:`Flag`).
    flags
        :class:`Flag` bits, ``uint8``.
    """

    t: FloatArray
    rate: FloatArray
    angle: FloatArray
    rate_var: FloatArray
    angle_var: FloatArray
    flags: NDArray[np.uint8]

    def __post_init__(self) -> None:
        n = self.t.shape
        for name in ("rate", "angle", "rate_var", "angle_var", "flags"):
            if getattr(self, name).shape != n:
                raise ValueError(f"{name}: shape {getattr(self, name).shape} differs from t {n}")

    def __len__(self) -> int:
        return int(self.t.shape[0])

    @classmethod
    def empty(cls) -> Estimates:
        """No output samples."""
        z = np.empty(0)
        return cls(t=z, rate=z, angle=z, rate_var=z, angle_var=z, flags=np.empty(0, dtype=np.uint8))

    @classmethod
    def concat(cls, parts: list[Estimates]) -> Estimates:
        """Join the outputs of successive updates."""
        if not parts:
            return cls.empty()
        return cls(
            t=np.concatenate([p.t for p in parts]),
            rate=np.concatenate([p.rate for p in parts]),
            angle=np.concatenate([p.angle for p in parts]),
            rate_var=np.concatenate([p.rate_var for p in parts]),
            angle_var=np.concatenate([p.angle_var for p in parts]),
            flags=np.concatenate([p.flags for p in parts]),
        )
