"""Box–Muller draws: the N(0, 1) law (KS, moments, tails), independence, determinism, scaling.

And :class:`NormalStream`: the same sequence as one large draw, however it is asked for and
whether or not a worker thread draws it ahead.
"""

from __future__ import annotations

import math
from concurrent.futures import ThreadPoolExecutor
from contextlib import contextmanager

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import stats

from vibrogyro_ros.core.gaussian import (
    MAX_RADIUS,
    NoiseWorker,
    NormalStream,
    draw_normal,
    standard_normal,
)

N = 2_000_000


@contextmanager
def _worker():
    pool = NoiseWorker()
    try:
        yield pool
    finally:
        pool.shutdown()


@pytest.fixture(scope="module")
def draws():
    return standard_normal(np.random.default_rng(2026), N)


def test_kolmogorov_smirnov_against_the_normal_law(draws):
    # Fixed seed; at 2e6 draws the KS test resolves a CDF error of ~1e-3 at the 1 % level.
    assert stats.kstest(draws, "norm").pvalue > 0.01
    # Each Box–Muller branch on its own is normal too.
    assert stats.kstest(draws[0::2], "norm").pvalue > 0.01
    assert stats.kstest(draws[1::2], "norm").pvalue > 0.01


def test_moments_and_tails(draws):
    se = 1.0 / math.sqrt(N)
    assert abs(np.mean(draws)) < 4.5 * se
    assert abs(np.var(draws) - 1.0) < 4.5 * math.sqrt(2.0) * se
    assert abs(np.mean(draws**4) - 3.0) < 4.5 * math.sqrt(96.0) * se
    assert abs(stats.skew(draws)) < 4.5 * math.sqrt(6.0) * se
    # Tails: P(|z| > 4) = 6.3e-5, ~127 expected; a Poisson count within ±4.5σ.
    expected = N * 2 * stats.norm.sf(4.0)
    count = int(np.sum(np.abs(draws) > 4.0))
    assert abs(count - expected) < 4.5 * math.sqrt(expected)


