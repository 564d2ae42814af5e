"""The batched intervals of the stream give the sample-by-sample demodulated run to rounding.

:mod:`~vibrogyro_ros.core.control.batch` closes the loop on amplitudes computed from the
exact solution instead of from the samples; a ``measure`` (here the identity) takes every
interval through the per-sample path of the harmonic stepper and the demodulator, the
reference. Also with thermal noise (the same draws, made a block at once), and where the
batch stops at an interval it refuses (the noise stream rewound to it).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from _devices import AMPLITUDE, DT, OMEGA_N, config, isotropic

from vibrogyro_ros.core.control import LOOP_STATES, batch, run_closed_loop
from vibrogyro_ros.core.gaussian import NormalStream
from vibrogyro_ros.core.params import ThermalNoise

THERMAL = ThermalNoise(temperature=300.0, mass=2e-9)


def _both(q: float, mode: str, thermal: bool, spu: int = 32, n_updates: int = 300):  # type: ignore[no-untyped-def]
    p = isotropic(q, k_xx=OMEGA_N**2 * 1.001, k_xy=1e-4 * OMEGA_N**2, c_xy=0.01 * OMEGA_N / q)
    start = (AMPLITUDE, 0.0, 0.0, 0.0) if mode == "whole_angle" else (0.0,) * 4
    args = {
        "dt": DT, "n_updates": n_updates, "omega_z": 30.0, "state0": start,
        "thermal": THERMAL if thermal else None,
    }  # fmt: skip
    fast = run_closed_loop(
        p, config(mode, q, samples_per_update=spu), rng=np.random.default_rng(4), **args
    )  # type: ignore[arg-type]
    ref = run_closed_loop(
        p,
        config(mode, q, samples_per_update=spu),
        rng=np.random.default_rng(4),
        measure=lambda s: s,
        **args,
    )  # type: ignore[arg-type]
    return fast, ref


def _assert_same(fast, ref) -> None:  # type: ignore[no-untyped-def]
    assert np.max(np.abs(fast.state[:, :2] - ref.state[:, :2])) <= 1e-11 * AMPLITUDE
    assert np.max(np.abs(fast.state[:, 2:] - ref.state[:, 2:])) <= 1e-11 * AMPLITUDE * OMEGA_N
    assert np.max(np.abs(fast.force - ref.force)) <= 1e-11 * np.max(np.abs(ref.force))
    for name in LOOP_STATES:
        scale = max(1e-300, float(np.max(np.abs(ref.loop[name]))))
        assert np.max(np.abs(fast.loop[name] - ref.loop[name])) <= 1e-10 * scale, name


@pytest.mark.parametrize("mode", ["drive", "ftr", "whole_angle"])
@pytest.mark.parametrize("thermal", [False, True])
def test_batched_intervals_match_the_per_sample_path(mode: str, thermal: bool) -> None:
    fast, ref = _both(1e3, mode, thermal)
    _assert_same(fast, ref)
    if thermal:  # the noise is there, far above the agreement
        quiet, _ = _both(1e3, mode, False)
        assert np.max(np.abs(fast.state[:, :2] - quiet.state[:, :2])) > 1e-9 * AMPLITUDE


@pytest.mark.parametrize("thermal", [False, True])
def test_long_intervals_take_the_real_pair_products(thermal: bool) -> None:
    """320 samples an interval: the products with Ē as real (16, N) @ (N, 2) products."""
    fast, ref = _both(1e3, "whole_angle", thermal, spu=320, n_updates=40)
    _assert_same(fast, ref)


class _EverySeventhFails:
    """Stands in for the condition limit: every seventh interval is refused by the batch."""

    def __init__(self) -> None:
        self.calls = 0

    def __rmul__(self, other: float) -> float:
        self.calls += 1
        return 0.0 if self.calls % 7 == 0 else math.inf


def test_a_batch_that_stops_early_rewinds_the_noise_stream(monkeypatch: pytest.MonkeyPatch) -> None:
    """An interval the batch refuses goes to the per-interval path with the right draws."""
    limit = _EverySeventhFails()
    monkeypatch.setattr(batch, "MAX_CONDITION", limit)
    fast, ref = _both(1e3, "ftr", True)
    assert limit.calls == 300  # every interval tried by a batch, 42 refused
    _assert_same(fast, ref)


def test_a_normal_stream_source_draws_interval_by_interval() -> None:
    """A NormalStream feeds the batch (a block ahead on the compiled loop): same run."""
    p = isotropic(1e3, k_xy=1e-4 * OMEGA_N**2)
    kw = {"dt": DT, "n_updates": 100, "omega_z": 10.0, "thermal": THERMAL}
    fast = run_closed_loop(
        p, config("ftr", 1e3), rng=NormalStream(np.random.default_rng(8), chunk=256), **kw
    )  # type: ignore[arg-type]
    ref = run_closed_loop(
        p, config("ftr", 1e3), rng=NormalStream(np.random.default_rng(8), chunk=256),
        measure=lambda s: s, **kw,
    )  # type: ignore[arg-type]  # fmt: skip
    _assert_same(fast, ref)
