"""The general path: DOP853, the forced steady state (4), drive errors, interpolated steps."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from _dop853_compare import SLOW_PROPERTY, SPP, compare
from hypothesis import given
from hypothesis import strategies as st

from vibrogyro_ros.core.params import Drive, ResonatorParams
from vibrogyro_ros.core.propagator import GeneralPath, Propagator


@SLOW_PROPERTY
@given(
    split=st.floats(0.002, 0.05),
    kxy=st.floats(-0.03, 0.03),
    cxx=st.floats(0.0, 0.05),
    cyy=st.floats(0.0, 0.05),
    amp=st.floats(0.0, 0.05),
    drive_amp=st.floats(0.0, 1.0),
    seed=st.integers(0, 2**16),
)
def test_general_model_matches_dop853(split, kxy, cxx, cyy, amp, drive_amp, seed):
    wn = 2 * math.pi
    w2 = wn * wn
    p = ResonatorParams(
        k_xx=w2 * (1 + split), k_yy=w2 * (1 - split), k_xy=kxy * w2, c_xx=cxx, c_yy=cyy
    )
    drive = Drive.forced_y(omega=wn, f=drive_amp) if drive_amp > 0.1 else None
    assert Propagator(p, dt=1 / SPP / 1.1, drive=drive).path == "general"
    err = compare(p, drive=drive, state0=(0.5, -0.2, 1.0, 2.0), periods=1000, amp=amp, seed=seed)
    assert err < 1e-9


def test_base_rate_and_acceleration_terms_match_dop853():
    wn = 2 * math.pi
    p = ResonatorParams(
        k_xx=wn**2,
        k_yy=wn**2 * 1.01,
        c_xx=0.01,
        c_yy=0.01,
        omega_x=0.3,
        omega_y=-0.2,
        accel_x=0.5,
        accel_y=-0.1,
    )
    err = compare(p, drive=None, state0=(0.1, 0.2, 0.0, 0.5), periods=200, amp=0.03, seed=3)
    assert err < 1e-9


@pytest.mark.parametrize("omega_z", [0.05, 0.3, -0.3, 0.6])
def test_forced_steady_state_amplitude_ratio_is_eq_4(omega_z):
    # Paper eq. (4): A = 2 Ωz C ω / sqrt((ω² + Ωz² − ωn²)² + ε² ω²) for constant Ωz.
    wn, eps = 2 * math.pi, 0.5
    w = wn * 1.02
    p = ResonatorParams.isotropic(omega_n=wn, eps=eps)
    drive = Drive.forced_y(omega=w, f=1.0)
    spp = 64
    dt = 2 * math.pi / w / spp
    prop = Propagator(p, dt=dt, drive=drive, omega_z0=omega_z)
    prop.step(np.full(int(60 / dt), omega_z))  # settle: (1 + u) e^{−u}, u = εt/2 = 15: 5e-6
    blk = prop.step(np.full(spp * 10, omega_z))
    x, y = blk.state[:, 0], blk.state[:, 1]
    ratio = (x.max() - x.min()) / (y.max() - y.min())
    expected = abs(
        2 * omega_z * w / math.sqrt((w * w + omega_z**2 - wn * wn) ** 2 + (eps * w) ** 2)
    )
    assert ratio == pytest.approx(expected, rel=2e-3)  # peak-picking on 64 samples/period


@pytest.mark.parametrize("varying", [False, True])
def test_drive_error_equals_a_new_drive_per_hold(varying):
    # Reference: one exact propagator per hold, each with the perturbed sinusoid
    # f (1 + α) sin(ωt + p + β); ours: one propagator fed g = (1 + α) e^{iβ} − 1 per sample.
    wn = 2 * math.pi
    p = ResonatorParams(k_xx=wn**2 * 1.02, k_yy=wn**2, k_xy=0.05, c_xx=0.3, c_yy=0.2)
    drive = Drive(omega=wn * 1.01, amp_x=0.3, amp_y=1.0, phase_x=0.4, phase_y=-0.2)
    dt, hold, holds = 1 / 32, 40, 25
    rng = np.random.default_rng(21)
    alpha = 0.05 * rng.normal(size=holds)
    beta = 0.1 * rng.normal(size=holds)
    k = np.arange(1, hold * holds + 1)
    w = np.full(k.size, 0.1) + (0.05 * np.sin(0.3 * k * dt) if varying else 0.0)
    s0 = (0.2, -0.1, 0.0, 0.5)
    ref = Propagator(p, dt=dt, state0=s0, omega_z0=0.1, drive=drive)
    parts, forces = [], []
    for j in range(holds):
        perturbed = Drive(
            omega=drive.omega,
            amp_x=drive.amp_x * (1 + alpha[j]),
            amp_y=drive.amp_y * (1 + alpha[j]),
            phase_x=drive.phase_x + beta[j],
            phase_y=drive.phase_y + beta[j],
        )
        ref = Propagator(
            p, dt=dt, state0=ref.state, t0=ref.t, omega_z0=ref.omega_z, phi0=ref.phi,
            drive=perturbed,
        )  # fmt: skip
        blk = ref.step(w[j * hold : (j + 1) * hold])
        parts.append(blk.state)
        forces.append(blk.force)
    expected = np.vstack(parts)
    gain = np.repeat((1 + alpha) * np.exp(1j * beta) - 1, hold)
    ours = Propagator(p, dt=dt, state0=s0, omega_z0=0.1, drive=drive)
    cut = 333  # not on a hold boundary
    a = ours.step(w[:cut], drive_error=gain[:cut])
    b = ours.step(w[cut:], drive_error=gain[cut:])
    got = np.vstack([a.state, b.state])
    scale = float(np.max(np.abs(expected)))
    assert np.max(np.abs(got - expected)) < 1e-11 * scale
    force = np.vstack([a.force, b.force])
    assert np.max(np.abs(force - np.vstack(forces))) < 1e-12
    # The same errors given once per hold (blocks starting on holds, the last one short).
    held = Propagator(p, dt=dt, state0=s0, omega_z0=0.1, drive=drive)
    g = (1 + alpha) * np.exp(1j * beta) - 1
    c = 7 * hold
    h1 = held.step(w[:c], drive_error=g[:7], drive_error_hold=hold)
    h2 = held.step(w[c:-5], drive_error=g[7:], drive_error_hold=hold)
    same = Propagator(p, dt=dt, state0=s0, omega_z0=0.1, drive=drive)
    s1 = same.step(w[:c], drive_error=gain[:c])
    s2 = same.step(w[c:-5], drive_error=gain[c:-5])
    # Broadcast or repeated, each sample's (1 + g) e^{iωt} is the same product.
    np.testing.assert_array_equal(np.vstack([h1.state, h2.state]), np.vstack([s1.state, s2.state]))
    np.testing.assert_array_equal(np.vstack([h1.force, h2.force]), np.vstack([s1.force, s2.force]))
    assert np.max(np.abs(h2.state - expected[c:-5])) < 1e-11 * scale
    # Blocks that do not start on a hold: the held values with the offset into the first
    # hold are the per-sample form, bit for bit.
    split = Propagator(p, dt=dt, state0=s0, omega_z0=0.1, drive=drive)
    per = Propagator(p, dt=dt, state0=s0, omega_z0=0.1, drive=drive)
    cuts = [0, cut, cut + 1, 12 * hold + 3, w.size]  # hold 40: offsets 13, 14, 3
    for lo, hi in itertools.pairwise(cuts):
        first, offset = divmod(lo, hold)
        last = (hi - 1) // hold
        a = split.step(
            w[lo:hi], drive_error=g[first : last + 1], drive_error_hold=hold,
            drive_error_offset=offset,
        )  # fmt: skip
        b = per.step(w[lo:hi], drive_error=gain[lo:hi])
        np.testing.assert_array_equal(a.state, b.state)
        np.testing.assert_array_equal(a.force, b.force)


@pytest.mark.parametrize("swing", [0.2, 50.0, 3000.0])
def test_interpolated_step_propagators_equal_the_exact_ones(swing, monkeypatch):
    # A 10 kHz forced device under a sine rate of the given swing (rad/s): the Chebyshev
    # interpolant of the Magnus-4 propagators over the block reproduces every step's own
    # exponential to rounding (balanced units).
    wn = 2 * math.pi * 1e4
    p = ResonatorParams(k_xx=wn**2 * 1.001, k_yy=wn**2, c_xx=wn / 5000, c_yy=wn / 4000)
    dt = 2 * math.pi / wn / SPP
    prop = Propagator(p, dt=dt, drive=Drive.forced_y(omega=wn, f=1.0))
    t = np.arange(5001) * dt
    w = 1.0 + swing * np.sin(2 * math.pi * 20 * t)
    lo, sl = w[:-1], np.diff(w) / dt
    exact = prop.solver._magnus_steps_direct(lo, sl, dt)
    sizes = []
    direct = GeneralPath._magnus_steps_direct

    def counted(self, lo, sl, h):
        sizes.append(lo.shape[0])
        return direct(self, lo, sl, h)

    monkeypatch.setattr(GeneralPath, "_magnus_steps_direct", counted)
    got = prop.solver._magnus_steps(lo, sl, dt)
    # Interpolated (17 checks, then 15 or 45 node exponentials), not the fallback.
    assert sizes[0] == 17 and max(sizes) < lo.shape[0]
    bal = prop.solver._scale()
    weight = bal[None, :, None] / bal[None, None, :]
    assert np.max(np.abs((got - exact) * weight)) < 1e-14


def test_a_missed_interpolation_falls_back_to_exact_steps(monkeypatch):
    # With the interpolant cut to degree 1 it misses the check, and the block's steps are
    # the exact exponentials, bit for bit.
    import vibrogyro_ros.core.propagator.general as module

    monkeypatch.setattr(module, "_INTERP_DEGREES", ((1, 1),))
    wn = 2 * math.pi
    p = ResonatorParams(k_xx=wn**2 * 1.02, k_yy=wn**2, c_xx=0.01, c_yy=0.02)
    prop = Propagator(p, dt=1 / SPP, drive=Drive.forced_y(omega=wn, f=1.0))
    t = np.arange(2001) / SPP
    w = 0.5 * np.sin(3 * t)
    lo, sl = w[:-1], np.diff(w) * SPP
    assert np.array_equal(
        prop.solver._magnus_steps(lo, sl, 1 / SPP),
        prop.solver._magnus_steps_direct(lo, sl, 1 / SPP),
    )


def test_constant_rate_driven_noisy_run_is_the_same_in_short_blocks():
    # Short blocks reuse the held exponential, noise root and filter operators; the states
    # (drive, thermal noise from the same stream) equal one long block's.
    from vibrogyro_ros.core.params import ThermalNoise

    wn = 2 * math.pi * 1e4
    p = ResonatorParams(k_xx=wn**2 * 1.001, k_yy=wn**2, c_xx=wn / 5000, c_yy=wn / 4000)
    dt = 2 * math.pi / wn / SPP
    drive = Drive.forced_y(omega=wn, f=1e-6 * wn / 5000 * wn)
    thermal = ThermalNoise(temperature=300.0, mass=2e-9)
    w = np.full(5000, 0.7)

    def make():
        return Propagator(
            p, dt=dt, state0=(0, -1e-6, 0, 0), omega_z0=0.7, drive=drive, thermal=thermal,
            rng=np.random.default_rng(5),
        )  # fmt: skip

    whole = make().step(w)
    prop = make()
    cuts = [0, 320, 640, 641, 1000, 3000, 3320, 5000]
    parts = [prop.step(w[a:b]) for a, b in itertools.pairwise(cuts)]
    got = np.vstack([b.state for b in parts])
    scale = float(np.max(np.abs(whole.state)))
    assert np.max(np.abs(got - whole.state)) < 1e-10 * scale
    assert np.max(np.abs(np.vstack([b.force for b in parts]) - whole.force)) < 1e-12
