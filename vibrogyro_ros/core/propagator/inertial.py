"""The ``inertial`` path: the exact solution (13)/(25) of the undamped isotropic resonator."""

from __future__ import annotations

import math

import numpy as np

from vibrogyro_ros.core.arrays import FloatArray
from vibrogyro_ros.core.propagator.base import BlockInputs, PathSolver
from vibrogyro_ros.core.propagator.turns import harmonic_table


class InertialPath(PathSolver):
    """Isotropic stiffness, no damping, no drive, Ωx = Ωy = W = 0: exact for any Ωz(t).

    In the inertial frame of (10) the motion is the free oscillator (13) whatever Ωz(t) is:
    ζ(t) = ζ0 cos ωn τ + ζ̇0/ωn sin ωn τ, z = e^{-iφ} ζ, with φ = ∫Ωz dt integrated exactly
    for the piecewise-linear profile.
    """

    name = "inertial"

    def advance(self, block: BlockInputs) -> FloatArray:
        """The states at the samples from the closed form, one harmonic table per length."""
        w, phi = block.w, block.phi
        wn = self.params.omega_n
        zeta0, zeta_dot0 = self._inertial_start(block)
        table = harmonic_table(wn, self.dt, int(w.shape[0] - 1))
        # ζ = ζ0 cos ωnτ + ζ̇0/ωn sin ωnτ and its derivative, in reals: one (4×2)(2×N)
        # product instead of twelve element-wise passes.
        a, b = zeta_dot0 / wn, zeta0 * wn
        coef = np.array(
            [
                [zeta0.real, a.real],
                [zeta0.imag, a.imag],
                [zeta_dot0.real, -b.real],
                [zeta_dot0.imag, -b.imag],
            ]
        )
        zr, zi, vr, vi = coef @ table
        return self._to_case(zr, zi, vr, vi, w[1:], phi)

    @staticmethod
    def _inertial_start(block: BlockInputs) -> tuple[complex, complex]:
        x, y, vx, vy = block.state
        z0 = complex(x, y)
        rot = complex(math.cos(block.phi0), math.sin(block.phi0))
        zeta0 = rot * z0
        zeta_dot0 = rot * (complex(vx, vy) + 1j * block.omega_z * z0)
        return zeta0, zeta_dot0

    @staticmethod
    def _to_case(
        zr: FloatArray,
        zi: FloatArray,
        vr: FloatArray,
        vi: FloatArray,
        w: FloatArray,
        phi: FloatArray,
    ) -> FloatArray:
        """Case-frame state from the inertial ζ = zr + i zi, ζ̇ = vr + i vi (real arithmetic).

        z = e^{-iφ} ζ and ż = e^{-iφ} ζ̇ − iΩz z, written out in reals straight into the
        output columns: complex temporaries cost more than the one sin/cos pair needed.
        """
        c = np.cos(phi)
        sn = np.sin(phi)
        # Columns stored contiguously (the (N, 4) result is a Fortran-ordered view):
        # strided column writes cost more than the arithmetic.
        out = np.empty((4, phi.shape[0]))
        x, y, vx, vy = out
        np.multiply(c, zr, out=x)
        x += sn * zi
        np.multiply(c, zi, out=y)
        y -= sn * zr
        np.multiply(c, vr, out=vx)
        vx += sn * vi
        vx += w * y
        np.multiply(c, vi, out=vy)
        vy -= sn * vr
        vy -= w * x
        state: FloatArray = out.T
        return state
