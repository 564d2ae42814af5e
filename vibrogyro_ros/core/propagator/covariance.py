"""Discrete-time thermal noise: the exact covariance of white noise over a step, and its root."""

from __future__ import annotations

from functools import lru_cache
from typing import Any

import numpy as np
from numpy.typing import NDArray

from vibrogyro_ros.core.arrays import FloatArray
from vibrogyro_ros.core.propagator.magnus import expm_batched


@lru_cache(maxsize=1)
def _gauss_legendre_16() -> tuple[FloatArray, FloatArray]:
    nodes, weights = np.polynomial.legendre.leggauss(16)
    nodes.setflags(write=False)
    weights.setflags(write=False)
    return nodes, weights


def noise_covariance(
    a: NDArray[Any],
    b: NDArray[Any],
    density: NDArray[Any],
    h: float,
    *,
    scale: NDArray[Any] | None = None,
) -> NDArray[Any]:
    """Exact covariance ``∫₀ʰ e^{Aτ} B S Bᴴ e^{Aᴴτ} dτ`` of white noise integrated over a step.

    This is the discrete-time noise of ``q̇ = A q + B w`` with ``E[w(t) w(s)ᴴ] = S δ(t−s)``:
    drawing it per step (rather than a white sample per step scaled by √dt) is what makes
    the simulated noise right for any step. The smooth integrand is integrated by 16-point
    Gauss–Legendre quadrature (``|A| h`` ≤ about 0.8 here, so the rule is exact to rounding).
    """
    nodes, weights = _gauss_legendre_16()
    tau = 0.5 * h * (nodes + 1.0)
    bsb = b @ density @ b.conj().T
    # All 16 exponentials at once (numpy only: tiny LAPACK calls are slow under a
    # multi-threaded BLAS on a busy machine).
    e = expm_batched(a[None, :, :] * tau[:, None, None], scale=scale)
    terms = np.matmul(np.matmul(e, bsb[None, :, :]), np.conj(np.swapaxes(e, 1, 2)))
    total: NDArray[Any] = np.tensordot(0.5 * h * weights, terms, axes=1)
    sym: NDArray[Any] = 0.5 * (total + total.conj().T)
    return sym


def sqrt_psd(cov: NDArray[Any]) -> NDArray[Any]:
    """A factor ``L`` with ``L Lᴴ = cov`` for a positive semi-definite ``cov``.

    The Cholesky factor where ``cov`` is definite: a continuous function of ``cov``, so
    blocks whose covariances differ a little (a varying Ωz) mix the same draws almost
    alike (eigh's eigenvectors for the x and y axes' near-equal eigenvalues may turn
    freely between such blocks). A singular ``cov`` (an undamped axis) takes eigh's.
    """
    try:
        chol: NDArray[Any] = np.linalg.cholesky(cov)
        return chol
    except np.linalg.LinAlgError:
        vals, vecs = np.linalg.eigh(cov)
        root: NDArray[Any] = vecs * np.sqrt(np.clip(vals, 0.0, None))[None, :]
        return root
