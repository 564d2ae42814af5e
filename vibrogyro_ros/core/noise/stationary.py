"""Stationary starts of a record: the forced steady state and a thermal-equilibrium draw.

A forced record started on :func:`forced_steady_state` has no settling transient; adding
:func:`thermal_state` (a draw from the Lyapunov solution :func:`thermal_covariance`) makes
it stationary under thermal noise from its first sample.
"""

from __future__ import annotations

import math

import numpy as np
import scipy.linalg

from vibrogyro_ros.core.arrays import FloatArray
from vibrogyro_ros.core.noise.common import check_generator
from vibrogyro_ros.core.params import Drive, ResonatorParams, ThermalNoise


def _case_matrices(params: ResonatorParams, omega_z: float) -> tuple[FloatArray, FloatArray]:
    """Stiffness and damping-plus-gyroscopic matrices of eq. (1) at constant Ωz (Ω̇z = 0)."""
    p = params
    # below the lowest natural frequency and finite, as for every simulated rate
    w = float(p.check_rate(float(omega_z)))
    cross = p.k_xy + p.omega_x * p.omega_y
    k = np.array([[p.k_xx - p.omega_y**2 - w * w, cross], [cross, p.k_yy - p.omega_x**2 - w * w]])
    g = np.array([[p.c_xx, p.c_xy - 2.0 * w], [p.c_xy + 2.0 * w, p.c_yy]])
    return k, g


def steady_amplitudes(
    params: ResonatorParams, *, drive: Drive, omega_z: float
) -> tuple[complex, complex]:
    """Complex amplitudes (X, Y) of the periodic steady state ``x = Re(X e^{iωt})``, ...

    Constant Ωz, no W: ``(K − ω² I + iω G) Z = F`` (eq. (1), G the damping plus gyroscopic
    matrix). With the forced mode's y drive, Y includes the Coriolis back-reaction of x:
    at resonance ``|Y| = A / (1 + (2Ωz/ε)²)`` for the drive that gives A at rest.
    """
    if params.accel_x != 0.0 or params.accel_y != 0.0:
        raise ValueError("params: W must be zero for a periodic steady state")
    k, g = _case_matrices(params, omega_z)
    w = drive.omega
    m = k.astype(np.complex128) - w * w * np.eye(2) + 1j * w * g
    # a sin(ωt + p) = Re(−i a e^{ip} e^{iωt})
    f = np.array(
        [
            -1j * drive.amp_x * np.exp(1j * drive.phase_x),
            -1j * drive.amp_y * np.exp(1j * drive.phase_y),
        ]
    )
    z = np.linalg.solve(m, f)
    return complex(z[0]), complex(z[1])


def forced_steady_state(
    params: ResonatorParams, *, drive: Drive, omega_z: float, t: float = 0.0
) -> FloatArray:
    """The exact periodic steady state ``(x, y, ẋ, ẏ)`` at time ``t`` under ``drive``.

    From :func:`steady_amplitudes` (with ω = ωn and isotropic damping this is (4) with the
    drive-axis back-reaction included). Starting a forced record there removes the
    settling transient ``(1 + εt/2) e^{−εt/2}`` of the estimator's docstring.
    """
    zx, zy = steady_amplitudes(params, drive=drive, omega_z=omega_z)
    w = drive.omega
    rot = complex(math.cos(w * float(t)), math.sin(w * float(t)))
    pos = (zx * rot, zy * rot)
    vel = (1j * w * pos[0], 1j * w * pos[1])
    return np.array([pos[0].real, pos[1].real, vel[0].real, vel[1].real])


def thermal_covariance(
    params: ResonatorParams, *, omega_z: float, thermal: ThermalNoise
) -> FloatArray:
    """Stationary covariance (4×4) of the thermal motion about the deterministic motion.

    Solves the Lyapunov equation ``A P + P Aᵀ + B D Bᵀ = 0`` of the case-frame system at
    constant Ωz, with the two-sided force density ``D = 2 k_B T C / m`` (FDT). At Ωz = 0
    and isotropic damping it is equipartition: ``⟨x²⟩ = k_B T/(m ωn²)``, ``⟨ẋ²⟩ = k_B T/m``.
    """
    if params.c_xx <= 0.0 or params.c_yy <= 0.0:
        raise ValueError("params: a thermal covariance needs damping on both axes (c > 0)")
    k, g = _case_matrices(params, omega_z)
    a = np.zeros((4, 4))
    a[0, 2] = a[1, 3] = 1.0
    a[2:, :2] = -k
    a[2:, 2:] = -g
    damping = np.array([[params.c_xx, params.c_xy], [params.c_xy, params.c_yy]])
    q = np.zeros((4, 4))
    q[2:, 2:] = thermal.two_sided_density(1.0) * damping
    p = scipy.linalg.solve_continuous_lyapunov(a, -q)
    return np.asarray(0.5 * (p + p.T), dtype=np.float64)


def thermal_state(
    params: ResonatorParams,
    *,
    omega_z: float,
    thermal: ThermalNoise,
    rng: np.random.Generator,
) -> FloatArray:
    """A random thermal displacement (4,) drawn from :func:`thermal_covariance`.

    Added to a deterministic start (e.g. :func:`forced_steady_state`), it makes a record
    stationary from its first sample.
    """
    check_generator(rng)
    cov = thermal_covariance(params, omega_z=omega_z, thermal=thermal)
    vals, vecs = np.linalg.eigh(cov)
    root = vecs * np.sqrt(np.maximum(vals, 0.0))
    return np.asarray(root @ rng.standard_normal(4), dtype=np.float64)
