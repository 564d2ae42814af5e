"""Error sources of core/noise.py and the whole-angle imperfections, against closed forms.

Expected values come from definitions and derivations independent of the code under test:
the Allan deviation of white noise of two-sided density n is n/√τ (core/allan.py measures
it); Widrow's LSB²/12; equipartition; the periodic solution of the linear system checked by
propagating it; eq. (4) with a detuned drive; the averaged whole-angle equations of
digest §7 integrated by scipy, and the exact eigenfrequencies of the rotating anisotropic
oscillator for the lock-in.
"""

from __future__ import annotations

import math
import os
import time
from dataclasses import replace

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from vibrogyro_ros.bench.noise import bench
from vibrogyro_ros.core.allan import overlapping_adev
from vibrogyro_ros.core.estimators import FreeEstimatorConfig, FreeOscillationEstimator
from vibrogyro_ros.core.gaussian import NoiseWorker, NormalStream
from vibrogyro_ros.core.limits import adev_white, allan_ratio, forced_crb_arw
from vibrogyro_ros.core.noise import (
    DriveNoise,
    ForcedExperiment,
    NoiseConfig,
    NoiseStreams,
    PickoffNoise,
    Quantizer,
    TemperatureModel,
    add_pickoff_noise,
    drive_perturbations,
    forced_steady_state,
    measure,
    noise_worker,
    quantize,
    run_forced,
    simulate_record,
    thermal_covariance,
)
from vibrogyro_ros.core.params import BOLTZMANN, Drive, ResonatorParams, ThermalNoise
from vibrogyro_ros.core.propagator import Propagator

WN = 2.0 * math.pi


# --- pick-off noise ---------------------------------------------------------------------------


def test_pickoff_density_is_two_sided_allan_convention() -> None:
    # A density n (units/√Hz) sampled every dt: the Allan deviation of the samples is n/√τ
    # at every τ (the same convention as the IEEE ARW N).
    dt = 1e-3
    noise = PickoffNoise(position_density=2e-3, velocity_density=5e-2, y_velocity_density=0.0)
    out = add_pickoff_noise(np.zeros((400_000, 4)), noise, dt=dt, rng=np.random.default_rng(3))
    for col, n in ((0, 2e-3), (1, 2e-3), (2, 5e-2)):
        res = overlapping_adev(out[:, col], tau0=dt)
        assert allan_ratio(res, adev_white(res.tau, arw=n), min_spans=1000) == pytest.approx(
            1.0, abs=0.01
        )
    assert np.all(out[:, 3] == 0.0)  # a channel at density 0 is untouched


def test_pickoff_is_reproducible_from_the_seed_and_keeps_the_input() -> None:
    s = np.arange(40.0).reshape(10, 4)
    noise = PickoffNoise(position_density=1.0)
    a = add_pickoff_noise(s, noise, dt=0.01, rng=np.random.default_rng(5))
    b = add_pickoff_noise(s, noise, dt=0.01, rng=np.random.default_rng(5))
    assert np.array_equal(a, b)
    assert np.array_equal(s, np.arange(40.0).reshape(10, 4))
    assert np.array_equal(a[:, 2:], s[:, 2:])


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"position_density": -1.0}, "position_density"),
        ({"velocity_density": math.nan}, "velocity_density"),
        ({"y_position_density": math.inf}, "y_position_density"),
    ],
)
def test_pickoff_validation_names_the_field(kwargs: dict[str, float], field: str) -> None:
    with pytest.raises(ValueError, match=f"^{field}:"):
        PickoffNoise(**kwargs)


# --- ADC -------------------------------------------------------------------------------------


