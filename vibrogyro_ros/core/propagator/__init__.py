"""Block-wise propagation of the proof-mass state under a sampled rate profile Ωz(t).

A stepper in the manner of scipy's ``OdeSolver``: the :class:`Propagator` holds an explicit
time, state and rate; :meth:`Propagator.step` advances it over a block of N samples, given
Ωz at the block's sample times (linear interpolation between consecutive samples, so Ω̇z is
piecewise constant and defined), and returns every sample as a :class:`Block`.

The model is eq. (1) of Bugrov (2005) with the digest's fix (``k_xy/m``). Three exact or
high-order paths, each a :class:`~vibrogyro_ros.core.propagator.base.PathSolver` subclass
in :data:`PATHS`, are chosen by :func:`select_path` (the name is :attr:`Propagator.path`):

``inertial`` (:class:`InertialPath`)
    Isotropic stiffness, no damping, no drive, Ωx = Ωy = W = 0: the exact solution
    (13)/(25) in the inertial frame, whatever Ωz(t) is.
``complex`` (:class:`ComplexPath`)
    Isotropic stiffness and damping, no drive or base extras: fourth-order Magnus steps of
    the complex inertial form in closed form (exact for constant Ωz), as one three-term
    recurrence for the case-frame ``x + iy``.
``general`` (:class:`GeneralPath`)
    Everything else, in the case frame with the drive and a constant as augmented states:
    the exact exponential for constant Ωz, sub-stepped Magnus-4 otherwise.

The per-step propagators are computed vectorized and the linear recurrences are solved in
compiled code or by chunked scans (O(√N) or O(log N) numpy calls), so nothing loops per
sample in Python. The modules:

- ``stepper``: :class:`Propagator`, :class:`Block`, :func:`simulate`, the path table;
- ``base``: the subclass contract of the paths and what a block hands them;
- ``inertial``, ``complex_form``, ``general``: one path each;
- ``scan``: linear recurrences (chunked scans, matrix powers, the ``ztbtrs`` three-term
  solve);
- ``filter``: the blocked filter of constant-rate blocks with inputs (noise, drive error);
- ``magnus``: Gauss nodes, the scaled Taylor exponential, the closed-form series;
- ``chebyshev``: the interpolant of a block's Magnus propagators in rate and slope;
- ``covariance``: the exact covariance of white noise over a step, and its root;
- ``turns``: rotations without per-sample sin/cos (small turns, carriers, harmonics).
"""

from __future__ import annotations

from vibrogyro_ros.core.arrays import ComplexArray, FloatArray
from vibrogyro_ros.core.propagator.base import BlockInputs, PathName, PathSolver
from vibrogyro_ros.core.propagator.complex_form import ComplexPath
from vibrogyro_ros.core.propagator.covariance import noise_covariance
from vibrogyro_ros.core.propagator.filter import filter_constant
from vibrogyro_ros.core.propagator.general import GeneralPath
from vibrogyro_ros.core.propagator.inertial import InertialPath
from vibrogyro_ros.core.propagator.magnus import expm_batched
from vibrogyro_ros.core.propagator.scan import (
    scan_affine,
    scan_affine_constant,
    scan_constant,
    scan_linear,
    solve_three_term,
)
from vibrogyro_ros.core.propagator.stepper import PATHS, Block, Propagator, select_path, simulate
from vibrogyro_ros.core.propagator.turns import unit_turn

__all__ = [
    "PATHS",
    "Block",
    "BlockInputs",
    "ComplexArray",
    "ComplexPath",
    "FloatArray",
    "GeneralPath",
    "InertialPath",
    "PathName",
    "PathSolver",
    "Propagator",
    "expm_batched",
    "filter_constant",
    "noise_covariance",
    "scan_affine",
    "scan_affine_constant",
    "scan_constant",
    "scan_linear",
    "select_path",
    "simulate",
    "solve_three_term",
    "unit_turn",
]
