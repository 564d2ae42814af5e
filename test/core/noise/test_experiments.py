"""Experiments (core/noise/experiments.py) against closed forms.

The forced limits with the ADC counted as white noise, drive amplitude noise cancelling in the
forced ratio, eq. (4) with a detuned drive for an uncompensated temperature (offset and ramp).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from vibrogyro_ros.core.allan import overlapping_adev
from vibrogyro_ros.core.limits import allan_ratio, forced_crb_arw
from vibrogyro_ros.core.noise import (
    DriveNoise,
    ForcedExperiment,
    NoiseConfig,
    PickoffNoise,
    Quantizer,
    TemperatureModel,
    run_forced,
)
from vibrogyro_ros.core.params import ResonatorParams

WN = 2.0 * math.pi


def test_forced_limits_count_the_adc_as_white_noise_of_lsb_squared_over_12() -> None:
    # Rounding to a position LSB q adds (Widrow, above) a white error of variance q²/12 per
    # sample, i.e. the two-sided density q·sqrt(dt/12) (per-sample σ = n/√dt); alone it is
    # the pick-off noise of the forced Cramér–Rao bound. Every input written out here: dt
    # from the period and samples per period, the drive amplitude lowered by the Coriolis
    # back-reaction 1/(1 + (2Ωz/ε)²) (exact to ~1e-9 at this rate).
    eps, spp, amp, rate = WN / 50.0, 16, 0.7, 0.02 * WN / 50.0
    exp = ForcedExperiment(
        params=ResonatorParams.isotropic(omega_n=WN, eps=eps),
        amplitude=amp,
        rate=rate,
        samples_per_period=spp,
        periods=100,
    )
    dt = 2.0 * math.pi / WN / spp
    a_y = amp / (1.0 + (2.0 * rate / eps) ** 2)
    lsb = 1e-6
    # a velocity LSB does not enter: the forced estimator reads the positions only
    adc = NoiseConfig(adc=Quantizer(position_lsb=lsb, velocity_lsb=1e-3))
    got = exp.limits(adc)
    n_q = lsb * math.sqrt(dt / 12.0)
    want = forced_crb_arw(omega_n=WN, eps=eps, amplitude=a_y, position_density=n_q, rate=rate)
    assert got["crb_arw"] == pytest.approx(want, rel=1e-6, abs=0.0)
    # (and at this small rate, the closed form ε n/(√2 A) of limits.py's docstring)
    assert got["crb_arw"] == pytest.approx(eps * n_q / (math.sqrt(2.0) * a_y), rel=2e-3, abs=0.0)
    assert got["thermal_arw"] == 0.0
    assert got["total_arw"] == pytest.approx(want, rel=1e-6, abs=0.0)
    # with a pick-off density beside it, the two add in quadrature on both axes
    n_p = 3.0 * n_q
    both = NoiseConfig(pickoff=PickoffNoise(position_density=n_p), adc=Quantizer(position_lsb=lsb))
    n_xy = math.sqrt(n_p**2 + n_q**2)
    want = forced_crb_arw(omega_n=WN, eps=eps, amplitude=a_y, position_density=n_xy, rate=rate)
    assert exp.limits(both)["crb_arw"] == pytest.approx(want, rel=1e-6, abs=0.0)


def test_drive_amplitude_noise_cancels_in_the_forced_ratio() -> None:
    # X/Y = R(Ωz) does not depend on the drive: an amplitude noise α moves Y through the lag
    # L = 1/(1 + sT), T = 2/ε, and X through L twice (Coriolis force ∝ Y, then the x lag),
    # so the rate error is Ωz (L² − L) α = −Ωz T d/dt(L² α). For τ ≫ T its Allan deviation
    # is Ωz n_α √(3T/4) / τ (three independent samples of L²α, variance n_α²/(4T)): a slope
    # of −1, far below the white level Ωz n_α/√τ of a naive rate-proportional model.
    eps = WN / 40.0
    tc = 2.0 / eps
    exp = ForcedExperiment(
        params=ResonatorParams.isotropic(omega_n=WN, eps=eps),
        amplitude=1.0,
        rate=0.05 * eps,
        samples_per_period=8,
        periods=8000,
    )
    n_alpha = 1e-2
    noise = NoiseConfig(drive=DriveNoise(amplitude_density=n_alpha, hold=16))
    est = run_forced(exp, noise, np.random.default_rng(4))
    res = overlapping_adev(est.rate, tau0=exp.output_step * exp.dt)
    theory = exp.rate * n_alpha * math.sqrt(0.75 * tc) / res.tau
    ratio = allan_ratio(res, theory, min_spans=20.0, tau_min=8.0 * tc)
    assert 0.75 < ratio < 1.25
    long = (res.tau >= 8.0 * tc) & (res.tau <= res.tau[-1] / 20.0)
    assert np.all(res.adev[long] < 0.2 * exp.rate * n_alpha / np.sqrt(res.tau[long]))


def test_uncompensated_temperature_gives_the_detuning_scale_factor() -> None:
    # The instrument drives at the nominal ωn and inverts (4) with the nominal ε; at T the
    # resonator has ωn' and ε'. From (4) at small Ωz: Ω̂/Ω = ε ω / |Δ' + i ε' ω|,
    # Δ' = ωn'² − ω².
    eps = WN / 50.0
    tm = TemperatureModel(reference_temperature=300.0, omega_n_coefficient=-30e-6,
                          eps_coefficient=3e-3)  # fmt: skip
    exp = ForcedExperiment(
        params=ResonatorParams.isotropic(omega_n=WN, eps=eps),
        amplitude=1.0,
        rate=1e-3 * eps,
        samples_per_period=16,
        periods=600,
    )
    for temp in (300.0, 340.0, 400.0):
        noise = NoiseConfig(temperature=temp, temperature_model=tm)
        est = run_forced(exp, noise, np.random.default_rng(0))
        fw, fe = tm.factors(temp)
        delta = (WN * fw) ** 2 - WN**2
        predicted = eps * WN / abs(complex(delta, eps * fe * WN))
        assert float(np.mean(est.rate[-50:])) / exp.rate == pytest.approx(predicted, rel=1e-4)


def test_temperature_ramp_follows_the_detuning_scale_factor() -> None:
    # A temperature input T(t) = T0 + r t, slow against the envelope time 2/ε: the estimate
    # follows the quasi-static Ω̂/Ω = ε ω / |Δ'(T(t)) + i ε'(T(t)) ω| of eq. (4) (an
    # exaggerated a_ω so that the detuning reaches 2δω/ε ≈ 1 over the run).
    eps = WN / 50.0
    tm = TemperatureModel(reference_temperature=300.0, omega_n_coefficient=-1e-3,
                          eps_coefficient=2e-3)  # fmt: skip
    exp = ForcedExperiment(
        params=ResonatorParams.isotropic(omega_n=WN, eps=eps),
        amplitude=1.0,
        rate=1e-3 * eps,
        samples_per_period=8,
        periods=4000,
    )
    ramp = 0.0025  # K/s: 10 K over the run
    noise = NoiseConfig(
        temperature=300.0, temperature_model=tm, temperature_ramp=ramp, temperature_hold=64
    )
    est = run_forced(exp, noise, np.random.default_rng(0))
    fw = 1.0 - 1e-3 * ramp * est.t
    fe = 1.0 + 2e-3 * ramp * est.t
    predicted = eps * WN / np.abs((WN * fw) ** 2 - WN**2 + 1j * eps * fe * WN)
    late = est.t > 100.0
    assert float(predicted[-1]) < 0.75  # the scale factor moved a lot
    # Measured 4.5e-3: the envelope's lag 2/ε behind the quasi-static value (∝ the ramp).
    assert np.max(np.abs(est.rate[late] / exp.rate - predicted[late])) < 0.01