def test_measure_in_pieces_equals_one_pass() -> None:
    # measure() works in cache-sized row pieces; the draws and the ADC must not notice.
    rng = np.random.default_rng(12)
    s = rng.normal(size=(50_001, 4)) * 1e-3
    cfg = NoiseConfig(
        pickoff=PickoffNoise(position_density=1e-5, velocity_density=2e-5),
        adc=Quantizer(position_lsb=1e-6, velocity_lsb=2e-6, velocity_full_scale=3e-3),
    )
    got = measure(s, cfg, dt=1e-3, rng=np.random.default_rng(4))
    whole = add_pickoff_noise(s, cfg.pickoff, dt=1e-3, rng=np.random.default_rng(4))
    assert np.array_equal(got, quantize(whole, cfg.adc))
    assert np.max(np.abs(got[:, 2:])) <= 3e-3


def test_quantizer_rounds_to_the_grid_and_clips() -> None:
    adc = Quantizer(position_lsb=0.25, velocity_lsb=0.5, position_full_scale=1.0)
    s = np.array([[0.1, 0.13, 0.74, -0.76], [3.0, -3.0, 10.3, -0.2]])
    out = quantize(s, adc)
    assert out.tolist() == [[0.0, 0.25, 0.5, -1.0], [1.0, -1.0, 10.5, -0.0]]


def test_quantization_error_is_widrow_uniform() -> None:
    # A busy signal: error uniform on ±LSB/2, variance LSB²/12 (Widrow).
    rng = np.random.default_rng(1)
    lsb = 1e-3
    s = rng.standard_normal((200_000, 4))
    err = quantize(s, Quantizer(position_lsb=lsb, velocity_lsb=lsb)) - s
    assert float(np.max(np.abs(err))) <= lsb / 2 * (1 + 1e-12)
    assert float(np.var(err)) == pytest.approx(lsb * lsb / 12.0, rel=0.01)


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


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"position_lsb": -1e-3}, "position_lsb"),
        ({"velocity_full_scale": 0.0}, "velocity_full_scale"),
        ({"position_lsb": 2.0, "position_full_scale": 1.0}, "position_lsb"),
    ],
)
def test_quantizer_validation_names_the_field(kwargs: dict[str, float], field: str) -> None:
    with pytest.raises(ValueError, match=f"^{field}:"):
        Quantizer(**kwargs)


# --- drive noise -----------------------------------------------------------------------------


def test_drive_perturbations_have_the_stated_density() -> None:
    # Held values over `hold` samples: their Allan deviation at τ = k·hold·dt is n/√τ.
    dt, hold = 1e-4, 16
    noise = DriveNoise(amplitude_density=3e-3, phase_density=1e-2, hold=hold)
    a, b = drive_perturbations(noise, n_holds=200_000, dt=dt, rng=np.random.default_rng(2))
    for v, n in ((a, 3e-3), (b, 1e-2)):
        res = overlapping_adev(v, tau0=hold * dt)
        assert allan_ratio(res, adev_white(res.tau, arw=n), min_spans=1000) == pytest.approx(
            1.0, abs=0.01
        )


def test_drive_noise_is_applied_as_held_amplitude_and_phase() -> None:
    # The force of the record is f (1 + α_j) sin(ω t + β_j) in hold j, with α, β the first
    # draws of the run's drive stream (NoiseStreams seeded from four words of the rng).
    # Blocks of 10 holds: the first, an eighth of them, must still end on a hold.
    p = ResonatorParams.isotropic(omega_n=WN, eps=0.5)
    dt, hold = 1.0 / 16.0, 32
    noise = NoiseConfig(drive=DriveNoise(amplitude_density=0.02, phase_density=0.05, hold=hold))
    drive = Drive.forced_y(omega=WN, f=2.0, phase=0.3)
    rec = simulate_record(
        p,
        dt=dt,
        omega_z=np.full(10 * hold, 0.1),
        state0=(0.0, 0.0, 0.0, 0.0),
        noise=noise,
        rng=np.random.default_rng(9),
        drive=drive,
        block=10 * hold,
    )
    words = np.random.default_rng(9).bit_generator.random_raw(4).tolist()
    a, b = drive_perturbations(
        noise.drive, n_holds=10, dt=dt, rng=NoiseStreams.from_seed(words).drive
    )
    j = np.arange(10 * hold) // hold
    expected = 2.0 * (1.0 + a[j]) * np.sin(WN * rec.t + 0.3 + b[j])
    assert np.max(np.abs(rec.force[:, 1] - expected)) < 1e-12
    assert np.all(rec.force[:, 0] == 0.0)
    # The state is that of a noise-free drive of amplitude f(1 + α_j) and phase p + β_j in
    # hold j: one plain propagator per hold, each continuing the previous one's state.
    prop = Propagator(p, dt=dt, omega_z0=0.1)
    states = []
    for k in range(10):
        drive_k = Drive.forced_y(omega=WN, f=2.0 * (1.0 + a[k]), phase=0.3 + b[k])
        prop = Propagator(
            p, dt=dt, state0=prop.state, t0=prop.t, omega_z0=0.1, phi0=prop.phi, drive=drive_k
        )
        states.append(prop.step(np.full(hold, 0.1)).state)
    assert np.max(np.abs(rec.state - np.concatenate(states))) < 1e-10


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


