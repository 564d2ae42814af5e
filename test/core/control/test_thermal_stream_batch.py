"""Thermal noise from a NormalStream takes the compiled batched loop, with the same draws.

sim_node's thermal noise is a :class:`~vibrogyro_ros.core.gaussian.NormalStream`. The
batch draws a block of it ahead and puts back what a batch that stops early did not use
(:meth:`NormalStream.put_back`), so the stream hands out the same numbers in the same
order as interval by interval. The reference is the numpy path
(``kernel.ENABLED = False``), which draws the stream interval by interval as before.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace
from typing import Any

import numpy as np
import pytest
from _closed_loop_sim import A, run_blocks, sim_config

from vibrogyro_ros.core.config import SimConfig
from vibrogyro_ros.core.control import batch, kernel
from vibrogyro_ros.core.gaussian import NormalStream, standard_normal
from vibrogyro_ros.core.sim_stream import SimCore

pytestmark = pytest.mark.skipif(not kernel.available(), reason="needs numba")


def _config(mode: str, **kw: Any) -> SimConfig:
    return sim_config(mode, **{"duration": 1.0, "thermal_noise": True, "noise_seed": 7, **kw})


def _run(cfg: SimConfig) -> tuple[np.ndarray, ...]:
    """States, forces, loop rows and the thermal stream's next draws after the run."""
    core = SimCore(config=cfg)
    st, fo, lp = run_blocks(core, "state", "force", "loop")
    after = core._sources().thermal.normal(16).copy()
    return st, fo, lp, after


def _counting(monkeypatch: pytest.MonkeyPatch) -> list[int]:
    """The intervals done by each compiled batch run, recorded."""
    done: list[int] = []
    orig = batch.IntervalBatch._run_compiled

    def spy(self: batch.IntervalBatch, *args: Any, **kw: Any) -> Any:
        out = orig(self, *args, **kw)
        done.append(len(out[0]))
        return out

    monkeypatch.setattr(batch.IntervalBatch, "_run_compiled", spy)
    return done


def _assert_close(run: tuple[np.ndarray, ...], ref: tuple[np.ndarray, ...]) -> None:
    st, fo, lp, after = run
    st0, fo0, lp0, after0 = ref
    # the very draws: the stream stands at the same place afterwards
    assert np.array_equal(after, after0)
    assert np.max(np.abs(st - st0), axis=0) == pytest.approx(0.0, abs=1e-12 * np.max(np.abs(st0)))
    assert np.max(np.abs(fo - fo0)) <= 1e-11 * np.max(np.abs(fo0))
    tol = 1e-10 * np.abs(lp0).max(axis=0) + 1e-12
    assert np.all(np.abs(lp - lp0).max(axis=0) <= tol)


@pytest.mark.parametrize("mode", ["ftr", "whole_angle"])
def test_a_thermal_run_takes_the_compiled_loop_with_the_same_draws(
    mode: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    cfg = _config(mode)
    monkeypatch.setattr(kernel, "ENABLED", False)
    ref = _run(cfg)  # the numpy path: the stream drawn interval by interval
    monkeypatch.setattr(kernel, "ENABLED", True)
    done = _counting(monkeypatch)
    run = _run(cfg)
    n = cfg.control_samples_per_update
    # all but the interval across each block boundary (the first block is 1 + 319 samples)
    assert sum(done) * n > 0.8 * run[0].shape[0]
    _assert_close(run, ref)
    quiet = _run(replace(cfg, thermal_noise=False))  # the noise is far above the agreement
    assert np.max(np.abs(run[0][:, :2] - quiet[0][:, :2])) > 1e-6 * A
    for size in (77, 4096):  # however cut into blocks
        _assert_close(_run(replace(cfg, batch_samples=size)), ref)


def test_a_compiled_batch_that_stops_early_puts_the_draws_back(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """Each compiled batch cut to 2 intervals: the rest of its draws go back to the stream."""
    cfg = _config("ftr", batch_samples=4096)
    monkeypatch.setattr(kernel, "ENABLED", False)
    ref = _run(cfg)
    monkeypatch.setattr(kernel, "ENABLED", True)
    cl = kernel.compiled()
    assert cl is not None
    orig: Callable[..., int] = cl.run

    def short(s: Any, g: Any, x0: Any, count: int, *rest: Any) -> int:
        return orig(s, g, x0, min(count, 2), *rest)

    monkeypatch.setattr(cl, "run", short)
    done = _counting(monkeypatch)
    run = _run(cfg)
    assert done and max(done) == 2 and len(done) > 10
    _assert_close(run, ref)


@pytest.mark.parametrize(("threaded", "scale"), [(False, None), (True, None), (False, (1.0, 3.0))])
def test_draws_put_back_are_handed_out_again(
    threaded: bool, scale: tuple[float, float] | None
) -> None:
    """Whatever is put back (in the buffer or across chunks), the sequence is unchanged."""
    from vibrogyro_ros.core.gaussian import NoiseWorker

    pool = NoiseWorker() if threaded else None
    try:
        stream = NormalStream(np.random.default_rng(3), chunk=64, worker=pool, pair_scale=scale)
        ref = standard_normal(np.random.default_rng(3), 4000, pair_scale=scale)
        got: list[np.ndarray] = []
        # (take, put back): within a chunk, across chunks, longer than a chunk, odd sizes
        for take, back in ((10, 4), (50, 50), (200, 150), (7, 3), (33, 0), (130, 129), (1, 1)):
            d = stream.normal(take).copy() if take % 2 else stream.normal(take)
            stream.put_back(d[take - back :])
            got.append(np.array(d[: take - back]))
        got.append(stream.normal(1000))
        flat = np.concatenate(got)
        assert np.array_equal(flat, ref[: flat.size])
    finally:
        if pool is not None:
            pool.shutdown()
