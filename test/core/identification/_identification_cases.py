"""Shared cases of the identification tests: the paper's test set-up and closed-form steady states.

The steady state is an independent 2x2 complex solve of ``(K − ω²I + iωε I) X = F``, not the
code under test.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from vibrogyro_ros.core import identification as ident
from vibrogyro_ros.core.params import Drive, ResonatorParams

EPS, F, PERIODS = 2.0, 1.0, 30


def paper_state(h: float, omega: float) -> np.ndarray:
    params = ResonatorParams.identification(h=h, omega_n_sq=10.45, k_xy=0.5, eps=EPS)
    run = ident.simulate_forced(
        params, drive=Drive.identification(omega=omega, f=F), periods=PERIODS
    )
    assert run.t[-1] == pytest.approx(PERIODS * 2 * math.pi / omega, rel=1e-14)
    return run.state[-1]


def steady_amplitudes(
    *, k_xx: float, k_yy: float, k_xy: float, eps: float, f: float, omega: float
) -> np.ndarray:
    """Independent closed-form steady state: x(t) = Re(X e^{iωt}) for the drive f sin ωt."""
    M = np.array(
        [[k_xx - omega**2 + 1j * omega * eps, k_xy], [k_xy, k_yy - omega**2 + 1j * omega * eps]]
    )
    return np.linalg.solve(M, np.array([-1j * f, -1j * f]))


def steady_state_at(X: np.ndarray, omega: float, t: float) -> np.ndarray:
    z = X * np.exp(1j * omega * t)
    return np.array([z[0].real, z[1].real, (1j * omega * z[0]).real, (1j * omega * z[1]).real])