def test_branches_and_neighbours_are_uncorrelated(draws):
    se = 1.0 / math.sqrt(N // 2)
    cos_b, sin_b = draws[0::2], draws[1::2]
    # Same pair (same radius): uncorrelated, and so are their squares (independence, not
    # only zero correlation: r² cos², r² sin² would correlate for a wrong radius law).
    assert abs(np.mean(cos_b * sin_b)) < 4.5 * se
    assert abs(np.corrcoef(cos_b**2, sin_b**2)[0, 1]) < 4.5 * se
    # Neighbours in the flat stream (N − 1 products; within and across pairs).
    assert abs(np.corrcoef(draws[:-1], draws[1:])[0, 1]) < 4.5 / math.sqrt(N - 1)


def test_deterministic_from_the_seed_and_shaped():
    a = standard_normal(np.random.default_rng(7), (1001, 4))
    b = standard_normal(np.random.default_rng(7), (1001, 4))
    assert a.shape == (1001, 4) and a.dtype == np.float64
    assert np.array_equal(a, b)
    assert np.all(np.isfinite(a))
    assert standard_normal(np.random.default_rng(7), 0).shape == (0,)
    assert standard_normal(np.random.default_rng(7), 1).shape == (1,)
    with pytest.raises(ValueError, match="^shape:"):
        standard_normal(np.random.default_rng(7), (-1, 4))
    # an out array of another dtype is refused, not filled with truncated draws
    with pytest.raises(ValueError, match="^out:"):
        standard_normal(np.random.default_rng(7), (4,), out=np.empty(4, dtype=np.int64))


def test_blocks_of_even_size_continue_the_stream():
    whole = standard_normal(np.random.default_rng(3), 4000)
    rng = np.random.default_rng(3)
    parts = [standard_normal(rng, k) for k in (2800, 4, 1196)]
    assert np.array_equal(np.concatenate(parts), whole)


def test_extreme_words_give_finite_draws():
    class Words:
        # Word 0: all ones (k = 2^44 − 1, v = 1 − 2^-45 exactly, 1 in float32: r = 0, the
        # largest angle);
        # word 1: zero (k = 0, the smallest v = 2^-45, the largest radius, θ = 0).
        def random_raw(self, size):
            out = np.zeros(size, dtype=np.uint64)
            out[0] = np.uint64(2**64 - 1)
            return out

    class Edge:
        bit_generator = Words()

    z = standard_normal(Edge(), 4)  # type: ignore[arg-type]
    assert np.all(np.isfinite(z))
    assert z[0] == 0.0 and z[1] == 0.0
    assert z[2] == pytest.approx(MAX_RADIUS, rel=1e-6) and z[3] == 0.0
    assert pytest.approx(7.8983, abs=1e-4) == MAX_RADIUS  # √(90 ln 2), the tail's cut


def test_pair_scale_scales_each_pair_and_is_checked():
    rng = np.random.default_rng(11)
    plain = standard_normal(np.random.default_rng(11), (1000, 4))
    scaled = standard_normal(rng, (1000, 4), pair_scale=(3.0, 0.5))
    # Pairs (x, y) and (ẋ, ẏ) of each row: the same draws times 3 and 0.5 (float32 radius).
    np.testing.assert_allclose(scaled[:, :2], 3.0 * plain[:, :2], rtol=1e-6, atol=1e-12)
    np.testing.assert_allclose(scaled[:, 2:], 0.5 * plain[:, 2:], rtol=1e-6, atol=1e-12)
    assert np.array_equal(
        standard_normal(np.random.default_rng(1), 4, pair_scale=(0.0,)), np.zeros(4)
    )
    for bad in ((), (1.0, 2.0, 3.0), (-1.0,), (math.nan,), (math.inf, 1.0)):
        with pytest.raises(ValueError, match="^pair_scale:"):
            standard_normal(np.random.default_rng(1), (10, 4), pair_scale=bad)
    with pytest.raises(ValueError, match="^pair_scale:"):
        standard_normal(np.random.default_rng(1), 6, pair_scale=(1.0, 2.0))


def test_one_word_per_pair_of_the_stream():
    # The draws use the generator's raw words one per pair: after 1000 draws the stream
    # has advanced by exactly 500 words.
    rng = np.random.default_rng(5)
    standard_normal(rng, 1000)
    ref = np.random.default_rng(5)
    ref.bit_generator.random_raw(500)
    assert rng.bit_generator.random_raw(3).tolist() == ref.bit_generator.random_raw(3).tolist()


@settings(max_examples=60, deadline=None)
@given(
    sizes=st.lists(st.integers(min_value=0, max_value=300), min_size=1, max_size=25),
    chunk=st.sampled_from([2, 6, 64, 256]),
)
def test_a_stream_hands_out_one_large_draw_in_order(sizes, chunk):
    # Any request sizes, odd ones and ones longer than the chunk included: the pieces,
    # concatenated, are the single draw of their total from the same seed.
    stream = NormalStream(np.random.default_rng(17), chunk=chunk)
    parts = [stream.normal(k) for k in sizes]
    total = sum(sizes)
    # the whole draw is even-sized; its first `total` values are the stream's
    whole = standard_normal(np.random.default_rng(17), total + total % 2)[:total]
    assert np.array_equal(np.concatenate(parts), whole)


@settings(max_examples=40, deadline=None)
@given(
    sizes=st.lists(st.integers(min_value=0, max_value=300), min_size=1, max_size=25),
    chunk=st.sampled_from([2, 6, 64, 256]),
    ahead=st.integers(min_value=1, max_value=3),
)
def test_a_worker_draws_the_same_sequence_ahead(sizes, chunk, ahead):
    # Two streams on one worker thread, asked in turn, with and without ``out``: each is
    # its own Generator's single draw, as without the worker.
    with _worker() as pool:
        a = NormalStream(np.random.default_rng(17), chunk=chunk, worker=pool, ahead=ahead)
        b = NormalStream(np.random.default_rng(18), chunk=chunk, worker=pool, ahead=ahead)
        parts_a, parts_b = [], []
        for i, k in enumerate(sizes):
            parts_a.append(a.normal(k) if i % 2 else a.normal(k, out=np.empty(k)))
            parts_b.append(b.normal((k, 1)).ravel())
    total = sum(sizes)
    for parts, seed in ((parts_a, 17), (parts_b, 18)):
        whole = standard_normal(np.random.default_rng(seed), total + total % 2)[:total]
        assert np.array_equal(np.concatenate(parts), whole)


@settings(max_examples=40, deadline=None)
@given(
    sizes=st.lists(st.integers(min_value=1, max_value=300), min_size=1, max_size=20),
    chunk=st.sampled_from([2, 6, 64, 256]),
    threaded=st.booleans(),
)
def test_a_stream_told_its_total_draws_no_more_and_the_same(sizes, chunk, threaded):
    # With ``total`` (the consumer's whole need, an odd one included) the values are the
    # same, and the Generator has made exactly the draws asked for (rounded up to a pair):
    # nothing is left running on the worker afterwards.
    total = sum(sizes)
    rng = np.random.default_rng(23)
    with _worker() as pool:
        stream = NormalStream(rng, chunk=chunk, worker=pool if threaded else None, total=total)
        stream.start(first=2 * (sizes[0] // 2 + 1))  # a first chunk of its own size
        parts = [stream.normal(k) for k in sizes]
    whole = standard_normal(np.random.default_rng(23), total + total % 2)
    assert np.array_equal(np.concatenate(parts), whole[:total])
    ref = np.random.default_rng(23)
    ref.bit_generator.random_raw((total + total % 2) // 2)
    assert rng.bit_generator.random_raw(2).tolist() == ref.bit_generator.random_raw(2).tolist()
    # beyond its total a stream still serves, on demand, the same sequence
    short = NormalStream(np.random.default_rng(5), chunk=4, total=3)
    served = np.concatenate([short.normal(3), short.normal(5)])
    assert np.array_equal(served, standard_normal(np.random.default_rng(5), 8))


@settings(max_examples=30, deadline=None)
@given(
    rows=st.lists(st.integers(min_value=1, max_value=80), min_size=1, max_size=15),
    chunk_rows=st.sampled_from([1, 3, 16]),
    threaded=st.booleans(),
)
def test_a_scaled_stream_is_the_scaled_draw_in_rows(rows, chunk_rows, threaded):
    # pair_scale folded into the radius: asked in rows of four, the stream is the single
    # scaled draw, the first pair of each row at s0 and the second at s1.
    scale = (2.0, 0.25)
    total = 4 * sum(rows)
    with _worker() as pool:
        stream = NormalStream(
            np.random.default_rng(31),
            chunk=4 * chunk_rows,
            worker=pool if threaded else None,
            total=total,
            pair_scale=scale,
        )
        stream.start(first=4)
        parts = [stream.normal((r, 4)) for r in rows]
    whole = standard_normal(np.random.default_rng(31), (total // 4, 4), pair_scale=scale)
    assert np.array_equal(np.concatenate(parts), whole)
    unit = standard_normal(np.random.default_rng(31), (total // 4, 4))
    np.testing.assert_allclose(whole, unit * np.array([2.0, 2.0, 0.25, 0.25]), rtol=1e-6)


def test_a_stream_hands_out_views_once():
    # Requests within a chunk are views of it, never of the same values twice: a consumer
    # may scale its draws in place without touching the next ones.
    stream = NormalStream(np.random.default_rng(3), chunk=64)
    first = stream.normal((4, 4))
    first *= 0.0
    second = stream.normal((4, 4))
    assert np.shares_memory(first, stream._buf) and np.shares_memory(second, stream._buf)
    assert not np.shares_memory(first, second)
    assert np.array_equal(second.ravel(), standard_normal(np.random.default_rng(3), 32)[16:])


def test_a_stream_fills_shapes_and_out_and_refuses_bad_input():
    stream = NormalStream(np.random.default_rng(4), chunk=8)
    a = stream.normal((3, 4))
    out = np.empty((5, 2))
    b = stream.normal((5, 2), out=out)
    assert b is out and a.shape == (3, 4)
    whole = standard_normal(np.random.default_rng(4), 22)
    assert np.array_equal(np.concatenate((a.ravel(), b.ravel())), whole)
    # draw_normal dispatches: a stream continues itself, a Generator draws afresh
    after = standard_normal(np.random.default_rng(4), 24)[22:]
    assert np.array_equal(draw_normal(stream, 2), after)
    fresh = standard_normal(np.random.default_rng(9), (2, 2))
    assert np.array_equal(draw_normal(np.random.default_rng(9), (2, 2)), fresh)
    with pytest.raises(ValueError, match="^rng:"):
        NormalStream(np.random.PCG64(1))  # a bit generator, not a Generator
    for chunk in (0, 1, 7, 2.0, True):
        with pytest.raises(ValueError, match="^chunk:"):
            NormalStream(np.random.default_rng(1), chunk=chunk)
    for ahead in (0, -1, 1.0, True):
        with pytest.raises(ValueError, match="^ahead:"):
            NormalStream(np.random.default_rng(1), ahead=ahead)
    for total in (-1, 2.0, True):
        with pytest.raises(ValueError, match="^total:"):
            NormalStream(np.random.default_rng(1), total=total)
    for first in (0, 3, 2.0, True):
        with pytest.raises(ValueError, match="^first:"):
            stream.start(first=first)
    with pytest.raises(ValueError, match="^chunk:"):
        NormalStream(np.random.default_rng(1), chunk=6, pair_scale=(1.0, 2.0))
    with pytest.raises(ValueError, match="^pair_scale:"):
        NormalStream(np.random.default_rng(1), chunk=8, pair_scale=(1.0, -2.0))
    with pytest.raises(ValueError, match="^first:"):
        NormalStream(np.random.default_rng(1), chunk=8, pair_scale=(1.0, 2.0)).start(first=6)
    with pytest.raises(ValueError, match="^shape:"):
        stream.normal((-1, 4))
    with pytest.raises(ValueError, match="^out:"):
        stream.normal((2, 2), out=np.empty((2, 2), dtype=np.float32))
    with pytest.raises(ValueError, match="^out:"):
        stream.normal((2, 2), out=np.empty((4, 2))[::2])
    # Only the one-thread NoiseWorker: a pool of two drew one Generator's chunks at once,
    # out of order, and a process pool drew the same chunk twice from a pickled copy.
    with ThreadPoolExecutor(max_workers=1) as pool, pytest.raises(ValueError, match="^worker:"):
        NormalStream(np.random.default_rng(1), worker=pool)


def test_closing_a_stream_leaves_nothing_on_the_worker_and_ends_it():
    with _worker() as pool:
        stream = NormalStream(np.random.default_rng(6), chunk=1 << 16, worker=pool, ahead=3)
        stream.normal(10)  # one chunk handed out, three pending
        pending = list(stream._pending)
        assert len(pending) == 3
        stream.close()
        assert all(f.done() for f in pending) and not stream._pending
        with pytest.raises(ValueError, match="^stream: closed"):
            stream.normal(2)
        assert pool.submit(lambda: 7).result() == 7  # the worker is free again
