"""Pick-off noise and ADC in the closed-loop modes: the controller reads what is published.

The reference for what the controller read is the demodulation written out here (the mean
of ``(q − i q̇/ω) e^{−iθ}`` over an interval's published samples, against the carrier the
loop row reports); for the readout, the open-loop modes' :func:`measure`; for the rate, the
constant rate given as a parameter.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from _closed_loop_sim import A, run_blocks, sim_config

from vibrogyro_ros.core.closed_loop_sim import COLUMN
from vibrogyro_ros.core.config import EstimatorNodeConfig, SimConfig
from vibrogyro_ros.core.control import ClosedLoopStream
from vibrogyro_ros.core.estimator_stream import EstimatorCore
from vibrogyro_ros.core.noise import NoiseConfig, NoiseStreams, PickoffNoise, Quantizer, measure
from vibrogyro_ros.core.pickoff_readout import NoisyPickoffs
from vibrogyro_ros.core.sim_stream import SimCore

OMEGA = 2.0 * math.pi * 100.0  # the _sim device (config/ftr.yaml's)
#: pick-off noise 1e-4 of A per interval (10 ms), position and velocity alike
NOISE = {"pickoff_position_density": 1e-11, "pickoff_velocity_density": 1e-11 * OMEGA}
#: an ADC of 1e-3 of A a step (10 bits over ±A), saturating at 2 A
ADC = {
    "adc_position_lsb": 1e-9, "adc_velocity_lsb": 1e-9 * OMEGA,
    "adc_position_full_scale": 2 * A, "adc_velocity_full_scale": 2 * A * OMEGA,
}  # fmt: skip


def _sim(mode: str, **kw: object) -> SimConfig:
    return sim_config(mode, **{"noise_seed": 3, **kw})


def _run(cfg: SimConfig) -> tuple[np.ndarray, ...]:
    """Published states, true states and loop rows of a whole run."""
    return run_blocks(SimCore(config=cfg), "state", "truth", "loop")


def _demod(s: np.ndarray, theta0: float, omega: float, dt: float, rate: float) -> tuple:
    """The interval's amplitudes, written out: mean of (q − i q̇'/ω) e^{−iθ_j}, j = 1..N."""
    theta = theta0 + omega * dt * np.arange(1, s.shape[0] + 1)
    vx, vy = s[:, 2] - rate * s[:, 1], s[:, 3] + rate * s[:, 0]
    rot = np.exp(-1j * theta)
    return np.mean((s[:, 0] - 1j * vx / omega) * rot), np.mean((s[:, 1] - 1j * vy / omega) * rot)


def _measured(rows: np.ndarray, states: np.ndarray, cfg: SimConfig, mode: str) -> np.ndarray:
    """What each row's update read, recomputed from ``states``: |Y| (FTR) or a² + q²."""
    n = cfg.control_samples_per_update
    out = []
    for k, row in enumerate(rows):
        s = states[k * n + 1 : (k + 1) * n + 1]
        rate = rows[k - 1, COLUMN["rate"]] if mode == "whole_angle" and k else 0.0
        zx, zy = _demod(s, row[COLUMN["theta"]], row[COLUMN["omega"]], cfg.dt, rate)
        out.append(abs(zy) if mode == "ftr" else abs(zx) ** 2 + abs(zy) ** 2)
    return np.array(out)


@pytest.mark.parametrize("adc", [False, True], ids=["noise", "noise+adc"])
@pytest.mark.parametrize("mode", ["ftr", "whole_angle"])
def test_the_controller_reads_the_published_samples(mode: str, adc: bool) -> None:
    """Noise only: the batched path with the errors' demodulation; with the ADC: per sample."""
    cfg = _sim(mode, **NOISE, **(ADC if adc else {}))
    state, truth, rows = _run(cfg)
    col = "amplitude" if mode == "ftr" else "energy"
    read = rows[:, COLUMN[col]]
    published = _measured(rows, state, cfg, mode)
    true = _measured(rows, truth, cfg, mode)
    scale = float(np.max(np.abs(read)))
    assert np.max(np.abs(read - published)) <= 1e-10 * scale
    # the pick-off noise is there, far above that agreement (1e-4 of A an interval)
    assert np.std(read - true) >= 1e-6 * scale
    assert not np.array_equal(state, truth)


