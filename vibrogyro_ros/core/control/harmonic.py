"""Exact propagation of one control interval by its particular and homogeneous parts.

Over an interval with constant parameters and constant Ωz (no Ωx, Ωy, W), eq. (1) is
``r̈ + D ṙ + S r = Re[U e^{i(θ0 + ωτ)}]`` with ``D = C + 2Ωz [[0, −1], [1, 0]]`` and
``S = K − Ωz² I``. Its solution is exactly

    q(τ) = q_p(τ) + e^{Aτ} (q(0) − q_p(0)),   q_p = Re[(R, iωR) e^{i(θ0 + ωτ)}],
    (S − ω² I + iω D) R = U

(A the 4×4 system matrix), plus with thermal noise the response to each step's exact
increment (drawn as the general path draws it, four normals a sample in sample order):
the same solution the general path computes from the
exponential of the drive-augmented system, at a fraction of the cost per interval. The
powers ``e^{A j dt}``, ``j = 1..N``, are cached per (parameters, Ωz, N); the 2×2 complex
solve is done by Cramer's rule. :meth:`HarmonicStepper.step` returns ``None`` where it does
not apply (varying Ωz, base extras, a near-singular ``S − ω² I + iωD``: an undamped
resonance), and the caller uses the general path.
"""

from __future__ import annotations

import numpy as np

from vibrogyro_ros.core.arrays import ComplexArray, FloatArray
from vibrogyro_ros.core.control.forces import HeldForces
from vibrogyro_ros.core.gaussian import NormalSource, draw_normal
from vibrogyro_ros.core.params import ResonatorParams, ThermalNoise
from vibrogyro_ros.core.propagator import expm_batched, noise_covariance
from vibrogyro_ros.core.propagator.covariance import sqrt_psd

#: Largest condition (|M|²/|det M|) of the 2×2 solve accepted before falling back.
MAX_CONDITION = 1e10