# --- temperature -----------------------------------------------------------------------------


def test_temperature_model_moves_omega_n_and_eps_linearly() -> None:
    p = ResonatorParams(k_xx=110.0, k_yy=90.0, k_xy=3.0, c_xx=0.2, c_yy=0.1, c_xy=0.05)
    tm = TemperatureModel(reference_temperature=300.0, omega_n_coefficient=-30e-6,
                          eps_coefficient=2e-3)  # fmt: skip
    q = tm.params_at(p, temperature=350.0)
    assert q.omega_n == pytest.approx(p.omega_n * (1.0 - 30e-6 * 50.0), rel=1e-14)
    # The relative split is kept (every stiffness scales alike).
    split = (q.omega_max - q.omega_min) / q.omega_n
    assert split == pytest.approx((p.omega_max - p.omega_min) / p.omega_n, rel=1e-12)
    for name in ("c_xx", "c_yy", "c_xy"):
        assert getattr(q, name) == pytest.approx(getattr(p, name) * 1.1, rel=1e-14)
    assert tm.params_at(p, temperature=300.0) == p


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"reference_temperature": 0.0}, "reference_temperature"),
        ({"omega_n_coefficient": math.nan}, "omega_n_coefficient"),
    ],
)
def test_temperature_validation_names_the_field(kwargs: dict[str, float], field: str) -> None:
    with pytest.raises(ValueError, match=f"^{field}:"):
        TemperatureModel(**kwargs)
    with pytest.raises(ValueError, match="^temperature:"):
        TemperatureModel(omega_n_coefficient=-0.1).factors(320.0)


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


# --- stationary starts -----------------------------------------------------------------------


def test_thermal_covariance_is_equipartition_at_rest() -> None:
    p = ResonatorParams.isotropic(omega_n=3.0, eps=0.4)
    th = ThermalNoise(temperature=290.0, mass=1e-20)
    cov = thermal_covariance(p, omega_z=0.0, thermal=th)
    kt_m = BOLTZMANN * 290.0 / 1e-20
    assert np.allclose(np.diag(cov), [kt_m / 9.0, kt_m / 9.0, kt_m, kt_m], rtol=1e-10)
    assert np.allclose(cov - np.diag(np.diag(cov)), 0.0, atol=1e-12 * kt_m)


def test_stationary_starts_refuse_what_has_no_stationary_state() -> None:
    # above the lowest natural frequency (the "covariance" had negative variances), NaN,
    # and no damping (no dissipation: no thermal equilibrium to start from)
    th = ThermalNoise(temperature=300.0, mass=1e-9)
    p = ResonatorParams.isotropic(omega_n=WN, eps=0.5)
    for w in (1.5 * WN, math.nan):
        with pytest.raises(ValueError, match="^omega_z:"):
            thermal_covariance(p, omega_z=w, thermal=th)
        with pytest.raises(ValueError, match="^omega_z:"):
            forced_steady_state(p, drive=Drive.forced_y(omega=WN, f=1.0), omega_z=w)
    with pytest.raises(ValueError, match="^params:"):
        thermal_covariance(ResonatorParams.isotropic(omega_n=WN), omega_z=0.0, thermal=th)


