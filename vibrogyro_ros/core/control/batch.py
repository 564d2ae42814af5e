"""Whole control intervals at a constant rate, with the per-update work in Python scalars.

The closed loop's intervals are short (32 samples at one update a period), so the cost of
an update is the count of Python-level operations, not arithmetic. This is the fast path of
:class:`~vibrogyro_ros.core.control.stream.ClosedLoopStream` for runs of whole intervals
at a constant Ωz with no ``measure`` (true states as pick-offs): the same solution as
:class:`~vibrogyro_ros.core.control.harmonic.HarmonicStepper` (``q_j = Re[c_j a] + P_j h``
with ``c_j = e^{i(θ0 + ω j dt)}``, ``a = (R, iωR)``, ``P_j = e^{A j dt}``, ``h = q(0) −
Re[c_0 a]``, plus the thermal response ``ν_j``), but with the loop closed on the
demodulated amplitudes computed from that form instead of from the samples:

    Σ_j c̄_j q_j = ½ (N a + ā c̄_0² Σ_j Ē_j²) + c̄_0 (Σ_j Ē_j P_j) h + c̄_0 Σ_j Ē_j ν_j,

``E_j = e^{iωj dt}``; the demodulation is linear in the states
(:func:`~vibrogyro_ros.core.control.demod.demodulate`), so the amplitudes are those of the
samples to rounding. Per update that is one exponential of ``N`` phases and one
``(N,) @ (N, 16)`` product (plus, with thermal noise, one draw and one ``(4N, 4N)``
product); the samples of all the intervals of a block are produced afterwards in a few
batched operations. :meth:`IntervalBatch.run` stops at an interval where the stepper would
not apply (a near-singular ``S − ω² I + iωD``) and the caller takes it on the general path.
"""

from __future__ import annotations

import cmath
from collections.abc import Mapping
from typing import Any

import numpy as np

from vibrogyro_ros.core.arrays import FloatArray
from vibrogyro_ros.core.control import kernel
from vibrogyro_ros.core.control.controller import LOOP_STATES, Controller
from vibrogyro_ros.core.control.forces import HeldForces, HeldSeries
from vibrogyro_ros.core.control.harmonic import MAX_CONDITION, HarmonicStepper
from vibrogyro_ros.core.control.measured import MeasuredController
from vibrogyro_ros.core.gaussian import NormalStream, draw_normal
from vibrogyro_ros.core.params import ResonatorParams

#: Samples per interval up to which the products with Ē are complex gemv calls.
_SMALL_INTERVAL = 128


