"""The ``general`` path: the case frame, the drive as augmented states, exact or Magnus-4."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from vibrogyro_ros.core.arrays import ComplexArray, FloatArray
from vibrogyro_ros.core.gaussian import draw_normal
from vibrogyro_ros.core.propagator.base import BlockInputs, PathSolver
from vibrogyro_ros.core.propagator.chebyshev import (
    chebyshev_basis,
    chebyshev_eval,
    chebyshev_nodes,
)
from vibrogyro_ros.core.propagator.covariance import noise_covariance, sqrt_psd
from vibrogyro_ros.core.propagator.filter import filter_constant
from vibrogyro_ros.core.propagator.magnus import GL1, GL2, SQRT3, expm_batched
from vibrogyro_ros.core.propagator.scan import scan_affine, scan_constant, scan_linear

#: Below this many steps a block's propagators are computed directly (the interpolant's
#: node exponentials and its checks would cost more).
_INTERP_MIN_STEPS = 256
#: Degrees (rate, slope) of the interpolants tried, cheapest first.
_INTERP_DEGREES = ((4, 2), (8, 4))
#: Steps of a block, spread over it, where an interpolant is checked against exact ones.
_INTERP_CHECKS = 17


class GeneralPath(PathSolver):
    """Everything else: anisotropic suspension, cross-damping, drive, Ωx, Ωy, W.

    In the case frame, on the state augmented with the drive oscillator (cos ωt, sin ωt)
    and a constant (for W), so the system is homogeneous and linear. Blocks with constant
    Ωz use the exact matrix exponential of the constant system (matrix powers without
    inputs, the blocked filter with a drive or noise); blocks with varying Ωz use
    fourth-order Magnus steps, sub-stepped to keep the a-priori local error below
    ``rtol``, their exponentials interpolated over the block's rates and slopes.
    """

    name = "general"

    def advance(self, block: BlockInputs) -> FloatArray:
        """The states at the samples: matrix powers, the blocked filter or Magnus-4 scans."""
        w, gain, hold, offset = block.w, block.gain, block.hold, block.offset
        nominal, drive_state = block.nominal, block.drive_state
        q0 = self._general_start(block)
        n = int(w.shape[0] - 1)
        noise = self._general_noise(w, n)
        if np.all(w == w[0]):
            m = self.memo(("step", float(w[0]), 0.0), lambda: self._constant_step(float(w[0])))
            if noise is None and drive_state is None:
                q: NDArray[Any] = scan_constant(m, q0, n)
                return np.ascontiguousarray(q[:, :4])
            return self._filter_constant_block(m, q0, noise=noise, drive_state=drive_state)
        else:
            w0, w1 = w[:-1], w[1:]
            slope = (w1 - w0) / self.dt
            wmax = float(np.max(np.abs(w)))
            scale = (self.params.omega_max**2 + wmax**2) * 2.0 * float(np.max(np.abs(slope)))
            sub = self.substeps(scale=scale)
            h = self.dt / sub
            frac = np.arange(sub, dtype=np.float64) / sub
            lo = (w0[:, None] + (w1 - w0)[:, None] * frac[None, :]).reshape(-1)
            sl = np.repeat(slope, sub)
            steps = self._magnus_steps(lo, sl, h)
            if noise is None and gain is None:
                q = scan_linear(steps, q0)
            else:
                fine = np.zeros((n * sub, q0.shape[0]))
                if noise is not None:
                    fine[sub - 1 :: sub, :4] = noise[0] @ noise[1].T
                if gain is not None and nominal is not None and self.drive is not None:
                    # Sub-step starts: e^{iωt} at each sample's start, advanced by ωh.
                    offsets = np.exp(1j * self.drive.omega * h * (np.arange(sub) - sub))
                    fine_start = (nominal.view(np.complex128)[:, :1] * offsets[None, :]).reshape(-1)
                    per_sample = gain if hold == 1 else np.repeat(gain, hold)[offset : offset + n]
                    dcols, dmix = self._drive_input(steps, np.repeat(per_sample, sub), fine_start)
                    fine[:, :4] += np.einsum("kab,kb->ka", dmix, dcols)
                q = scan_affine(steps, fine, q0)
            if sub > 1:
                q = q[sub - 1 :: sub]
        return np.ascontiguousarray(q[:, :4])

    def _general_layout(self) -> tuple[int, bool, bool]:
        p = self.params
        has_drive = self.drive is not None
        has_const = p.accel_x != 0.0 or p.accel_y != 0.0
        d = 4 + (2 if has_drive else 0) + (1 if has_const else 0)
        return d, has_drive, has_const

    def _general_matrix(self, wz: FloatArray, wz_dot: FloatArray) -> FloatArray:
        """System matrices ``A`` (shape ``(len(wz), d, d)``) at the given Ωz, Ω̇z."""
        p = self.params
        d, has_drive, has_const = self._general_layout()
        n = wz.shape[0]
        a = np.zeros((n, d, d))
        a[:, 0, 2] = 1.0
        a[:, 1, 3] = 1.0
        cross = p.k_xy + p.omega_x * p.omega_y
        wz2 = wz * wz
        a[:, 2, 0] = -(p.k_xx - p.omega_y**2) + wz2
        a[:, 2, 1] = -cross + wz_dot
        a[:, 2, 2] = -p.c_xx
        a[:, 2, 3] = -p.c_xy + 2.0 * wz
        a[:, 3, 0] = -cross - wz_dot
        a[:, 3, 1] = -(p.k_yy - p.omega_x**2) + wz2
        a[:, 3, 2] = -p.c_xy - 2.0 * wz
        a[:, 3, 3] = -p.c_yy
        col = 4
        if has_drive:
            dr = self.drive
            assert dr is not None
            # a sin(ωt + p) = a sin p · cos ωt + a cos p · sin ωt; states c = cos ωt, s = sin ωt.
            a[:, 2, col] = dr.amp_x * math.sin(dr.phase_x)
            a[:, 2, col + 1] = dr.amp_x * math.cos(dr.phase_x)
            a[:, 3, col] = dr.amp_y * math.sin(dr.phase_y)
            a[:, 3, col + 1] = dr.amp_y * math.cos(dr.phase_y)
            a[:, col, col + 1] = -dr.omega
            a[:, col + 1, col] = dr.omega
            col += 2
        if has_const:
            a[:, 2, col] = -p.accel_x
            a[:, 3, col] = -p.accel_y
        return a

    def _scale(self) -> FloatArray:
        """Balancing of the augmented state: positions ×ωmax, everything else ×1."""
        d = self._general_layout()[0]
        scale = np.ones(d)
        scale[:2] = self.params.omega_max
        return scale

    def _general_start(self, block: BlockInputs) -> FloatArray:
        d, has_drive, has_const = self._general_layout()
        q0 = np.zeros(d)
        q0[:4] = block.state
        col = 4
        if has_drive:
            assert self.drive is not None
            # Re-seeded from the exact clock each block, so the drive phase never drifts.
            q0[col] = math.cos(self.drive.omega * block.t)
            q0[col + 1] = math.sin(self.drive.omega * block.t)
            col += 2
        if has_const:
            q0[col] = 1.0
        return q0

    def _general_noise(self, w: FloatArray, n: int) -> tuple[FloatArray, FloatArray] | None:
        """Thermal noise of the physical state: white draws (N, 4) and their mixing root.

        The increments are ``draws @ root.T`` (exact covariance over a step); ``None``
        when there is no thermal noise.
        """
        p = self.params
        if self.thermal is None or self.rng is None or (p.c_xx == 0.0 and p.c_yy == 0.0):
            return None
        # np.mean's own sum and division, without its per-call overhead (asked per block).
        mean = float(np.add.reduce(w)) / w.shape[0]
        slope = float(w[-1] - w[0]) / (self.dt * max(1, w.shape[0] - 1))
        root = self.memo(("noise", mean, slope), lambda: self._noise_root(mean, slope))
        return draw_normal(self.rng, (n, 4)), root

    def _constant_step(self, rate: float) -> FloatArray:
        """Exact one-sample exponential of the augmented system at a constant rate."""
        a = self._general_matrix(np.array([rate]), np.zeros(1))
        m: FloatArray = expm_batched(a * self.dt, scale=self._scale())[0]
        return m

    def _noise_root(self, mean: float, slope: float) -> FloatArray:
        """Root of the thermal increment's exact covariance over one step (4×4)."""
        p = self.params
        assert self.thermal is not None
        a = self._general_matrix(np.array([mean]), np.array([slope]))[0][:4, :4]
        b = np.zeros((4, 2))
        b[2, 0] = b[3, 1] = 1.0
        # Fluctuation–dissipation with a damping matrix: covariance density 2 k_B T C / m.
        damping = np.array([[p.c_xx, p.c_xy], [p.c_xy, p.c_yy]])
        density = self.thermal.two_sided_density(1.0) * damping
        root: FloatArray = sqrt_psd(
            noise_covariance(a, b, density, self.dt, scale=self._scale()[:4])
        ).real
        return root

    def _drive_input(
        self, m: NDArray[Any], gain: ComplexArray, start: ComplexArray
    ) -> tuple[FloatArray, FloatArray]:
        """Drive-error input of each step as ``(draw-like columns (N, 2), mixing (4, 2))``.

        A drive with gain ``1 + g`` adds ``Im[f g e^{i(ωt+p)}]``, i.e. the nominal drive at
        the rotated drive state ``Re/Im[g (cos ωt_j + i sin ωt_j)]``; the increment over step
        ``j`` is the exponential's drive block ``m[:4, drive]`` applied to it.
        """
        col = 4
        rotated = gain * start
        return rotated.view(np.float64).reshape(-1, 2), m[..., :4, col : col + 2]

    def _filter_constant_block(
        self,
        m: NDArray[Any],
        q0: FloatArray,
        *,
        noise: tuple[FloatArray, FloatArray] | None,
        drive_state: FloatArray | None,
    ) -> FloatArray:
        """A constant-rate block with a drive or random inputs: one blocked filter pass.

        The deterministic response rides in the same pass as inputs of the physical 4×4
        block instead of matrix powers of the augmented one: the initial state
        (``m[:4, :4] q0`` at the first step), the drive and the constant state
        (``m[:4, const]`` at every step). The drive of step ``j`` is the exponential's
        drive block ``m[:4, drive]`` applied to the oscillator at the step's start,
        ``(1 + g_j) e^{iωt_{j−1}}``; that is the sample's drive state ``(1 + g_j) e^{iωt_j}``
        turned back by ``e^{−iωdt}``, a fixed 2×2 rotation folded into the mixing matrix, so
        the one drive-state array serves the force and the propagation.
        """
        _, has_drive, has_const = self._general_layout()
        pairs: list[tuple[FloatArray, FloatArray]] = []
        if noise is not None:
            pairs.append(noise)
        col = 4
        if has_drive and drive_state is not None and self.drive is not None:
            psi = self.drive.omega * self.dt
            back = np.array([[math.cos(psi), math.sin(psi)], [-math.sin(psi), math.cos(psi)]])
            pairs.append((drive_state, m[:4, col : col + 2] @ back))
            col += 2
        every = m[:4, col] if has_const else None
        # Called with thermal noise or a drive: never empty.
        head, head_mix = pairs[0]
        return filter_constant(
            m[:4, :4], head, mix=head_mix, more=pairs[1:], first=m[:4, :4] @ q0[:4], every=every
        )

    def _magnus_steps_direct(self, lo: FloatArray, sl: FloatArray, h: float) -> FloatArray:
        """Magnus-4 step propagators for steps starting at rate ``lo`` with slope ``sl``."""
        dw = sl * h
        a1 = self._general_matrix(lo + GL1 * dw, sl)
        a2 = self._general_matrix(lo + GL2 * dw, sl)
        comm = np.matmul(a2, a1) - np.matmul(a1, a2)
        omega = 0.5 * h * (a1 + a2) + (SQRT3 * h * h / 12.0) * comm
        steps: FloatArray = expm_batched(omega, scale=self._scale())
        return steps

    def _magnus_steps(self, lo: FloatArray, sl: FloatArray, h: float) -> FloatArray:
        """:meth:`_magnus_steps_direct` for many steps, by Chebyshev interpolation.

        Each step propagator is an entire function of its start rate and slope, and over
        a block those vary by a tiny fraction of ωn·h (the rate enters ``A h`` as
        ``2Ωz h`` against ``ωn h``): a tensor Chebyshev interpolant over the block's range,
        fitted on (degree + 1)² exact exponentials, reproduces them to rounding, and
        evaluating it is one GEMM, where 12 batched d×d products per step cost ~3 µs a
        step. Degrees 4 × 2, then 8 × 4, are tried against exact exponentials at spread-out
        steps; a block that both miss by more than 1e-14 (relative, balanced) is computed
        exactly.
        """
        n = int(lo.shape[0])
        if n < _INTERP_MIN_STEPS:
            return self._magnus_steps_direct(lo, sl, h)
        ranges = ((float(np.min(lo)), float(np.max(lo))), (float(np.min(sl)), float(np.max(sl))))
        check = np.unique(np.linspace(0, n - 1, _INTERP_CHECKS).round().astype(np.intp))
        exact = self._magnus_steps_direct(lo[check], sl[check], h)
        bal = self._scale()
        weight = bal[None, :, None] / bal[None, None, :]
        tol = 1e-14 * max(1.0, float(np.max(np.abs(exact * weight))))
        for wanted in _INTERP_DEGREES:
            # One node for a variable that does not vary (a constant slope is common).
            degrees = (
                wanted[0] if ranges[0][1] > ranges[0][0] else 0,
                wanted[1] if ranges[1][1] > ranges[1][0] else 0,
            )
            coef = self._chebyshev_fit(degrees, ranges, h)
            trial = chebyshev_eval(coef, degrees, ranges, lo[check], sl[check])
            if float(np.max(np.abs((trial - exact) * weight))) <= tol:
                return chebyshev_eval(coef, degrees, ranges, lo, sl)
        return self._magnus_steps_direct(lo, sl, h)

    def _chebyshev_fit(
        self,
        degrees: tuple[int, int],
        ranges: tuple[tuple[float, float], tuple[float, float]],
        h: float,
    ) -> FloatArray:
        """Tensor Chebyshev coefficients ``(P, d, d)`` of the step propagators."""
        nodes = [chebyshev_nodes(deg, *r) for deg, r in zip(degrees, ranges, strict=True)]
        grid_a, grid_b = np.meshgrid(nodes[0], nodes[1], indexing="ij")
        at_nodes = self._magnus_steps_direct(grid_a.reshape(-1), grid_b.reshape(-1), h)
        d = at_nodes.shape[-1]
        values = at_nodes.reshape(degrees[0] + 1, degrees[1] + 1, d * d)
        inv = [
            np.linalg.inv(chebyshev_basis(x, deg, r))
            for x, deg, r in zip(nodes, degrees, ranges, strict=True)
        ]
        coef: FloatArray = np.einsum("ia,jb,abk->ijk", inv[0], inv[1], values)
        return coef.reshape(-1, d, d)