def test_thermal_covariance_matches_a_long_simulation_when_rotating() -> None:
    # With Ωz ≠ 0 and anisotropic damping, the Lyapunov solution against the time average of
    # the propagator's thermal motion (lead's code; an independent path).
    p = ResonatorParams(k_xx=40.0, k_yy=36.0, c_xx=0.6, c_yy=0.3, c_xy=0.1)
    th = ThermalNoise(temperature=300.0, mass=1e-20)
    cov = thermal_covariance(p, omega_z=1.5, thermal=th)
    prop = Propagator(p, dt=0.05, omega_z0=1.5, thermal=th, rng=np.random.default_rng(11))
    s = prop.step(np.full(400_000, 1.5)).state[2000:]
    emp = np.cov(s.T)
    scale = np.sqrt(np.outer(np.diag(cov), np.diag(cov)))
    assert np.max(np.abs(emp - cov) / scale) < 0.05


def test_forced_steady_state_is_periodic_under_the_propagator() -> None:
    p = ResonatorParams(k_xx=41.0, k_yy=39.0, k_xy=0.5, c_xx=0.3, c_yy=0.2)
    drive = Drive(omega=6.2, amp_x=0.3, phase_x=0.2, amp_y=1.0, phase_y=-0.4)
    s0 = forced_steady_state(p, drive=drive, omega_z=0.7)
    prop = Propagator(p, dt=0.01, state0=s0, omega_z0=0.7, drive=drive)
    blk = prop.step(np.full(5000, 0.7))
    for k in (0, 1234, 4999):
        ref = forced_steady_state(p, drive=drive, omega_z=0.7, t=float(blk.t[k]))
        assert np.allclose(blk.state[k], ref, rtol=0.0, atol=1e-10 * float(np.max(np.abs(s0))))


# --- whole-angle imperfections (digest §7) ---------------------------------------------------


def _pattern_run(
    p: ResonatorParams, *, theta0: float, rate: float, periods: int, still: int = 4
) -> tuple[np.ndarray, np.ndarray]:
    """Free line oscillation at θ0 through the general path and the free estimator."""
    spp = 32
    dt = 2.0 * math.pi / p.omega_max / spp
    s0 = (math.cos(theta0), math.sin(theta0), 0.0, 0.0)
    w = np.full(periods * spp, rate)
    w[: still * spp] = 0.0
    prop = Propagator(p, dt=dt, state0=s0, omega_z0=0.0)
    assert prop.path == "general"
    # Still, the one ramp sample, then constant Ωz: the exact constant-matrix steps.
    cut = still * spp
    blks = [prop.step(w[:cut]), prop.step(w[cut : cut + 1]), prop.step(w[cut + 1 :])]
    t = np.concatenate([[0.0]] + [b.t for b in blks])
    st = np.vstack([np.asarray(s0)[None, :]] + [b.state for b in blks])
    cfg = FreeEstimatorConfig(params=p, dt=dt, decimation=spp, poly_degree=2)
    est = FreeOscillationEstimator(cfg).update(t, st)
    # The estimator's angle is φ0 − (θ − θ0): the pattern angle in the case frame is θ0 − φ̂.
    return est.t, theta0 - est.angle