class IntervalBatch:
    """The precomputed operators of one (parameters, Ωz, N) and the interval loop over them."""

    def __init__(self, stepper: HarmonicStepper, p: ResonatorParams, wz: float, n: int) -> None:
        self.p, self.wz, self.n = p, wz, n
        self.dt = dt = stepper.dt
        powers = stepper.powers(p, wz, n)  # (4n, 4): e^{A j dt}, j = 1..n
        self.powers_t = np.ascontiguousarray(powers.T)  # (4, 4n)
        # Σ_j Ē_j P_j: a complex gemv while it is small; above, as a real (16, n) @ (n, 2)
        # product of Ē's real pairs: a complex gemv of 320 × 16 already runs on OpenBLAS's
        # thread pool, which costs milliseconds a call on a loaded machine
        self.small = n <= _SMALL_INTERVAL
        self.powers_c = powers.reshape(n, 16).astype(np.complex128)
        self.powers_rows = np.ascontiguousarray(powers.reshape(n, 16).T)
        self.last = tuple(powers[-4:].reshape(-1).tolist())  # e^{A n dt}, row major
        self.steps = dt * np.arange(1, n + 1, dtype=np.float64)
        self.minus_i_steps = -1j * self.steps
        self.noise_op: FloatArray | None = None
        if stepper.thermal is not None and stepper.rng is not None and (p.c_xx or p.c_yy):
            self.noise_op = np.ascontiguousarray(stepper.noise_operator(p, wz, n))
        self.rng = stepper.rng
        # M = S − ω² I + iω D without the ω terms: the 2×2 of the particular solution
        self.s00 = p.k_xx - wz * wz
        self.s11 = p.k_yy - wz * wz
        self.k_xy = p.k_xy
        self.c_xx, self.c_yy = p.c_xx, p.c_yy
        self.d01 = p.c_xy - 2.0 * wz
        self.d10 = p.c_xy + 2.0 * wz
        # the compiled loop's operands (kernel): e^{A j dt} as (n, 4, 4), its constants
        self.powers3 = np.ascontiguousarray(powers.reshape(n, 4, 4))
        self.consts: FloatArray | None = None  # made on the first compiled run
        self.no_noise = np.zeros((0, n, 4))

    def run(
        self,
        controller: Controller,
        state0: FloatArray,
        count: int,
        out_state: FloatArray,
        out_force: FloatArray,
    ) -> tuple[FloatArray, HeldSeries]:
        """Up to ``count`` intervals from ``state0``, the controller updated after each.

        The states and forces of the ``k ≤ count`` intervals done (fewer where the stepper
        stops) go to the first ``k N`` rows of ``out_state`` ``(≥ count N, 4)`` and
        ``out_force`` ``(≥ count N, 2)`` (C-contiguous); returns their loop-state rows
        ``(k, len(LOOP_STATES))`` and held forces. With numba the loop is the compiled one
        (:mod:`~vibrogyro_ros.core.control.kernel`), the thermal draws of a ``Generator``
        or a :class:`NormalStream` made for the block at once.
        """
        n, dt = self.n, self.dt
        steps, msteps, last = self.steps, self.minus_i_steps, self.last
        small, powers_c, rows16 = self.small, self.powers_c, self.powers_rows
        s00, s11, kxy, cxx, cyy, d01, d10 = (
            self.s00, self.s11, self.k_xy, self.c_xx, self.c_yy, self.d01, self.d10,
        )  # fmt: skip
        noise_op, rng = self.noise_op, self.rng
        # a MeasuredController's pick-off errors, which the compiled loop adds as its
        # update_amplitudes does; another controller that corrects its amplitudes (a loop of
        # its own would skip that) and a condition limit that is not a float (a test's
        # stand-in) need the Python loop
        errors = controller.pending(count) if isinstance(controller, MeasuredController) else None
        if errors is not None and errors.shape[0] < count:
            raise ValueError(f"errors: {errors.shape[0]} intervals for {count} updates")
        own = isinstance(controller, MeasuredController) or not getattr(
            controller, "corrects_amplitudes", False
        )
        compiled = isinstance(MAX_CONDITION, float) and own and kernel.available()
        # The block's thermal draws are made at once (the same numbers as interval by
        # interval: a deterministic function of the stream, in sample order); if the loop
        # stops early, the unused ones go back (a Generator rewound and only the used draws
        # re-made, a NormalStream's put back). A NormalStream's are drawn ahead only for
        # the compiled loop: the numpy path keeps drawing it interval by interval.
        pre: FloatArray | None = None
        rewind: Mapping[str, Any] = {}
        draws: FloatArray | None = None
        if noise_op is not None and (
            isinstance(rng, np.random.Generator) or (compiled and isinstance(rng, NormalStream))
        ):
            assert rng is not None
            if isinstance(rng, np.random.Generator):
                rewind = rng.bit_generator.state
            draws = draw_normal(rng, (count * n, 4)).reshape(count, 4 * n)
            pre = (draws @ noise_op.T).reshape(count, n, 4)
        if compiled and (noise_op is None or pre is not None):
            return self._run_compiled(
                controller, state0, count, out_state, out_force, pre, rewind, errors, draws
            )
        if pre is not None:
            pre_end = pre[:, -1, :].tolist()  # the Python loop's end states, as floats
        t_end = float(steps[-1])
        x0, x1, x2, x3 = (float(v) for v in state0)
        held_all: list[HeldForces] = []
        rows: list[list[float]] = []
        hs: list[tuple[float, float, float, float]] = []
        amps: list[tuple[complex, ...]] = []
        noises: list[FloatArray] = []
        starts: list[complex] = []
        ebars = np.empty((count, n), dtype=np.complex128)
        update = controller.update_amplitudes
        whole = controller.whole
        inv_n = 1.0 / n
        exp, empty = np.exp, np.empty
        for idx in range(count):
            held = controller.held
            w, th0, ux, uy = held.omega, held.theta0, held.ux, held.uy
            iw = 1j * w
            w2 = w * w
            m00 = s00 - w2 + iw * cxx
            m01 = kxy + iw * d01
            m10 = kxy + iw * d10
            m11 = s11 - w2 + iw * cyy
            det = m00 * m11 - m01 * m10
            size = max(abs(m00), abs(m01), abs(m10), abs(m11))
            if not abs(det) * MAX_CONDITION > size * size:
                break
            rx = (m11 * ux - m01 * uy) / det
            ry = (m00 * uy - m10 * ux) / det
            a0, a1, a2, a3 = rx, ry, iw * rx, iw * ry
            c0 = cmath.exp(1j * th0)
            h0 = x0 - (c0 * a0).real
            h1 = x1 - (c0 * a1).real
            h2 = x2 - (c0 * a2).real
            h3 = x3 - (c0 * a3).real
            ebar = exp(w * msteps, out=ebars[idx])  # Ē_j = e^{−iωj dt}
            if small:
                b = (ebar @ powers_c).tolist()
            else:
                pairs = ebar.view(np.float64).reshape(n, 2)
                b = (rows16 @ pairs).view(np.complex128).ravel().tolist()
            # Σ_j Ē_j² (geometric), by the sum where the ratio is near 1
            z = cmath.exp(-2j * w * dt)
            g2 = z * (1.0 - z**n) / (1.0 - z) if abs(1.0 - z) > 1e-3 else complex(ebar @ ebar)
            cb = c0.conjugate()
            half = 0.5 * cb * cb * g2
            s0 = 0.5 * n * a0 + half * a0.conjugate()
            s1 = 0.5 * n * a1 + half * a1.conjugate()
            s2 = 0.5 * n * a2 + half * a2.conjugate()
            s3 = 0.5 * n * a3 + half * a3.conjugate()
            s0 += cb * (b[0] * h0 + b[1] * h1 + b[2] * h2 + b[3] * h3)
            s1 += cb * (b[4] * h0 + b[5] * h1 + b[6] * h2 + b[7] * h3)
            s2 += cb * (b[8] * h0 + b[9] * h1 + b[10] * h2 + b[11] * h3)
            s3 += cb * (b[12] * h0 + b[13] * h1 + b[14] * h2 + b[15] * h3)
            cn = cmath.exp(1j * (th0 + w * t_end))
            e0 = (cn * a0).real + last[0] * h0 + last[1] * h1 + last[2] * h2 + last[3] * h3
            e1 = (cn * a1).real + last[4] * h0 + last[5] * h1 + last[6] * h2 + last[7] * h3
            e2 = (cn * a2).real + last[8] * h0 + last[9] * h1 + last[10] * h2 + last[11] * h3
            e3 = (cn * a3).real + last[12] * h0 + last[13] * h1 + last[14] * h2 + last[15] * h3
            if noise_op is not None and rng is not None:
                if pre is not None:
                    nu = pre[idx]
                    f0, f1, f2, f3 = pre_end[idx]
                else:
                    nu = (noise_op @ draw_normal(rng, (n, 4)).reshape(-1)).reshape(n, 4)
                    f0, f1, f2, f3 = nu[-1].tolist()
                v = ebar @ nu if small else (nu.T @ pairs).view(np.complex128).ravel()
                v0, v1, v2, v3 = v.tolist()
                s0 += cb * v0
                s1 += cb * v1
                s2 += cb * v2
                s3 += cb * v3
                e0 += f0
                e1 += f1
                e2 += f2
                e3 += f3
                if pre is None:
                    noises.append(nu)
            # the demodulation of demod.demodulate: inertial velocities at the rate estimate
            inv = 1.0 / w
            rate = whole.rate if whole is not None else 0.0
            zx = (s0 - 1j * inv * (s2 - rate * s1)) * inv_n
            zy = (s1 - 1j * inv * (s3 + rate * s0)) * inv_n
            held_all.append(held)
            starts.append(c0)
            hs.append((h0, h1, h2, h3))
            amps.append((a0, a1, a2, a3, ux, uy))
            rows.append(update(zx, zy))
            x0, x1, x2, x3 = e0, e1, e2, e3
        k = len(rows)
        self._rewind(pre, k, count, rewind, draws)
        table = np.array(rows, dtype=np.float64).reshape(k, len(LOOP_STATES))
        if k == 0:
            return table, HeldSeries.of(held_all)
        # the carrier c_j = c_0 E_j from the update's own Ē (no second exponential); the
        # samples Re[c_j a] + P_j h written in place: on a block of 3e4 samples the
        # temporaries of the (k, N, 6) complex product cost more than the arithmetic
        carrier = np.conjugate(ebars[:k]) * np.array(starts)[:, None]  # (k, n)
        cr, ci = carrier.real, carrier.imag
        a = np.array(amps)
        ar, ai = a.real, a.imag
        st = out_state[: k * n].reshape(k, n, 4)
        fo = out_force[: k * n].reshape(k, n, 2)
        # numpy's own loop, not BLAS: a BLAS gemm of this shape may wake its thread pool,
        # which costs milliseconds on a loaded machine (seen at 320 samples an interval)
        np.einsum("km,mj->kj", np.array(hs), self.powers_t, out=st.reshape(k, 4 * n))
        if pre is not None:
            st += pre[:k]
        elif noises:
            st += np.stack(noises)
        re, im = empty((k, n)), empty((k, n))
        for col in range(6):
            np.multiply(cr, ar[:, col, None], out=re)
            np.multiply(ci, ai[:, col, None], out=im)
            if col < 4:
                st[:, :, col] += re
                st[:, :, col] -= im
            else:
                np.subtract(re, im, out=fo[:, :, col - 4])
        return table, HeldSeries.of(held_all)

    def _rewind(
        self,
        pre: FloatArray | None,
        k: int,
        count: int,
        rewind: Mapping[str, Any],
        draws: FloatArray | None = None,
    ) -> None:
        """After a batch stopped at ``k < count``: the stream as if only ``k`` were drawn.

        ``draws`` (``(count, 4N)``, what a :class:`NormalStream` handed out) has its unused
        rows put back.
        """
        rng = self.rng
        if pre is None or k >= count:
            return
        if isinstance(rng, np.random.Generator):
            rng.bit_generator.state = rewind
            if k:
                draw_normal(rng, (k * self.n, 4))
        elif isinstance(rng, NormalStream) and draws is not None:
            rng.put_back(draws[k:])

    def _run_compiled(
        self,
        controller: Controller,
        state0: FloatArray,
        count: int,
        out_state: FloatArray,
        out_force: FloatArray,
        pre: FloatArray | None,
        rewind: Mapping[str, Any],
        errors: FloatArray | None = None,
        draws: FloatArray | None = None,
    ) -> tuple[FloatArray, HeldSeries]:
        """:meth:`run` by the compiled loop: the controller packed, run, unpacked.

        ``errors`` (a :class:`MeasuredController`'s :meth:`~MeasuredController.pending`)
        are demodulated into the amplitudes, the controller advanced by the updates done.
        """
        cl = kernel.compiled()
        assert cl is not None
        g = self.consts
        if g is None:
            g = self.consts = np.zeros(cl.N_CONST)
            g[cl.G_S00 : cl.G_DT + 1] = (
                self.s00, self.s11, self.k_xy, self.c_xx, self.c_yy, self.d01, self.d10,
                MAX_CONDITION, self.dt,
            )  # fmt: skip
        s = cl.pack(controller, g)
        rows = np.empty((count, len(LOOP_STATES)))
        held = np.empty((count, 6))
        x0 = np.ascontiguousarray(state0, dtype=np.float64)
        noise = self.no_noise if pre is None else pre
        read = self.no_noise if errors is None else errors[:count]
        k = cl.run(
            s, g, x0, count, self.powers3, self.steps, noise, read, out_state, out_force,
            rows, held,
        )  # fmt: skip
        cl.unpack(controller, s)
        if errors is not None and isinstance(controller, MeasuredController):
            controller.advance(k)
        self._rewind(pre, k, count, rewind, draws)
        return rows[:k], HeldSeries(held[:k])
