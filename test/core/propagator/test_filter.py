"""The blocked filter against the affine scan."""

from __future__ import annotations

import numpy as np
import pytest

from vibrogyro_ros.core.propagator import expm_batched, filter_constant, scan_affine_constant


@pytest.mark.parametrize("kind", ["oscillatory", "overdamped", "defective"])
@pytest.mark.parametrize("n", [1, 7, 8, 9, 3000, 40_003])
def test_blocked_filter_matches_the_affine_scan(kind, n):
    # Sizes below, at and above one row (8) and a few levels of row chaining, with a tail.
    rng = np.random.default_rng(4)
    if kind == "oscillatory":
        a = np.array([[0, 0, 1, 0], [0, 0, 0, 1], [-40, 0.3, -0.1, 0.5], [0.3, -38, -0.5, -0.2]])
    elif kind == "overdamped":
        a = np.array([[0, 0, 1, 0], [0, 0, 0, 1], [-1, 0, -9, 0], [0, -2, 0, -8]])
    else:  # a Jordan block: nothing in the filter may rely on eigenvectors
        a = np.array([[0, 1, 0, 0], [0, 0, 0, 0], [0, 0, 0, 1], [0, 0, 0, 0]], dtype=float)
    m = expm_batched((a * 0.05)[None])[0]
    add = rng.normal(size=(n, 4))
    expected = scan_affine_constant(m, add, np.zeros(4))
    got = filter_constant(m, add)
    assert np.max(np.abs(got - expected)) < 1e-12 * np.max(np.abs(expected))
    # A mixing root folded into the row operator, a second input with its own mixing, a
    # first-step vector and a constant input: the same as forming e[k] first.
    mix = rng.normal(size=(4, 4))
    extra, extra_mix = rng.normal(size=(n, 2)), rng.normal(size=(4, 2))
    first, every = rng.normal(size=4), rng.normal(size=4)
    e = add @ mix.T + extra @ extra_mix.T + every
    e[0] += first
    mixed = scan_affine_constant(m, e, np.zeros(4))
    got_mixed = filter_constant(
        m, add, mix=mix, more=[(extra, extra_mix)], first=first, every=every
    )
    assert np.max(np.abs(got_mixed - mixed)) < 1e-12 * np.max(np.abs(mixed))


@pytest.mark.parametrize("n", [9, 200, 520, 5000])
def test_direct_row_chaining_equals_the_recursive_one(n, monkeypatch):
    # Up to _CHAIN_DIRECT_ROWS rows the entries come from one cached operator; above, and
    # with the direct path switched off, from the recursive filter level: the same to
    # rounding (oscillatory and lightly damped, the propagator's case).
    import vibrogyro_ros.core.propagator.filter as module

    a = np.array([[0, 0, 1, 0], [0, 0, 0, 1], [-40, 0.3, -0.1, 0.5], [0.3, -38, -0.5, -0.2]])
    m = expm_batched((a * 0.05)[None])[0]
    rng = np.random.default_rng(8)
    add, first = rng.normal(size=(n, 4)), rng.normal(size=4)
    direct = filter_constant(m, add, first=first)
    monkeypatch.setattr(module, "_CHAIN_DIRECT_ROWS", 1)
    recursive = filter_constant(m, add, first=first)
    assert np.max(np.abs(direct - recursive)) < 1e-12 * np.max(np.abs(recursive))