@pytest.mark.parametrize(("c_xy", "rate"), [(0.0, 0.0), (0.004, 0.0), (0.0, 0.003), (0.004, 0.003)])
def test_damping_anisotropy_drift(c_xy: float, rate: float) -> None:
    # θ̇ = −Ωz + ¼ (ε_x − ε_y) sin 2(θ − θ_τ), principal damping difference and axis of
    # the damping matrix; at Ωz = 0 the closed form tan θ = tan θ0 e^{(ε_x − ε_y) t / 2}.
    p = ResonatorParams(k_xx=WN * WN, k_yy=WN * WN, c_xx=0.015, c_yy=0.005, c_xy=c_xy)
    d_eps = math.hypot(p.c_xx - p.c_yy, 2.0 * p.c_xy)
    theta_tau = 0.5 * math.atan2(2.0 * p.c_xy, p.c_xx - p.c_yy)
    t, theta = _pattern_run(p, theta0=math.pi / 8, rate=rate, periods=600)

    def rhs(tt: float, th: np.ndarray) -> list[float]:
        w = rate if tt >= 4.0 else 0.0
        return [-w + 0.25 * d_eps * math.sin(2.0 * (th[0] - theta_tau))]

    sol = solve_ivp(rhs, (0.0, float(t[-1])), [math.pi / 8], t_eval=t, rtol=1e-11, atol=1e-12,
                    max_step=0.25)  # fmt: skip
    assert abs(float(sol.y[0][-1]) - math.pi / 8) > 0.9  # the drift is large
    assert np.max(np.abs(theta - sol.y[0])) < 1e-3
    if c_xy == 0.0 and rate == 0.0:
        closed = np.arctan(math.tan(math.pi / 8) * np.exp(0.5 * d_eps * t))
        assert np.max(np.abs(theta - closed)) < 1e-5


def _precession(p: ResonatorParams, rate: float) -> float:
    """Exact mean pattern rate (λ₂ − λ₁)/2 from the eigenfrequencies of the rotating system.

    det[(k_xx − Ω² − λ²)(k_yy − Ω² − λ²) − 4Ω²λ²] = 0, a quadratic in λ².
    """
    b = p.k_xx + p.k_yy + 2.0 * rate * rate
    c = (p.k_xx - rate * rate) * (p.k_yy - rate * rate)
    disc = math.sqrt(b * b - 4.0 * c)
    return 0.5 * (math.sqrt(0.5 * (b + disc)) - math.sqrt(0.5 * (b - disc)))


@pytest.mark.parametrize("frac", [0.25, 0.5, 0.75])
def test_frequency_split_locks_the_pattern_below_half_the_split(frac: float) -> None:
    # A line started on a stiffness axis, |Ωz| < Δω/2: the pattern stays within ±π/4 of the
    # axis while the base turns through many radians (the angle output does not follow).
    p = ResonatorParams(k_xx=WN * WN + 0.1, k_yy=WN * WN - 0.1)
    half_split = 0.5 * (p.omega_max - p.omega_min)
    rate = frac * half_split
    t, theta = _pattern_run(p, theta0=0.0, rate=rate, periods=3000)
    assert rate * float(t[-1]) > 5.0
    assert float(np.max(np.abs(theta))) < math.pi / 4


@pytest.mark.parametrize("frac", [1.5, 6.0, 25.0])
def test_frequency_split_precession_rate_above_lock_in(frac: float) -> None:
    # Above Δω/2 the pattern turns at −sqrt(Ωz² + (Δω/2)²) on average (exactly (λ₂ − λ₁)/2),
    # i.e. faster than −Ωz by ≈ Δω²/(8 Ωz) far above the lock-in.
    p = ResonatorParams(k_xx=WN * WN + 0.1, k_yy=WN * WN - 0.1)
    half_split = 0.5 * (p.omega_max - p.omega_min)
    rate = frac * half_split
    t, theta = _pattern_run(p, theta0=0.0, rate=rate, periods=3000)
    s = _precession(p, rate)
    # Mean rate over whole cycles of the non-uniform precession (period π/s of θ).
    sel = t > 8.0
    tt, th = t[sel], theta[sel]
    cycles = math.floor((tt[-1] - tt[0]) * s / math.pi)
    k_end = int(np.searchsorted(tt, tt[0] + cycles * math.pi / s))
    mean_rate = (th[k_end] - th[0]) / (tt[k_end] - tt[0])
    assert mean_rate == pytest.approx(-s, rel=1e-4)  # measured 2e-6 to 3.5e-5
    # The split's own effect, the excess over −Ωz (8e-4 of it at 25× the lock-in rate):
    # simulated to 0.3 % (measured 0.9997, 0.9994, 0.9975).
    assert (-mean_rate - rate) / (s - rate) == pytest.approx(1.0, abs=0.01)
    # (the reference against the closed forms, sqrt(Ωz² + (Δω/2)²) and Δω²/(8Ωz))
    assert s == pytest.approx(math.hypot(rate, half_split), rel=1e-3)
    if frac >= 6.0:
        err = s - rate
        assert err == pytest.approx((2 * half_split) ** 2 / (8 * rate), rel=0.05)