def test_the_readout_is_the_open_loop_measure_bit_for_bit() -> None:
    """Drawn in pieces of any size, the readings are measure()'s of the whole (-0.0 kept)."""
    rng = np.random.default_rng(1)
    true = rng.normal(size=(1000, 4)) * np.array([A, A, A * OMEGA, A * OMEGA])
    true[::7, 1] = -0.0
    dt = 1.0 / 3200.0
    for pickoff, adc in [
        (PickoffNoise(position_density=1e-11, velocity_density=1e-11 * OMEGA), Quantizer()),
        (PickoffNoise(position_density=1e-11), Quantizer(position_lsb=1e-9)),
        (PickoffNoise(velocity_density=1e-9, y_velocity_density=2e-9), Quantizer()),
        (PickoffNoise(), Quantizer(position_lsb=1e-8, position_full_scale=2e-6)),
    ]:
        noise = NoiseConfig(pickoff=pickoff, adc=adc)
        ref = measure(true, noise, dt=dt, rng=NoiseStreams.from_seed(5).pickoff)
        reader = NoisyPickoffs(noise, dt=dt, rng=NoiseStreams.from_seed(5).pickoff)
        pieces, i = [], 0
        for size in (1, 31, 32, 77, 320, 539):
            pieces.append(reader.read(true[i : i + size], reader.errors(size)))
            i += size
        got = np.vstack(pieces)
        assert got.tobytes() == ref.tobytes(), (pickoff, adc)


@pytest.mark.parametrize("mode", ["ftr", "whole_angle"])
def test_without_pickoff_errors_nothing_changes_bit_for_bit(mode: str) -> None:
    """No noise, no ADC: no readout and the exact path; a silent readout changes no bit."""
    cfg = _sim(mode)
    assert not cfg.measures
    core = SimCore(config=cfg)
    blk = core.next_block()
    assert blk is not None and blk.true_state is None
    p = cfg.true_params
    w = np.full(4800, cfg.omega_z)
    kw = {"dt": cfg.dt, "state0": cfg.initial_state, "omega_z0": cfg.omega_z}
    plain = ClosedLoopStream(cfg.control_config, **kw).step(p, w)  # type: ignore[arg-type]
    silent = NoisyPickoffs(NoiseConfig(), dt=cfg.dt, rng=NoiseStreams.from_seed(1).pickoff)
    read = ClosedLoopStream(cfg.control_config, pickoffs=silent, **kw).step(p, w)  # type: ignore[arg-type]
    assert read.rows.tobytes() == plain.rows.tobytes()
    assert read.state.tobytes() == plain.state.tobytes()
    assert read.measured is not None and read.measured.tobytes() == plain.state.tobytes()


class _PerSample(NoisyPickoffs):
    """The same readout, declared not additive: every interval on the per-sample path."""

    @property
    def additive(self) -> bool:
        return False


@pytest.mark.parametrize("mode", ["ftr", "whole_angle"])
def test_the_batched_errors_match_the_per_sample_readings(mode: str) -> None:
    """demod(true + e) = demod(true) + demod(e): the batched path's loop to rounding."""
    cfg = _sim(mode, **NOISE)
    p = cfg.true_params
    w = np.full(9600, cfg.omega_z)
    kw = {"dt": cfg.dt, "state0": cfg.initial_state, "omega_z0": cfg.omega_z}
    out = []
    for kind in (NoisyPickoffs, _PerSample):
        reader = kind(cfg.noise, dt=cfg.dt, rng=NoiseStreams.from_seed(2).pickoff)
        out.append(ClosedLoopStream(cfg.control_config, pickoffs=reader, **kw).step(p, w))  # type: ignore[arg-type]
    fast, ref = out
    assert fast.measured is not None and ref.measured is not None
    assert np.max(np.abs(fast.state[:, :2] - ref.state[:, :2])) <= 1e-11 * A
    assert np.max(np.abs(fast.measured[:, :2] - ref.measured[:, :2])) <= 1e-11 * A
    for j in range(fast.rows.shape[1]):
        scale = max(1e-300, float(np.max(np.abs(ref.rows[:, j]))))
        assert np.max(np.abs(fast.rows[:, j] - ref.rows[:, j])) <= 1e-10 * scale, j


