"""Thermomechanical noise: equipartition for any step (no √dt trap), both noisy paths."""

from __future__ import annotations

import math

import numpy as np
import pytest

from vibrogyro_ros.core.params import BOLTZMANN, ResonatorParams, ThermalNoise
from vibrogyro_ros.core.propagator import Propagator

# k_B T / m = 1 (m²/s²): equipartition then reads <x²> = 1/k, <v²> = 1.
UNIT = ThermalNoise(temperature=1.0 / BOLTZMANN, mass=1.0)


def _stationary_moments(prop: Propagator, *, seconds: float, settle: float):
    n_settle = int(settle / prop.dt)
    prop.step(np.zeros(n_settle))
    blk = prop.step(np.zeros(int(seconds / prop.dt)))
    return np.mean(blk.state**2, axis=0), blk


@pytest.mark.parametrize("spp", [8, 64])
def test_isotropic_equipartition_for_coarse_and_fine_steps(spp):
    wn = 2 * math.pi
    eps = wn / 20  # Q = 20: correlation time 2/ε ≈ 6 s
    p = ResonatorParams.isotropic(omega_n=wn, eps=eps)
    prop = Propagator(p, dt=1 / spp, thermal=UNIT, rng=np.random.default_rng(11 + spp))
    assert prop.path == "complex"
    m2, _ = _stationary_moments(prop, seconds=20000.0, settle=100.0)
    # ~3000 correlation times: the variance estimate has ~2.6 % scatter; 10 % is > 3.5 σ.
    assert m2[0] * wn**2 == pytest.approx(1.0, rel=0.1)
    assert m2[1] * wn**2 == pytest.approx(1.0, rel=0.1)
    assert m2[2] == pytest.approx(1.0, rel=0.1)
    assert m2[3] == pytest.approx(1.0, rel=0.1)


def test_rotating_case_equipartition_includes_centrifugal_softening():
    # In the case frame the stiffness is ωn² − Ωz² (eq. 1), the Coriolis term does no work:
    # <x²> = (k_B T/m)/(ωn² − Ωz²), <ẋ²> = k_B T/m. The complex path draws the circular
    # noise in the case frame directly; this holds only if that is the same law.
    wn = 2 * math.pi
    rate = 0.4 * wn
    p = ResonatorParams.isotropic(omega_n=wn, eps=wn / 20)
    prop = Propagator(p, dt=1 / 16, omega_z0=rate, thermal=UNIT, rng=np.random.default_rng(5))
    assert prop.path == "complex"
    prop.step(np.full(1600, rate))
    blk = prop.step(np.full(320000, rate))
    m2 = np.mean(blk.state**2, axis=0)
    soft = wn**2 - rate**2
    assert m2[0] * soft == pytest.approx(1.0, rel=0.1)
    assert m2[1] * soft == pytest.approx(1.0, rel=0.1)
    assert m2[2] == pytest.approx(1.0, rel=0.1)
    assert m2[3] == pytest.approx(1.0, rel=0.1)


def test_noise_enters_once_per_sample_when_steps_are_split():
    # Same seed, same normals: a run forced to sub-steps (tiny rtol) must agree with the
    # one-step-per-sample run to the Magnus accuracy, noise included.
    wn = 2 * math.pi
    p = ResonatorParams.isotropic(omega_n=wn, eps=0.2)
    w = 0.03 * wn * np.sin(0.05 * np.arange(1, 4001) / 32)

    def run(rtol):
        rng = np.random.default_rng(9)
        prop = Propagator(p, dt=1 / 32, thermal=UNIT, rng=rng, rtol=rtol, state0=(0.1, 0, 0, 0))
        subs = prop.solver.substeps(scale=wn**2 * 0.2 * float(np.max(np.abs(np.diff(w)))) * 32)
        return prop.step(w).state, subs

    coarse, sub_a = run(1e-9)
    fine, sub_b = run(1e-30)
    assert sub_a == 1 and sub_b > 1
    scale = float(np.max(np.abs(coarse)))
    assert 1e-16 < np.max(np.abs(fine - coarse)) / scale < 1e-9


def test_anisotropic_equipartition_general_path():
    wn = 2 * math.pi
    p = ResonatorParams(k_xx=wn**2 * 1.2, k_yy=wn**2 * 0.8, c_xx=0.4, c_yy=0.2)
    prop = Propagator(p, dt=1 / 32, thermal=UNIT, rng=np.random.default_rng(3))
    assert prop.path == "general"
    m2, blk = _stationary_moments(prop, seconds=20000.0, settle=100.0)
    assert m2[0] * p.k_xx == pytest.approx(1.0, rel=0.1)
    assert m2[1] * p.k_yy == pytest.approx(1.0, rel=0.1)
    assert m2[2] == pytest.approx(1.0, rel=0.1)
    assert m2[3] == pytest.approx(1.0, rel=0.1)
    # Uncoupled axes: x and y uncorrelated.
    corr = np.corrcoef(blk.state[:, 0], blk.state[:, 1])[0, 1]
    assert abs(corr) < 0.05


def test_noise_is_reproducible_from_the_seed_and_block_split_invariant():
    p = ResonatorParams.isotropic(omega_n=2 * math.pi, eps=0.3)

    def run(splits):
        prop = Propagator(p, dt=1 / 32, thermal=UNIT, rng=np.random.default_rng(7))
        return np.vstack([prop.step(np.zeros(k)).state for k in splits])

    whole = run([2000])
    assert np.array_equal(whole, run([2000]))
    assert np.max(np.abs(run([700, 1, 1299]) - whole)) < 1e-12


def test_undamped_resonator_is_noise_free_and_noise_needs_an_rng():
    p = ResonatorParams.isotropic(omega_n=2 * math.pi)
    prop = Propagator(p, dt=1 / 32, state0=(1, 0, 0, 0), thermal=UNIT, rng=np.random.default_rng(1))
    quiet = Propagator(p, dt=1 / 32, state0=(1, 0, 0, 0))
    assert np.array_equal(prop.step(np.zeros(100)).state, quiet.step(np.zeros(100)).state)
    with pytest.raises(ValueError, match="^rng:"):
        Propagator(ResonatorParams.isotropic(omega_n=1.0, eps=0.1), dt=0.1, thermal=UNIT)


@pytest.mark.parametrize(
    ("field", "kw"),
    [
        ("temperature", {"temperature": -1.0, "mass": 1.0}),
        ("mass", {"temperature": 300.0, "mass": 0.0}),
    ],
)
def test_thermal_noise_validation_names_the_field(field, kw):
    with pytest.raises(ValueError, match=f"^{field}:"):
        ThermalNoise(**kw)