# --- benchmark function ----------------------------------------------------------------------


def test_bench_reports_both_throughputs() -> None:
    out = bench(n_samples=20_000, repeats=2)
    for run in ("noise_free", "all_noise", "all_noise_drive_hold_1"):
        assert out[f"{run}_samples_per_s"] > 0 and out[f"{run}_samples_per_cpu_s"] > 0
    # the ratio is of wall-clock rates (throughput), the CPU-time ones beside it
    assert out["ratio"] == pytest.approx(
        out["all_noise_samples_per_s"] / out["noise_free_samples_per_s"]
    )
    assert out["ratio_cpu"] == pytest.approx(
        out["all_noise_samples_per_cpu_s"] / out["noise_free_samples_per_cpu_s"]
    )
    assert out["ratio_one_thread"] == pytest.approx(
        out["all_noise_one_thread_samples_per_cpu_s"] / out["noise_free_samples_per_cpu_s"]
    )
    assert out["ratio_drive_hold_1"] == pytest.approx(
        out["all_noise_drive_hold_1_samples_per_s"] / out["noise_free_samples_per_s"]
    )
    assert out["worker_threads"] == (1.0 if out["available_cpus"] >= 2 else 0.0)
    # Two repeats: the medians are means, so the ratio of the mean rates is a mediant of the
    # two repeats' own ratios and lies between them.
    assert out["ratio_repeat_min"] <= out["ratio"] <= out["ratio_repeat_max"]
    # the floor: noise-free time plus the eight normals' time alone
    free_s = 1.0 / out["noise_free_samples_per_cpu_s"]
    assert out["normals_cpu_s_per_sample"] > 0
    assert out["ratio_normals_only"] == pytest.approx(
        free_s / (free_s + out["normals_cpu_s_per_sample"])
    )
    # ... and the one-thread all-noise time less the normals' time
    all_s = 1.0 / out["all_noise_one_thread_samples_per_cpu_s"]
    assert out["ratio_without_normals"] == pytest.approx(
        free_s / (all_s - out["normals_cpu_s_per_sample"])
    )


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


@pytest.mark.parametrize("beta_scale", [1e-3, 1.0, 2.0])
def test_drive_gains_are_the_exact_amplitude_and_phase_errors(beta_scale: float) -> None:
    # Phase errors of realistic size (|β| ≤ 1: unit_turn's Taylor branch) and beyond 1 rad
    # (its cos/sin branch).
    from vibrogyro_ros.core.noise import drive_gains

    rng = np.random.default_rng(6)
    alpha = 0.01 * rng.normal(size=500)
    beta = beta_scale * rng.uniform(-1.0, 1.0, 500)
    expected = (1.0 + alpha) * np.exp(1j * beta) - 1.0
    assert np.max(np.abs(drive_gains(alpha, beta) - expected)) < 1e-15


def test_drive_perturbations_do_not_depend_on_how_holds_are_grouped() -> None:
    # sim_node draws the holds a batch reaches: any grouping must give the same values.
    noise = DriveNoise(amplitude_density=1e-3, phase_density=2e-3, hold=4)
    whole = drive_perturbations(noise, n_holds=8, dt=1e-3, rng=np.random.default_rng(5))
    rng = np.random.default_rng(5)
    parts = [drive_perturbations(noise, n_holds=k, dt=1e-3, rng=rng) for k in (3, 1, 4)]
    for i in range(2):
        assert np.array_equal(np.concatenate([p[i] for p in parts]), whole[i])
    assert np.all(whole[0] != 0.0) and np.all(whole[1] != 0.0)


