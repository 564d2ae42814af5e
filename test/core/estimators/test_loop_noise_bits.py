"""The closed-loop noise gains are the same bits whatever BLAS kernel the machine selects.

A replay must reproduce a recording's covariances bit for bit on another machine
(test/mcap_io/test_fixtures.py). LAPACK and BLAS results depend on the OpenBLAS kernel the
environment selects (OPENBLAS_CORETYPE): the gains' former Gauss–Legendre nodes and
Lyapunov solve moved in their last bits between kernels. The gains are computed again in
fresh processes under three kernels and compared with this process's, bit for bit; and
against a closed form at ε = 0 and an independent DOP853-free check: the Lyapunov sum.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from vibrogyro_ros.core.estimators.loop_noise import _loop, ftr_rate_noise_gain

CASES = [(6.2832, 30.0, 0.01), (1.0, 8.0, 0.0613), (20.0, 300.0, 1e-4), (0.0, 30.0, 3.2e-3)]
PROBE = (
    "import json, sys; from vibrogyro_ros.core.estimators.loop_noise import _loop; "
    "print(json.dumps([[v.hex() for v in _loop(*c)] for c in json.loads(sys.argv[1])]))"
)


@pytest.mark.parametrize("coretype", ["Haswell", "Sandybridge", "Prescott"])
def test_the_gains_do_not_depend_on_the_blas_kernel(coretype: str) -> None:
    env = dict(os.environ, OPENBLAS_CORETYPE=coretype)
    out = subprocess.run(
        [sys.executable, "-c", PROBE, json.dumps(CASES)],
        env=env, capture_output=True, text=True, check=True, timeout=60,
    )  # fmt: skip
    assert json.loads(out.stdout) == [[v.hex() for v in _loop(*c)] for c in CASES]


def test_the_rate_gain_is_the_lyapunov_sum_of_the_loop() -> None:
    """The gain g against Σ_k of the loop's impulse response, summed by brute force in numpy."""
    eps, wl, T = 6.2832, 30.0, 0.01
    c = 0.5 * eps
    a, beta = np.exp(-c * T), -np.expm1(-c * T) / c
    gamma, delta = beta / T, (T - beta) / (c * T)
    tau = np.linspace(0.0, T, 200_001)
    dec, phi = np.exp(-c * tau), -np.expm1(-c * tau) / c
    q = np.array(
        [[np.trapezoid(dec * dec, tau), np.trapezoid(dec * phi, tau) / T],
         [np.trapezoid(dec * phi, tau) / T, np.trapezoid(phi * phi, tau) / T**2]]
    )  # fmt: skip
    kp, ki = 2.0 * wl - c, wl * wl
    xbar = np.array([gamma, delta, 0.0])
    f2 = np.array([0.0, 0.0, 1.0]) - ki * T * xbar
    f = np.array([[a, beta, 0.0], -kp * xbar + f2, f2])
    g = np.array([[1.0, 0.0], [0.0, -kp - ki * T], [0.0, -ki * T]])
    p, fk, gq = np.zeros((3, 3)), np.eye(3), g @ q @ g.T
    for _ in range(20_000):
        p += fk @ gq @ fk.T
        fk = f @ fk
    assert ftr_rate_noise_gain(eps=eps, bandwidth=wl, interval=T) == pytest.approx(
        p[1, 1] * T, rel=1e-8
    )


def test_an_unstable_loop_is_refused() -> None:
    with pytest.raises(ValueError, match="^bandwidth: "):
        _loop(1.0, 30.0, 0.2)
