"""sim_node's error sources: off by default, each a parameter, reproducible from a seed.

Core level (SimConfig / SimCore, no DDS): validation names the parameter, the noise-free
default is the old simulation bit for bit, the published state is the measured one while the
truth stays the truth, the same seed gives the same batches however the blocks are asked
for. Node level (rclpy in this process): every noise parameter is declared with a descriptor
and a range, and runtime updates go through the same validators.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import fields, replace

import numpy as np
import pytest

from vibrogyro_ros.core.config import NOISE_FIELDS, SimConfig
from vibrogyro_ros.core.noise import PickoffNoise, TemperatureModel
from vibrogyro_ros.core.params import BOLTZMANN
from vibrogyro_ros.core.propagator import Propagator
from vibrogyro_ros.core.sim_stream import SimBlock, SimCore

pytestmark = pytest.mark.timeout(120)

#: A forced-mode device small enough to run in milliseconds (as config/forced.yaml).
FORCED = {
    "mode": "forced",
    "omega_n": 2.0 * math.pi * 100.0,
    "eps": 20.0,
    "drive_amplitude": 1.0,
    "rate_source": "parameter",
    "omega_z": 1.5,
    "initial_state": (0.0, 0.0, 0.0, 0.0),
    "duration": 0.25,
    "batch_samples": 320,
}


def _blocks(cfg: SimConfig) -> list[SimBlock]:
    core = SimCore(config=cfg)
    out = []
    while (b := core.next_block()) is not None:
        out.append(b)
    return out


def _stack(blocks: list[SimBlock], what: str) -> np.ndarray:
    if what == "truth":
        return np.concatenate([b.truth for b in blocks])
    return np.concatenate([getattr(b, what) for b in blocks])


def test_noise_fields_are_the_presets_names_and_default_off() -> None:
    assert set(NOISE_FIELDS) <= {f.name for f in fields(SimConfig)}
    d = SimConfig()
    assert not d.draws_random and not d.measures and not d.drive_noisy
    assert d.thermal is None
    assert d.true_params is d.params


def test_default_path_is_the_noise_free_simulation_bit_for_bit() -> None:
    base = SimConfig(**FORCED)
    # explicit "off" values, another seed, a neutral temperature model: still no draw
    off = replace(base, noise_seed=12345, temperature=350.0, mass=3e-6, drive_noise_hold=7)
    core = SimCore(config=off)
    a, b = _blocks(base), []
    while (blk := core.next_block()) is not None:
        b.append(blk)
    assert core._noise is None  # no random stream was ever created
    for x, y in zip(a, b, strict=True):
        assert x.true_state is None and y.true_state is None
        for name in ("t", "state", "force", "omega", "phi"):
            assert np.array_equal(getattr(x, name), getattr(y, name))
    # and it is the plain propagator's run, stepped block by block
    p = Propagator(base.params, dt=base.dt, drive=base.drive_at(), omega_z0=1.5)
    sizes = [a[0].t.size - 1] + [blk.t.size for blk in a[1:]]
    ref = np.concatenate([p.step(np.full(m, 1.5)).state for m in sizes])
    assert np.array_equal(_stack(a, "state")[1:], ref)


@pytest.mark.parametrize(
    ("kw", "name"),
    [
        ({"pickoff_position_density": -1.0}, "pickoff_position_density"),
        ({"pickoff_velocity_density": math.nan}, "pickoff_velocity_density"),
        ({"adc_position_lsb": -1e-9}, "adc_position_lsb"),
        ({"adc_velocity_lsb": 2.0, "adc_velocity_full_scale": 1.0}, "adc_velocity_lsb"),
        ({"adc_position_full_scale": -1.0}, "adc_position_full_scale"),
        ({"drive_amplitude_noise": -1.0}, "drive_amplitude_noise"),
        ({"drive_phase_noise": math.inf}, "drive_phase_noise"),
        ({"drive_noise_hold": 0}, "drive_noise_hold"),
        ({"drive_noise_hold": 2.5}, "drive_noise_hold"),
        ({"temperature": 0.0}, "temperature"),
        ({"mass": -1.0}, "mass"),
        ({"reference_temperature": -5.0}, "reference_temperature"),
        ({"temperature_coeff_omega_n": math.nan}, "temperature_coeff_omega_n"),
        ({"temperature_coeff_eps": math.inf}, "temperature_coeff_eps"),
        ({"temperature_coeff_omega_n": -0.01, "temperature": 500.0}, "temperature"),
        ({"noise_seed": -1}, "noise_seed"),
        ({"thermal_noise": 1}, "thermal_noise"),
    ],
)
def test_bad_noise_parameters_are_refused_naming_the_parameter(
    kw: dict[str, object], name: str
) -> None:
    with pytest.raises(ValueError, match=rf"^{name}:"):
        SimConfig(**{**FORCED, **kw})  # type: ignore[arg-type]


def test_thermal_noise_needs_damping() -> None:
    with pytest.raises(ValueError, match="^thermal_noise:"):
        SimConfig(mode="rate", eps=0.0, thermal_noise=True)


def test_pickoff_noise_is_measured_only_and_the_truth_is_untouched() -> None:
    dens = (2e-9, 3e-7)
    cfg = SimConfig(
        **FORCED, pickoff_position_density=dens[0], pickoff_velocity_density=dens[1], noise_seed=3
    )
    quiet = _blocks(SimConfig(**FORCED))
    noisy = _blocks(cfg)
    # pick-off noise does not act on the resonator: the truth is the noise-free run exactly
    assert np.array_equal(_stack(noisy, "truth"), _stack(quiet, "state"))
    assert np.array_equal(_stack(noisy, "force"), _stack(quiet, "force"))
    assert np.array_equal(_stack(noisy, "phi"), _stack(quiet, "phi"))
    err = _stack(noisy, "state") - _stack(noisy, "truth")
    n = err.shape[0]
    sig = PickoffNoise(position_density=dens[0], velocity_density=dens[1]).sigmas(dt=cfg.dt)
    # sample std of n Gaussian draws: relative standard error 1/sqrt(2n) (n ~ 800: 2.5 %);
    # 5 standard errors
    rel = err.std(axis=0) / sig
    assert np.all(np.abs(rel - 1.0) < 5.0 / math.sqrt(2 * n)), rel
    assert np.all(np.abs(err.mean(axis=0)) < 5.0 * sig / math.sqrt(n))


def test_adc_rounds_and_saturates_the_published_state() -> None:
    lsb, fs = 1e-6, 5e-5
    cfg = SimConfig(**FORCED, adc_position_lsb=lsb, adc_position_full_scale=fs)
    assert not cfg.draws_random  # a noise-free ADC draws nothing
    blocks = _blocks(cfg)
    pos = _stack(blocks, "state")[:, :2]
    true = _stack(blocks, "truth")[:, :2]
    assert np.max(np.abs(true)) > fs  # the drive axis swings past full scale
    assert np.allclose(pos / lsb, np.rint(pos / lsb), atol=1e-9)
    assert np.max(np.abs(pos)) <= fs
    # beyond full scale the output is the full scale, with the input's sign
    sat = np.abs(true) > fs + lsb
    assert np.any(sat)
    assert np.array_equal(pos[sat], np.sign(true[sat]) * fs)
    inside = np.abs(true) < fs - lsb
    assert np.max(np.abs(pos - true)[inside]) <= 0.5 * lsb * (1 + 1e-9)
    # velocities are not quantized (velocity_lsb 0, no full scale)
    assert np.array_equal(_stack(blocks, "state")[:, 2:], _stack(blocks, "truth")[:, 2:])


def test_same_seed_same_batches_whatever_the_knot_arrival() -> None:
    """Every random source on: knots in other chunks, same batches; another seed differs.

    The profile knots arrive one by one or seven at a time (as DDS may deliver them).
    """
    kw = {
        **FORCED,
        "rate_source": "profile",
        "thermal_noise": True,
        "mass": 1e-12,
        "pickoff_position_density": 1e-9,
        "pickoff_velocity_density": 1e-7,
        "adc_position_lsb": 1e-9,
        "drive_amplitude_noise": 1e-3,
        "drive_phase_noise": 1e-3,
        "drive_noise_hold": 100,
        "noise_seed": 11,
    }
    knots = [(0.01 * i, 1.5 + 0.5 * math.sin(0.3 * i)) for i in range(30)]

    def run(cfg: SimConfig, chunk: int) -> list[SimBlock]:
        core = SimCore(config=cfg)
        out = []
        for i in range(0, len(knots), chunk):
            for t, w in knots[i : i + chunk]:
                assert core.push_knot(t, w) is None
            while (b := core.next_block()) is not None:
                out.append(b)
        return out

    cfg = SimConfig(**kw)  # type: ignore[arg-type]
    a, b = run(cfg, 1), run(cfg, 7)
    assert len(a) == len(b) and len(a) >= 2
    for x, y in zip(a, b, strict=True):
        for name in ("t", "state", "force", "phi", "truth"):
            assert np.array_equal(getattr(x, name), getattr(y, name))
    c = run(replace(cfg, noise_seed=12), 7)
    assert not np.array_equal(_stack(a, "state"), _stack(c, "state"))
    assert not np.array_equal(_stack(a, "truth"), _stack(c, "truth"))


def test_the_noise_does_not_depend_on_the_batch_size() -> None:
    """320- and 77-sample blocks get the same draws.

    Each source has its own stream, consumed in sample order. The states agree to the
    filter's rounding (which depends on the block split); another seed moves them by the
    noise itself.
    """
    kw = {
        **FORCED,
        "thermal_noise": True,
        "mass": 1e-12,
        "pickoff_position_density": 1e-9,
        "pickoff_velocity_density": 1e-7,
        "drive_amplitude_noise": 1e-3,
        "drive_phase_noise": 1e-3,
        "drive_noise_hold": 100,
        "noise_seed": 21,
    }
    a = _blocks(SimConfig(**kw))  # type: ignore[arg-type]
    b = _blocks(SimConfig(**{**kw, "batch_samples": 77}))  # type: ignore[arg-type]
    c = _blocks(SimConfig(**{**kw, "noise_seed": 22}))  # type: ignore[arg-type]
    assert np.array_equal(_stack(a, "t"), _stack(b, "t"))
    for what in ("truth", "state"):
        sa, sb, sc = (_stack(x, what) for x in (a, b, c))
        scale = np.max(np.abs(sa), axis=0)
        assert np.all(np.max(np.abs(sa - sb), axis=0) < 1e-12 * scale), what
        # the noise itself: orders of magnitude above that rounding
        assert np.all(np.max(np.abs(sa - sc), axis=0) > 1e-6 * scale), what


def test_under_a_varying_rate_the_batch_size_moves_the_noise_only_by_its_covariance() -> None:
    """The same draws; the thermal covariance follows each block's mean Ωz.

    Its Cholesky factor changes with the covariance continuously, so 320- and 77-sample
    blocks agree to ~1e-6 of the state (the covariance's own dependence on Ωz through
    iεΩz). The eigh factor it replaced turned the x/y draws freely from block to block:
    3 % apart.
    """
    knots = [(0.01 * i, 1.5 + 0.5 * math.sin(0.3 * i)) for i in range(30)]
    kw = {**FORCED, "rate_source": "profile", "thermal_noise": True, "mass": 1e-12}

    def run(**over: object) -> np.ndarray:
        core = SimCore(config=SimConfig(**{**kw, **over}))  # type: ignore[arg-type]
        for t, w in knots:
            assert core.push_knot(t, w) is None
        out = []
        while (b := core.next_block()) is not None:
            out.append(b)
        return _stack(out, "truth")

    a, b, c = run(noise_seed=21), run(noise_seed=21, batch_samples=77), run(noise_seed=22)
    n = min(len(a), len(b), len(c))
    assert n > 800
    scale = np.max(np.abs(a[:n]), axis=0)
    assert np.all(np.max(np.abs(a[:n] - b[:n]), axis=0) < 1e-5 * scale)
    assert np.all(np.max(np.abs(a[:n] - c[:n]), axis=0) > 1e-3 * scale)


def test_thermal_motion_has_the_equipartition_variance() -> None:
    """Free resonator at rest, thermal force noise only: ⟨x²⟩ = k_B T / (m ωn²) per axis."""
    wn, eps, temp, mass = 2.0 * math.pi * 100.0, 20.0, 300.0, 1e-12
    cfg = SimConfig(
        mode="rate",
        omega_n=wn,
        eps=eps,
        rate_source="parameter",
        initial_state=(0.0, 0.0, 0.0, 0.0),
        duration=40.0,
        batch_samples=32000,
        thermal_noise=True,
        temperature=temp,
        mass=mass,
        noise_seed=5,
    )
    assert not cfg.measures  # thermal noise moves the truth; published = truth
    blocks = _blocks(cfg)
    x = _stack(blocks, "state")
    keep = x[_stack(blocks, "t") > 10.0 / eps]  # after the 2/eps build-up, 5 times over
    var = np.mean(keep[:, :2] ** 2, axis=0)
    ref = BOLTZMANN * temp / (mass * wn * wn)
    # ~ (40 - 0.5) s / (2/eps = 0.1 s) = 395 correlation times per axis: relative standard
    # error of the variance ~ sqrt(2 / 395) = 7 %; accept 3.5 of them (25 %)
    assert np.all(np.abs(var / ref - 1.0) < 0.25), var / ref
    vvar = np.mean(keep[:, 2:] ** 2, axis=0)
    assert np.all(np.abs(vvar / (BOLTZMANN * temp / mass) - 1.0) < 0.25)


def test_temperature_moves_the_simulated_resonator_not_the_grid() -> None:
    kw = {
        **FORCED,
        "temperature": 320.0,
        "reference_temperature": 300.0,
        "temperature_coeff_omega_n": -1e-3,
        "temperature_coeff_eps": 1e-2,
    }
    cfg = SimConfig(**kw)  # type: ignore[arg-type]
    nominal = SimConfig(**FORCED)
    assert cfg.dt == nominal.dt and cfg.params == nominal.params
    model = TemperatureModel(
        reference_temperature=300.0, omega_n_coefficient=-1e-3, eps_coefficient=1e-2
    )
    assert cfg.true_params == model.params_at(nominal.params, temperature=320.0)
    assert cfg.true_params.omega_n == pytest.approx(nominal.params.omega_n * 0.98, rel=1e-12)
    assert not cfg.draws_random  # deterministic: no generator
    blocks = _blocks(cfg)
    p = Propagator(cfg.true_params, dt=cfg.dt, drive=cfg.drive_at(), omega_z0=1.5)
    sizes = [blocks[0].t.size - 1] + [b.t.size for b in blocks[1:]]
    ref = np.concatenate([p.step(np.full(m, 1.5)).state for m in sizes])
    assert np.array_equal(_stack(blocks, "state")[1:], ref)
    assert not np.allclose(_stack(blocks, "state"), _stack(_blocks(nominal), "state"))


def test_temperature_update_applies_from_the_next_block() -> None:
    kw = {**FORCED, "temperature_coeff_omega_n": -1e-3, "duration": 0.1}
    core = SimCore(config=SimConfig(**kw))  # type: ignore[arg-type]
    first = core.next_block()
    assert first is not None
    warm = SimConfig(**{**kw, "temperature": 310.0})  # type: ignore[arg-type]
    core.reconfigure(warm)
    second = core.next_block()
    assert second is not None
    # the continuation of the first block's end state by the warm resonator
    ref = Propagator(
        warm.true_params,
        dt=warm.dt,
        state0=first.state[-1],
        t0=float(first.t[-1]),
        omega_z0=1.5,
        phi0=float(first.phi[-1]),
        drive=warm.drive_at(),
    )
    assert np.allclose(
        second.state, ref.step(np.full(second.t.size, 1.5)).state, rtol=0, atol=1e-15
    )
    with pytest.raises(ValueError, match="^noise_seed:"):
        core.reconfigure(replace(warm, noise_seed=9))


def test_drive_noise_is_held_per_interval_and_independent_of_the_batch_size() -> None:
    hold = 50
    # 5 s: 320 holds, so the std of the held values has a standard error of 1/sqrt(640) = 4 %
    kw = {
        **FORCED,
        "duration": 5.0,
        "drive_amplitude_noise": 0.05,
        "drive_noise_hold": hold,
        "noise_seed": 2,
    }
    cfg = SimConfig(**kw)  # type: ignore[arg-type]
    assert cfg.drive_noisy and cfg.draws_random and not cfg.measures
    blocks = _blocks(cfg)
    t = _stack(blocks, "t")
    fy = _stack(blocks, "force")[:, 1]
    w = cfg.params.omega_n
    carrier = cfg.drive_amplitude * np.sin(w * t)
    ok = np.abs(np.sin(w * t)) > 0.2
    ratio = fy[ok] / carrier[ok]  # 1 + alpha of the sample's hold interval
    k = np.rint(t / cfg.dt).astype(int)[ok]
    interval = np.maximum(k - 1, 0) // hold  # sample 0 belongs to interval 0
    for j in np.unique(interval)[:20]:
        r = ratio[interval == j]
        assert np.ptp(r) < 1e-9, j  # constant within the interval
    per = np.array([ratio[interval == j][0] for j in np.unique(interval)])
    assert np.std(per) > 0.0
    # density 0.05/sqrt(Hz) held over hold·dt: sigma = 0.05 / sqrt(hold dt)
    sigma = 0.05 / math.sqrt(hold * cfg.dt)
    assert per.size >= 320
    assert np.std(per - 1.0) == pytest.approx(sigma, rel=0.2)  # 5 standard errors
    # the holds are on the sample grid and only the drive draws: another batch size, the
    # same run (to rounding of the split steps; over the first 0.25 s, where the carrier's
    # phase ωt stays below 160 rad)
    short = replace(cfg, duration=0.25)
    one, other = _blocks(short), _blocks(replace(short, batch_samples=77))
    assert np.allclose(_stack(other, "force"), _stack(one, "force"), rtol=0, atol=1e-12)
    assert np.allclose(_stack(other, "state"), _stack(one, "state"), rtol=0, atol=1e-12)


def test_identify_mode_runs_with_all_sources_on() -> None:
    quiet = SimConfig(
        mode="identify",
        omega_n=math.sqrt(10.45),
        h=0.5,
        k_xy=0.5,
        eps=2.0,
        drive_amplitude=1.0,
        identify_periods=5.0,
    )
    cfg = replace(
        quiet,
        thermal_noise=True,
        mass=1e-10,
        pickoff_position_density=1e-6,
        pickoff_velocity_density=1e-6,
        adc_position_lsb=1e-7,
        adc_velocity_lsb=1e-7,
        drive_amplitude_noise=1e-3,
        drive_phase_noise=1e-3,
        drive_noise_hold=64,
        temperature=310.0,
        temperature_coeff_omega_n=-30e-6,
        temperature_coeff_eps=1e-3,
        noise_seed=1,
    )
    assert cfg.draws_random and cfg.measures and cfg.drive_noisy
    blocks = _blocks(cfg)
    t = _stack(blocks, "t")
    assert np.allclose(np.diff(t), cfg.dt)
    assert np.all(np.isfinite(_stack(blocks, "state")))
    again = _blocks(cfg)
    assert np.array_equal(_stack(blocks, "state"), _stack(again, "state"))
    # the sources reach the run: the true motion (thermal, drive, temperature) leaves the
    # quiet run's, the published state has pick-off noise on all four channels, on the
    # ADC's grid
    noiseless = _blocks(quiet)
    truth, state = _stack(blocks, "truth"), _stack(blocks, "state")
    assert np.max(np.abs(truth - _stack(noiseless, "truth"))) > 1e-6
    assert np.all(np.max(np.abs(state - truth), axis=0) > 1e-7)
    assert np.allclose(state / 1e-7, np.rint(state / 1e-7), rtol=0, atol=1e-6)


# --------------------------------------------------------------------------- node level
@pytest.fixture
def ctx() -> Iterator[object]:
    # only the node tests need ROS: the core tests above run without it
    rclpy = pytest.importorskip("rclpy")
    from rclpy.context import Context

    c = Context()
    rclpy.init(context=c, args=[])
    yield c
    c.try_shutdown()


def test_node_declares_every_noise_parameter_with_descriptor_and_range(ctx: object) -> None:
    from rcl_interfaces.msg import ParameterType

    from vibrogyro_ros.nodes.sim_node import SIM_PARAMS, SimNode

    specs = {p.name: p for p in SIM_PARAMS}
    assert set(NOISE_FIELDS) <= set(specs)
    d = SimConfig()
    node = SimNode(context=ctx)
    try:
        for name in NOISE_FIELDS:
            assert specs[name].default == getattr(d, name)
            desc = node.describe_parameter(name)
            assert desc.description, name
            value = node.get_parameter(name).value
            assert value == getattr(d, name), name
            if desc.type == ParameterType.PARAMETER_DOUBLE:
                assert desc.floating_point_range, name
            elif desc.type == ParameterType.PARAMETER_INTEGER:
                assert desc.integer_range, name
            else:
                assert desc.type == ParameterType.PARAMETER_BOOL, name
        assert not node._core.config.draws_random
    finally:
        node.destroy_node()


def test_node_runtime_updates_use_the_same_validators(ctx: object) -> None:
    from rclpy.parameter import Parameter

    from vibrogyro_ros.nodes.sim_node import SimNode

    node = SimNode(
        context=ctx,
        parameter_overrides=[Parameter("adc_position_full_scale", value=1e-3)],
    )
    try:
        # out of the descriptor's range: refused by ROS
        r = node.set_parameters([Parameter("pickoff_position_density", value=-1.0)])[0]
        assert not r.successful
        # inside the range but rejected by the core's Quantizer: the validator's message
        r = node.set_parameters([Parameter("adc_position_lsb", value=2e-3)])[0]
        assert not r.successful and r.reason.startswith("adc_position_lsb:"), r.reason
        # read-only physics
        r = node.set_parameters([Parameter("noise_seed", value=3)])[0]
        assert not r.successful
        r = node.set_parameters([Parameter("thermal_noise", value=True)])[0]
        assert not r.successful
        # accepted: the core's configuration follows
        r = node.set_parameters([Parameter("temperature", value=310.0)])[0]
        assert r.successful, r.reason
        r = node.set_parameters([Parameter("pickoff_position_density", value=1e-9)])[0]
        assert r.successful, r.reason
        cfg = node._core.config
        assert cfg.temperature == 310.0 and cfg.pickoff_position_density == 1e-9
        assert cfg.measures
    finally:
        node.destroy_node()
