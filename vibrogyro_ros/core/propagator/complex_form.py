"""The ``complex`` path: isotropic damping, Magnus-4 in the complex inertial form."""

from __future__ import annotations

import math

import numpy as np

from vibrogyro_ros.core.arrays import ComplexArray, FloatArray
from vibrogyro_ros.core.gaussian import draw_normal
from vibrogyro_ros.core.propagator.base import BlockInputs, PathSolver
from vibrogyro_ros.core.propagator.covariance import noise_covariance, sqrt_psd
from vibrogyro_ros.core.propagator.magnus import (
    GL1,
    GL2,
    SERIES_MAX_U0,
    SQRT3,
    horner,
    magnus_series,
    series_terms,
)
from vibrogyro_ros.core.propagator.scan import solve_banded_three_term
from vibrogyro_ros.core.propagator.turns import unit_turn


class ComplexPath(PathSolver):
    """Isotropic stiffness and damping, no drive, Ωx = Ωy = W = 0 (exact for constant Ωz).

    The complex inertial form (digest §7) ζ̈ + ε ζ̇ + (ωn² − iεΩz) ζ = 0 carries the rotation
    only in the small term iεΩz ζ; each step is the exponential of a fourth-order Magnus
    exponent (exact when Ωz is constant over the step), computed in closed form for the
    2×2 system and reduced to a three-term recurrence for the case-frame ``x + iy`` (one
    LAPACK banded solve per block; the case's rotation enters as per-step turns, no sin/cos
    of φ).
    """

    name = "complex"

    def _complex_steps(self, w: FloatArray, sub: int) -> tuple[ComplexArray, ...]:
        """``(−sh, T − a, T + a, R, e^{−iΔφ})`` per step: each Magnus-4 propagator in 4 numbers.

        For ``A = [[0, 1], [−κ, −ε]]`` with ``κ = ωn² − iεΩz`` the exponent is
        ``Ω = (h/2)(A1 + A2) + (√3 h²/12)[A2, A1]`` (Gauss nodes 1, 2); with ``μ = tr Ω / 2
        = −hε/2``, ``a = Ω00 − μ`` and ``u = det(μI − Ω)`` its exponential is
        ``M = e^μ (C(u) I + S(u)(Ω − μI))``, ``C(u) = cosh √u``, ``S(u) = sinh √u / √u``.
        So ``M = sh [[T + a, h], [Ω10, T − a]]`` with ``sh = e^μ S``, ``T = C/S``, and
        ``det M = e^{−hε}``: the recurrence of :meth:`advance` needs only ``sh``,
        ``T ∓ a`` and ``R = 1/sh``. In reals, with ``g`` the rate change over the step:
        ``a = hε/2 − i c g`` and ``u = h²ε²/4 − h²ωn² − c² g² + i h² ε Ω̄z`` (``c = √3 h²/12``).
        Ωz enters ``u`` only through small terms, so ``sh``, ``T``, ``R`` are Taylor series
        about the rate-free ``u0`` (cached), exact to rounding after a few terms.
        """
        wn2 = self.params.omega_n**2
        eps = self.params.c_xx
        h = self.dt / sub
        w0, w1 = w[:-1], w[1:]
        if sub > 1:
            frac = np.arange(sub, dtype=np.float64) / sub
            step = (w1 - w0)[:, None]
            w_lo = (w0[:, None] + step * frac[None, :]).reshape(-1)
            w_hi = (w0[:, None] + step * (frac + 1.0 / sub)[None, :]).reshape(-1)
            w0, w1 = w_lo, w_hi
        n = w0.shape[0]
        cc = SQRT3 * h * h / 12.0
        cg = (cc * eps * (GL2 - GL1)) * (w1 - w0)
        du = np.empty(n, dtype=np.complex128)
        np.multiply(cg, cg, out=du.real)
        np.negative(du.real, out=du.real)
        np.add(w0, w1, out=du.imag)
        du.imag *= 0.5 * h * h * eps
        u0 = complex(0.25 * (h * eps) ** 2 - h * h * wn2, 0.0)
        e = math.exp(-0.5 * h * eps)
        half = 0.5 * h * eps
        radius = float(np.max(np.abs(du.real)) + np.max(np.abs(du.imag))) if n else 0.0
        series = magnus_series(u0, e) if abs(u0) <= SERIES_MAX_U0 else None
        terms = series_terms(series, radius) if series is not None else None
        if series is not None and terms is not None:
            # −sh directly (negated coefficients): the recurrence needs −sh r.
            neg_sh = horner(-series[0][:terms], du)
            tt = horner(series[1][:terms], du)
            rr = horner(series[2][:terms], du)
        else:
            # Heavy damping (|u0| > 4, far from u = 0): direct complex functions.
            root = np.sqrt(du + u0)
            safe = np.where(root == 0.0, 1.0, root)
            sh = np.asarray(e * np.where(root == 0.0, 1.0, np.sinh(root) / safe), np.complex128)
            tt = np.cosh(root) * e / sh
            rr = 1.0 / sh
            neg_sh = -sh
        t_minus = tt - half
        t_minus.imag += cg
        tt += half
        tt.imag -= cg
        # The case's turn over each step, h·(Ω0 + Ω1)/2, from the sum already in Im du.
        return neg_sh, t_minus, tt, rr, unit_turn(du.imag * (1.0 / (h * eps)))

    def _complex_noise(self, w: FloatArray, n: int) -> tuple[ComplexArray, ComplexArray] | None:
        """Per-sample thermal noise increments of ``(ζ, ζ̇)`` for this block, or ``None``.

        Isotropic white force noise is invariant under rotation, so in the inertial frame it
        is the same circular white noise; its covariance over a step uses the block's mean
        rate in ``A`` (the rate enters only through the small ``iεΩz`` term).
        """
        if self.thermal is None or self.rng is None or self.params.c_xx == 0.0:
            return None
        eps = self.params.c_xx
        kappa = self.params.omega_n**2 - 1j * eps * float(np.mean(w))
        a = np.array([[0.0, 1.0], [-kappa, -eps]], dtype=np.complex128)
        b = np.array([[0.0], [1.0]], dtype=np.complex128)
        # w = wx + i wy with independent axes: E[w w*] = 2 S, S the two-sided level.
        density = np.array([[2.0 * self.thermal.two_sided_density(eps)]], dtype=np.complex128)
        scale = np.array([self.params.omega_n, 1.0])
        root = sqrt_psd(noise_covariance(a, b, density, self.dt, scale=scale))
        g = draw_normal(self.rng, (n, 4))
        u0 = (g[:, 0] + 1j * g[:, 1]) * math.sqrt(0.5)
        u1 = (g[:, 2] + 1j * g[:, 3]) * math.sqrt(0.5)
        return root[0, 0] * u0 + root[0, 1] * u1, root[1, 0] * u0 + root[1, 1] * u1

    def advance(self, block: BlockInputs) -> FloatArray:
        """Magnus-4 steps as a three-term recurrence for the case-frame ``q = x + iy`` alone.

        In the inertial frame, with ``M_k = sh_k [[T_k + a_k, h], [·, T_k − a_k]]`` and
        ``det M_k = e^{−hε}``, eliminating ζ̇ gives ``ζ[k+2] = α_k ζ[k+1] − β_k ζ[k]`` with
        ``α_k = sh_{k+1}(T_{k+1} + a_{k+1} + T_k − a_k)`` and ``β_k = e^{−hε} sh_{k+1} R_k``.
        With ``q = e^{−iφ} ζ`` and ``r_k = e^{−iΔφ_k}`` (the case turn over step k) the same
        recurrence reads ``q[k+2] = α_k r_{k+1} q[k+1] − β_k r_{k+1} r_k q[k]``: the frame
        rotation costs two products per sample instead of a sin/cos pair of φ. It is solved in
        one compiled pass; then ``e^{−iφ} ζ̇[k+1] = ((T_k − a_k) q[k+1] − e^{−hε} R_k r_k q[k])/h``
        and the case velocity is that minus ``iΩz q``.
        Thermal increments are circular white noise, so their rotation into the case frame
        has the same law: they are drawn there directly and enter the right-hand side.
        """
        w = block.w
        x0, y0, vx0, vy0 = block.state
        q0 = complex(x0, y0)
        big_v0 = complex(vx0, vy0) + 1j * block.omega_z * q0  # e^{−iφ} ζ̇ at the start
        n = int(w.shape[0] - 1)
        noise = self._complex_noise(w, n)
        if np.all(w == w[0]):
            sub = 1
        else:
            dwdt = float(np.max(np.abs(np.diff(w)))) / self.dt
            # Magnus-4 local error ~ h^5 |A|² ε |Ω̇z| / 720 (nested commutators of A with
            # its rate-dependent part), |A|² ~ ωn² + ε² in the balanced state.
            eps = self.params.c_xx
            sub = self.substeps(scale=(self.params.omega_n**2 + eps * eps) * eps * dwdt)
        neg_sh, t_minus, t_plus, rr, turn = self._complex_steps(w, sub)
        h = self.dt / sub
        decay = math.exp(-h * self.params.c_xx)
        f0: ComplexArray | None = None
        f1: ComplexArray | None = None
        if noise is not None:
            if sub == 1:
                f0, f1 = noise
            else:  # noise enters once per sample, at the last sub-step of each sample
                f0 = np.zeros(n * sub, dtype=np.complex128)
                f1 = np.zeros(n * sub, dtype=np.complex128)
                f0[sub - 1 :: sub], f1[sub - 1 :: sub] = noise
        m = neg_sh.shape[0]
        band = np.empty((3, m), dtype=np.complex128, order="F")
        # −sh_{k+1} r_{k+1}, shared by −α' and β'; −e^{−hε} R_k r_k, shared by β' and ζ̇.
        neg = neg_sh[1:] * turn[1:]
        r_turn = rr * turn
        r_turn *= -decay
        alpha = t_plus[1:] + t_minus[:-1]
        np.multiply(alpha, neg, out=band[1, :-1])
        np.multiply(r_turn[1:-1], neg[1:], out=band[2, :-2])
        beta0 = complex(r_turn[0]) * complex(neg[0]) if m > 1 else 0j
        q1 = complex(-turn[0] * neg_sh[0] * (t_plus[0] * q0 + h * big_v0))
        rhs = None
        if f0 is not None and f1 is not None:
            q1 += complex(f0[0])
            rhs = t_minus[:-1] * f0[:-1]
            rhs -= h * f1[:-1]
            rhs *= neg
            rhs += f0[1:]
        q = solve_banded_three_term(band, z0=q0, z1=q1, beta0=beta0, rhs=rhs)
        last = slice(sub - 1, None, sub)
        qs = q[last]
        prev = q[sub - 2 :: sub] if sub > 1 else np.concatenate(([q0], q[:-1]))
        v = qs - f0[last] if f0 is not None else qs.copy()
        v *= t_minus[last]
        prev *= r_turn[last]  # prev is a fresh array or a view of q off the output samples
        v += prev
        v *= 1.0 / h
        if f1 is not None:
            v += f1[last]
        # Columns written contiguously (the (N, 4) result is a Fortran-ordered view, as on
        # the inertial path): strided column writes cost more than the arithmetic.
        out = np.empty((4, qs.shape[0]))
        out[0] = qs.real
        out[1] = qs.imag
        wz = w[1:]
        # Case velocity = e^{−iφ} ζ̇ − iΩz q.
        np.multiply(wz, out[1], out=out[2])
        out[2] += v.real
        np.multiply(wz, out[0], out=out[3])
        np.subtract(v.imag, out[3], out=out[3])
        state: FloatArray = out.T
        return state