class HarmonicStepper:
    """Interval propagator for held sinusoidal forces at constant Ωz (see module)."""

    def __init__(
        self, dt: float, *, thermal: ThermalNoise | None = None, rng: NormalSource | None = None
    ) -> None:
        if thermal is not None and rng is None:
            raise ValueError("rng: a numpy.random.Generator is required with thermal noise")
        self.dt = dt
        self.thermal = thermal
        self.rng = rng
        # a few (parameters, Ωz, n) each: a closed loop cut into blocks alternates the two
        # pieces of the interval across a block boundary with its whole intervals
        self._powers: dict[tuple[ResonatorParams, float, int], FloatArray] = {}
        self._noise_ops: dict[tuple[ResonatorParams, float, int], FloatArray] = {}
        self._steps: FloatArray = np.empty(0)

    def _noise_operator(self, p: ResonatorParams, wz: float, n: int) -> FloatArray:
        """``(4n, 4n)`` map from the interval's white draws to its thermal response (cached).

        Step ``i``'s increment is ``L w_i`` (``L`` the root of the exact covariance of the
        thermal force over a step, as the general path draws it); sample ``j`` holds
        ``Σ_{i≤j} e^{A(j−i)dt} L w_i``: a lower block-Toeplitz operator.
        """
        key = (p, wz, n)
        op_cached = self._noise_ops.get(key)
        if op_cached is None:
            assert self.thermal is not None
            s, d = _stiffness_damping(p, wz)
            a = np.zeros((4, 4))
            a[0, 2] = a[1, 3] = 1.0
            a[2:, :2] = -s
            a[2:, 2:] = -d
            b = np.zeros((4, 2))
            b[2, 0] = b[3, 1] = 1.0
            damping = np.array([[p.c_xx, p.c_xy], [p.c_xy, p.c_yy]])
            density = self.thermal.two_sided_density(1.0) * damping
            scale = np.array([p.omega_max, p.omega_max, 1.0, 1.0])
            root = sqrt_psd(noise_covariance(a, b, density, self.dt, scale=scale)).real
            powers = self._powers_for(p, wz, n).reshape(n, 4, 4)
            blocks = np.concatenate((np.eye(4)[None], powers[:-1]), axis=0) @ root
            op = np.zeros((n, 4, n, 4))
            for j in range(n):
                op[j, :, : j + 1, :] = np.moveaxis(blocks[j::-1], 0, 1)
            op_cached = _keep(self._noise_ops, key, op.reshape(4 * n, 4 * n))
        return op_cached

    def powers(self, p: ResonatorParams, wz: float, n: int) -> FloatArray:
        """``e^{A j dt}`` for ``j = 1..n`` stacked as ``(4n, 4)`` (cached; do not modify)."""
        return self._powers_for(p, wz, n)

    def noise_operator(self, p: ResonatorParams, wz: float, n: int) -> FloatArray:
        """The ``(4n, 4n)`` thermal-response operator of an interval (cached; needs ``thermal``)."""
        return self._noise_operator(p, wz, n)

    def _powers_for(self, p: ResonatorParams, wz: float, n: int) -> FloatArray:
        """``e^{A j dt}`` for ``j = 1..n`` stacked as ``(4n, 4)`` (cached)."""
        key = (p, wz, n)
        cached = self._powers.get(key)
        if cached is None:
            s, d = _stiffness_damping(p, wz)
            a = np.zeros((1, 4, 4))
            a[0, 0, 2] = a[0, 1, 3] = 1.0
            a[0, 2:, :2] = -s
            a[0, 2:, 2:] = -d
            scale = np.array([p.omega_max, p.omega_max, 1.0, 1.0])
            step = expm_batched(a * self.dt, scale=scale)[0]
            powers = np.empty((n, 4, 4))
            powers[0] = step
            for j in range(1, n):
                powers[j] = step @ powers[j - 1]
            cached = _keep(self._powers, key, powers.reshape(4 * n, 4))
        return cached

    def step(
        self,
        p: ResonatorParams,
        *,
        omega_z: float,
        state0: FloatArray,
        held: HeldForces,
        n: int,
    ) -> tuple[FloatArray, FloatArray, ComplexArray] | None:
        """States ``(n, 4)``, forces ``(n, 2)`` and the carrier ``e^{iθ_j}`` at the samples.

        ``None`` where the stepper does not apply (see the module docstring).
        """
        if p.has_base_extras:
            return None
        w, wz = held.omega, omega_z
        w2, iw = w * w, 1j * w
        # M = S − ω² I + iω D, entry by entry (a 2×2 in Python beats numpy's overheads)
        m00 = p.k_xx - wz * wz - w2 + iw * p.c_xx
        m01 = p.k_xy + iw * (p.c_xy - 2.0 * wz)
        m10 = p.k_xy + iw * (p.c_xy + 2.0 * wz)
        m11 = p.k_yy - wz * wz - w2 + iw * p.c_yy
        det = m00 * m11 - m01 * m10
        size = max(abs(m00), abs(m01), abs(m10), abs(m11))
        if not abs(det) * MAX_CONDITION > size * size:
            return None
        ux, uy = held.ux, held.uy
        rx = (m11 * ux - m01 * uy) / det
        ry = (m00 * uy - m10 * ux) / det
        amp = np.array([rx, ry, iw * rx, iw * ry, ux, uy])
        if self._steps.shape[0] != n:
            self._steps = self.dt * np.arange(1, n + 1, dtype=np.float64)
        carrier = np.exp(1j * (held.theta0 + w * self._steps))
        # particular solution (4 columns) and forces (2), one outer product
        both = np.multiply.outer(carrier, amp).real
        c0 = complex(np.cos(held.theta0), np.sin(held.theta0))
        start = np.array([(c0 * v).real for v in (rx, ry, iw * rx, iw * ry)])
        hom = (self._powers_for(p, wz, n) @ (state0 - start)).reshape(n, 4)
        states = both[:, :4] + hom
        if self.thermal is not None and self.rng is not None and (p.c_xx or p.c_yy):
            draws = draw_normal(self.rng, (n, 4)).reshape(-1)
            states += (self._noise_operator(p, wz, n) @ draws).reshape(n, 4)
        return states, both[:, 4:], carrier


#: Entries a stepper's caches keep (the oldest goes first).
_CACHED = 4


def _keep(
    cache: dict[tuple[ResonatorParams, float, int], FloatArray],
    key: tuple[ResonatorParams, float, int],
    value: FloatArray,
) -> FloatArray:
    """``value`` stored under ``key``, the oldest entry dropped beyond :data:`_CACHED`."""
    if len(cache) >= _CACHED:
        del cache[next(iter(cache))]
    cache[key] = value
    return value


def _stiffness_damping(p: ResonatorParams, wz: float) -> tuple[FloatArray, FloatArray]:
    """``S = K − Ωz² I`` and ``D = C`` plus the Coriolis terms of eq. (1)."""
    s = np.array([[p.k_xx - wz * wz, p.k_xy], [p.k_xy, p.k_yy - wz * wz]])
    d = np.array([[p.c_xx, p.c_xy - 2.0 * wz], [p.c_xy + 2.0 * wz, p.c_yy]])
    return s, d