# --- the run's random streams, and where they are drawn --------------------------------------


def _all_sources(**changes: object) -> NoiseConfig:
    cfg = NoiseConfig(
        thermal=True,
        temperature=310.0,
        mass=1e-6,
        pickoff=PickoffNoise(position_density=1e-4, velocity_density=1e-3),
        adc=Quantizer(position_lsb=1e-5, velocity_lsb=1e-4),
        drive=DriveNoise(amplitude_density=1e-3, phase_density=1e-3, hold=16),
        temperature_model=TemperatureModel(
            reference_temperature=300.0, omega_n_coefficient=-1e-4, eps_coefficient=1e-3
        ),
        temperature_ramp=2.0,
        temperature_hold=80,
    )
    return replace(cfg, **changes)


def _record(noise: NoiseConfig, *, worker: object = None, seed: int = 21):
    p = ResonatorParams.isotropic(omega_n=WN, eps=0.05)
    n = 1500
    return simulate_record(
        p,
        dt=1.0 / 32.0,
        omega_z=0.01 * np.sin(np.arange(1, n + 1) / 200.0),
        state0=(0.0, -1.0, 0.0, 0.0),
        noise=noise,
        rng=np.random.default_rng(seed),
        drive=Drive.forced_y(omega=WN, f=0.05 * WN),
        block=320,
        worker=worker,
    )


class _SlowWorker(NoiseWorker):
    """A NoiseWorker that keeps every future it hands out, each task 20 ms late.

    (Slow, so that a task left behind is still queued or running when a test looks.)
    """

    def __init__(self) -> None:
        super().__init__()
        self.futures: list[object] = []

    def submit(self, fn, /, *args, **kwargs):  # type: ignore[no-untyped-def]
        def late():  # type: ignore[no-untyped-def]
            time.sleep(0.02)
            return fn(*args, **kwargs)

        fut = super().submit(late)
        self.futures.append(fut)
        return fut


def test_nothing_of_a_record_stays_on_the_worker_when_it_ends_or_fails() -> None:
    cfg = _all_sources()
    pool = _SlowWorker()
    try:
        _record(cfg, worker=pool)
        assert pool.futures and all(f.done() and not f.cancelled() for f in pool.futures)
        # a bad rate sample in the fourth block: the record fails, its queued draws are
        # cancelled or done, none left to run before the next record's work
        pool.futures.clear()
        p = ResonatorParams.isotropic(omega_n=WN, eps=0.05)
        w = np.full(1600, 0.01)
        w[1000] = math.nan
        with pytest.raises(ValueError, match="omega_z"):
            simulate_record(
                p,
                dt=1.0 / 32.0,
                omega_z=w,
                state0=(0.0, -1.0, 0.0, 0.0),
                noise=cfg,
                rng=np.random.default_rng(1),
                drive=Drive.forced_y(omega=WN, f=0.05 * WN),
                block=320,
                worker=pool,
            )
        assert pool.futures and all(f.done() for f in pool.futures)
    finally:
        pool.shutdown()
    with pytest.raises(ValueError, match="^worker:"):
        _record(cfg, worker=object())


def test_a_worker_changes_where_the_draws_are_made_not_the_record() -> None:
    # Every source on, a varying rate, temperature segments and blocks that are not whole
    # chunks of the last one: drawing the normals on a worker thread gives the record
    # bit for bit.
    # Both ways of reading: the pick-off σ folded into the draws (x like y, ẋ like ẏ), and
    # measure() for per-axis densities.
    per_axis = PickoffNoise(position_density=1e-4, velocity_density=1e-3, y_position_density=3e-4)
    for cfg in (_all_sources(), _all_sources(pickoff=per_axis)):
        here = _record(cfg)
        with noise_worker(True) as pool:
            assert pool is not None
            there = _record(cfg, worker=pool)
        for name in ("t", "state", "measured", "force", "omega_z", "phi"):
            assert np.array_equal(getattr(here, name), getattr(there, name)), name
        assert not np.array_equal(here.measured, here.state)  # the noise is really on


