"""Validators of the noise package: each returns the checked value or raises a one-line error."""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike

from vibrogyro_ros.core.arrays import FloatArray
from vibrogyro_ros.core.params import check_finite


def positive_or_inf(name: str, value: float) -> float:
    """``value`` as a float > 0 (``inf`` allowed: no saturation)."""
    v = float(value)
    if math.isnan(v) or v <= 0.0:
        raise ValueError(f"{name}: must be > 0 (inf = no saturation), got {value!r}")
    return v


def check_generator(rng: object) -> np.random.Generator:
    """``rng`` if it is a :class:`numpy.random.Generator`."""
    if not isinstance(rng, np.random.Generator):
        raise ValueError(f"rng: must be a numpy.random.Generator, got {type(rng).__name__}")
    return rng


def check_dt(dt: float) -> float:
    """A finite sample step > 0 (s)."""
    v = check_finite("dt", dt)
    if v <= 0.0:
        raise ValueError(f"dt: must be > 0, got {dt!r}")
    return v


def as_states(state: ArrayLike) -> FloatArray:
    """``state`` as a float64 array of case-frame states, shape (N, 4)."""
    s = np.asarray(state, dtype=np.float64)
    if s.ndim != 2 or s.shape[1] != 4:
        raise ValueError(f"state: must have shape (N, 4) (x, y, vx, vy), got {s.shape}")
    return s