def _estimates(cfg: SimConfig) -> tuple[np.ndarray, np.ndarray, EstimatorCore]:
    est = EstimatorCore(
        config=EstimatorNodeConfig(
            mode=cfg.mode, eps=cfg.eps, control_amplitude=cfg.control_amplitude,
            control_bandwidth=cfg.control_bandwidth,
        )
    )  # fmt: skip
    core = SimCore(config=cfg)
    t, rate = [], []
    while (b := core.next_block()) is not None:
        assert b.loop is not None
        e = est.feed_loop(b.loop).estimates
        t.append(e.t)
        rate.append(e.rate)
    return np.concatenate(t), np.concatenate(rate), est


@pytest.mark.parametrize("mode", ["ftr", "whole_angle"])
def test_with_adc_quantization_the_loop_still_locks(mode: str) -> None:
    """A 10-bit ADC, with and without the pick-off noise: locked, the rate to 1e-3."""
    for extra in ({}, NOISE):
        cfg = _sim(mode, duration=2.0, **ADC, **extra)
        t, rate, est = _estimates(cfg)
        status = est.loop_status()
        assert status is not None and status[0], status
        late = t > 1.0
        assert abs(float(np.mean(rate[late])) - cfg.omega_z) <= 1e-3 * cfg.omega_z
        assert float(np.std(rate[late])) <= 0.05 * cfg.omega_z


@pytest.mark.parametrize("mode", ["ftr", "whole_angle"])
def test_a_seeded_run_is_reproducible_and_free_of_the_batch_size(mode: str) -> None:
    cfg = _sim(mode, duration=0.5, **NOISE, thermal_noise=True, mass=1e-12)
    a, b = _run(cfg), _run(cfg)
    for x, y in zip(a, b, strict=True):
        assert x.tobytes() == y.tobytes()
    other = _run(replace(cfg, noise_seed=4))
    assert not np.array_equal(a[0], other[0])
    # blocks of 77 samples cut the intervals: per-sample pieces, the same draws
    cut = _run(replace(cfg, batch_samples=77))
    assert np.max(np.abs(cut[0][:, :2] - a[0][:, :2])) <= 1e-11 * A
    assert np.max(np.abs(cut[2][:, COLUMN["rate"]] - a[2][:, COLUMN["rate"]])) <= 1e-9


def test_the_readout_is_chosen_at_the_start_its_densities_may_change() -> None:
    cfg = _sim("ftr", **NOISE)
    core = SimCore(config=cfg)
    assert core.next_block() is not None
    with pytest.raises(ValueError, match="^pickoff_position_density"):
        core.reconfigure(replace(cfg, pickoff_position_density=0.0, pickoff_velocity_density=0.0))
    quiet = SimCore(config=_sim("ftr"))
    assert quiet.next_block() is not None
    with pytest.raises(ValueError, match="^pickoff_position_density"):
        quiet.reconfigure(_sim("ftr", **ADC))
    louder = replace(cfg, pickoff_position_density=1e-9, pickoff_velocity_density=1e-9 * OMEGA)
    core.reconfigure(louder)
    blk = core.next_block()
    assert blk is not None and blk.true_state is not None
    err = blk.state - blk.true_state
    sigma = 1e-9 / math.sqrt(cfg.dt)
    assert float(np.std(err[:, 0])) == pytest.approx(sigma, rel=0.3)


def test_what_stays_unsupported_is_refused_naming_the_field() -> None:
    with pytest.raises(ValueError, match="^drive_amplitude_noise"):
        _sim("ftr", drive_amplitude_noise=1e-6)
    with pytest.raises(ValueError, match="^drive_phase_noise"):
        _sim("whole_angle", drive_phase_noise=1e-6)
    assert _sim("ftr", **NOISE, **ADC).measures  # (refused before: not any more)


def _blocks(cfg: SimConfig) -> tuple[np.ndarray, np.ndarray]:
    core = SimCore(config=cfg)
    state, truth = [], []
    while (b := core.next_block()) is not None:
        state.append(b.state)
        truth.append(b.truth)
    return np.vstack(state), np.vstack(truth)