def test_each_source_draws_from_its_own_stream() -> None:
    # Switching the pick-offs and the ADC off leaves the thermal and drive realization, so
    # the true state, as it was; the pick-off draws likewise do not depend on the others.
    both = _record(_all_sources(adc=Quantizer()))
    no_pickoff = _record(_all_sources(pickoff=PickoffNoise(), adc=Quantizer()))
    assert np.array_equal(both.state, no_pickoff.state)
    # ... and without thermal noise the drive realization and the block partition (so
    # every rounding of the drive force) are as they were
    no_thermal = _record(_all_sources(thermal=False, adc=Quantizer()))
    assert np.array_equal(both.force, no_thermal.force)
    assert np.array_equal(no_pickoff.measured, no_pickoff.state)
    quiet = NoiseConfig(pickoff=PickoffNoise(position_density=1e-4, velocity_density=1e-3))
    pickoff_only = _record(quiet)
    assert not np.array_equal(pickoff_only.state, both.state)
    np.testing.assert_allclose(
        both.measured - both.state, pickoff_only.measured - pickoff_only.state, atol=1e-12
    )
    # a different seed, a different realization
    assert not np.array_equal(_record(_all_sources(), seed=22).state, both.state)


def test_a_record_takes_four_words_of_the_callers_generator() -> None:
    # Whatever the sources and the record's length: the caller's Generator continues from
    # the same place afterwards.
    for cfg in (NoiseConfig(), _all_sources()):
        rng = np.random.default_rng(8)
        simulate_record(
            ResonatorParams.isotropic(omega_n=WN, eps=0.05),
            dt=1.0 / 32.0,
            omega_z=np.zeros(100),
            state0=(1.0, 0.0, 0.0, 0.0),
            noise=cfg,
            rng=rng,
        )
        ref = np.random.default_rng(8)
        ref.bit_generator.random_raw(4)
        assert rng.bit_generator.random_raw(2).tolist() == ref.bit_generator.random_raw(2).tolist()


def test_a_scaled_stream_gives_pickoff_noise_of_its_own_sigma_only() -> None:
    # A stream that carries σ in its draws is used as it is, for the σ it carries: the same
    # values as scaling unit draws (to rounding); any other σ would be scaled twice, refused.
    noise = PickoffNoise(position_density=1e-3, velocity_density=4e-2)
    dt = 1e-3
    sig = noise.sigmas(dt=dt)
    state = np.random.default_rng(2).standard_normal((64, 4))
    scaled = NormalStream(np.random.default_rng(12), chunk=64, pair_scale=(sig[0], sig[2]))
    got = add_pickoff_noise(state, noise, dt=dt, rng=scaled, out=np.empty((64, 4)))
    unit = NormalStream(np.random.default_rng(12), chunk=64)
    want = add_pickoff_noise(state, noise, dt=dt, rng=unit)
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-6 * float(sig.max()))
    for other in (replace(noise, velocity_density=5e-2), replace(noise, y_position_density=0.0)):
        with pytest.raises(ValueError, match="^rng: a stream scaled by"):
            add_pickoff_noise(state, other, dt=dt, rng=scaled)


def test_noise_worker_is_a_thread_where_there_are_cpus_and_ends_with_its_block() -> None:
    with noise_worker(False) as none:
        assert none is None
    with noise_worker(True) as pool:
        assert pool is not None
        assert pool.submit(lambda: 3).result() == 3
    with pytest.raises(RuntimeError):
        pool.submit(lambda: 3)  # shut down on leaving the block
    with noise_worker(None) as auto:
        assert (auto is not None) == (len(os.sched_getaffinity(0)) >= 2)
