"""The error sources of core/noise/models.py against closed forms.

Pick-off densities in the Allan convention (white noise of two-sided density n has the Allan
deviation n/√τ, core/allan.py measures it), Widrow's LSB²/12, the drive errors' density and
exact gains, the linear temperature model.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from vibrogyro_ros.core.allan import overlapping_adev
from vibrogyro_ros.core.gaussian import NormalStream
from vibrogyro_ros.core.limits import adev_white, allan_ratio
from vibrogyro_ros.core.noise import (
    DriveNoise,
    PickoffNoise,
    Quantizer,
    TemperatureModel,
    add_pickoff_noise,
    drive_perturbations,
    quantize,
)
from vibrogyro_ros.core.params import ResonatorParams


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
