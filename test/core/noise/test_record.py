"""Noisy records (core/noise/record.py): measured state, drive errors, streams, worker.

The measured state in pieces, the drive errors as applied, the run's random streams and the
worker that draws them (the same values on it or not).
"""

from __future__ import annotations

import math
import os
import time
from dataclasses import replace

import numpy as np
import pytest

from vibrogyro_ros.core.gaussian import NoiseWorker
from vibrogyro_ros.core.noise import (
    DriveNoise,
    NoiseConfig,
    NoiseStreams,
    PickoffNoise,
    Quantizer,
    TemperatureModel,
    add_pickoff_noise,
    drive_perturbations,
    measure,
    noise_worker,
    quantize,
    simulate_record,
)
from vibrogyro_ros.core.params import Drive, ResonatorParams
from vibrogyro_ros.core.propagator import Propagator

WN = 2.0 * math.pi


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