@pytest.mark.parametrize("mode", ["forced", "ftr", "whole_angle"])
def test_a_pickoff_delay_reads_the_state_that_many_samples_late(mode: str) -> None:
    """Reading k is of state k − D (before 0: of 0), its noise drawn for reading k."""
    kw: dict[str, object] = {"pickoff_delay": 3, "duration": 0.3, "batch_samples": 77}
    if mode == "forced":
        cfg = SimConfig(
            mode="forced",
            eps=2.0,
            drive_amplitude=1.0,
            rate_source="parameter",
            omega_z=1.5,
            **kw,  # type: ignore[arg-type]
        )
    else:
        cfg = _sim(mode, **kw)
    assert cfg.measures
    state, truth = _blocks(cfg)
    assert state[3:].tobytes() == truth[:-3].tobytes()
    assert np.all(state[:3] == truth[0])
    noisy = replace(cfg, **NOISE)
    state, truth = _blocks(noisy)
    seen = np.vstack((truth[:1], truth[:1], truth[:1], truth[:-3]))
    ref = measure(seen, noisy.noise, dt=cfg.dt, rng=NoiseStreams.from_seed(cfg.noise_seed).pickoff)
    assert state.tobytes() == ref.tobytes()


@pytest.mark.parametrize("delay", [1, 2])
def test_ftr_reads_the_rate_scaled_by_the_cosine_of_the_delay_phase(delay: int) -> None:
    """A readout D dt late: the rate scaled by cos(ω D dt), the PLL off by (ε/2) tan(ω D dt).

    The PLL locks the *read* phase to −90°, so the drive runs where the resonator's true
    phase leads by ω D dt, ``ω − ωn = −(ε/2) tan(ω D dt)``; the rate, read from the
    rebalance force against the read Y, is ``Ωz cos(ω D dt)``.
    """
    cfg = _sim("ftr", pickoff_delay=delay, duration=2.0)
    t, rate, est = _estimates(cfg)
    status = est.loop_status()
    assert status is not None and status[0], status
    phase = cfg.omega_n * delay * cfg.dt  # 11.25° a sample at 32 samples a period
    late = t > 1.0
    assert float(np.mean(rate[late])) / cfg.omega_z == pytest.approx(math.cos(phase), abs=2e-4)
    _, _, rows = _run(cfg)
    offset = rows[-1, COLUMN["omega"]] - cfg.omega_n
    assert offset == pytest.approx(-0.5 * cfg.eps * math.tan(phase), rel=0.02)


def test_a_batched_loop_that_skips_the_corrections_is_an_error(monkeypatch) -> None:  # type: ignore[no-untyped-def]
    """A batched loop that does not update through the controller: refused loudly.

    (Compiled, say: it would close the loop on the true states, not on what is published.)
    """
    from vibrogyro_ros.core.control import batch

    run = batch.IntervalBatch.run

    def bypass(self, controller, *args):  # type: ignore[no-untyped-def]
        controller.stop()  # the corrections never taken
        return run(self, controller, *args)

    monkeypatch.setattr(batch.IntervalBatch, "run", bypass)
    with pytest.raises(RuntimeError, match="^pickoffs"):
        _run(_sim("ftr", **NOISE))


def test_the_ftr_rate_noise_from_the_pickoffs_is_the_discrete_loops() -> None:
    """The closed loop's own rate scatter under pick-off noise: ``r s²/T²`` to 10 %.

    The reference is the simulated loop itself (resonator, demodulation, PI, the batched
    path with the demodulated errors), against :func:`ftr_pickoff_gains`' Lyapunov equation
    of the averaged plant; 3000 settled updates (the loop correlates the rate over ~5: the
    variance's own scatter is ~4 %). Without the pick-offs' share the estimator's rate
    variance is the thermal model's alone (here 1e-6 of it).
    """
    from vibrogyro_ros.core.estimators.loop_noise import ftr_pickoff_gains

    cfg = _sim("ftr", duration=32.0, **NOISE)
    _, _, rows = _run(cfg)
    T = cfg.control_samples_per_update * cfg.dt
    wl = cfg.control_config.loop_bandwidth(cfg.dt)
    err = rows[200:, COLUMN["rate"]] - cfg.omega_z
    r, a = ftr_pickoff_gains(eps=cfg.eps, bandwidth=wl, interval=T)
    sigma_d2 = 0.5 * (
        NOISE["pickoff_position_density"] ** 2 + (NOISE["pickoff_velocity_density"] / OMEGA) ** 2
    )
    s2 = sigma_d2 / (T * A * A)
    assert err.size >= 3000
    assert float(np.mean(err * err)) == pytest.approx(r * s2 / T**2, rel=0.1)
    assert 0.0 < a < 1.0
