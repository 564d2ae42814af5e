"""The closed-loop device the SimCore tests share, and a whole run's blocks stacked.

The config/ftr.yaml device (ωn = 2π·100 Hz, Q ≈ 314 at ε = 2) at a µm amplitude, under a
constant 1.5 rad/s, started on the mode's own pattern.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from vibrogyro_ros.core.config import SimConfig
from vibrogyro_ros.core.sim_stream import SimCore

A = 1e-6
START = {"ftr": (0.0, A, 0.0, 0.0), "whole_angle": (A, 0.0, 0.0, 0.0)}


def sim_config(mode: str, **kw: Any) -> SimConfig:
    """The shared closed-loop sim, ``kw`` overriding its fields."""
    base: dict[str, Any] = dict(
        mode=mode, eps=2.0, rate_source="parameter", omega_z=1.5, duration=1.5,
        initial_state=START[mode], control_amplitude=A, control_bandwidth=30.0,
    )  # fmt: skip
    base.update(kw)
    return SimConfig(**base)


def run_blocks(core: SimCore, *fields: str) -> tuple[np.ndarray, ...]:
    """``core`` run to its end: each of the blocks' ``fields``, joined over the run."""
    parts: list[list[np.ndarray]] = [[] for _ in fields]
    while (b := core.next_block()) is not None:
        assert b.loop is not None
        for part, name in zip(parts, fields, strict=True):
            part.append(getattr(b, name))
    return tuple(np.concatenate(p) for p in parts)
