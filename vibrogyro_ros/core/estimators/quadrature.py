"""8-point (8th-order) Newton–Cotes rules for the step integrals of a sampled function.

For each step ``[t_i, t_{i+1}]`` (units of dt) the rules give ``∫ f``, ``∫ s f`` (rising) and
``∫ (1 − s) f`` (falling), ``s = (t − t_i)/dt``: centred on samples i−3 .. i+4, one-sided on
samples 0 .. 7 for the first three steps of a stream. Their weights are exact fractions
(:func:`_lagrange_weights`) rounded once to float.
"""

from __future__ import annotations

from fractions import Fraction

import numpy as np

from vibrogyro_ros.core.arrays import FloatArray


def _lagrange_weights(nodes: list[int], moments: list[Fraction]) -> list[Fraction]:
    """Exact weights w_k with Σ_k w_k node_k^p = moments[p] (p < n), by Gaussian elimination."""
    n = len(nodes)
    rows = [[Fraction(k) ** p for k in nodes] + [moments[p]] for p in range(n)]
    for c in range(n):
        piv = next(r for r in range(c, n) if rows[r][c] != 0)
        rows[c], rows[piv] = rows[piv], rows[c]
        for r in range(n):
            if r != c and rows[r][c] != 0:
                f = rows[r][c] / rows[c][c]
                rows[r] = [x - f * y for x, y in zip(rows[r], rows[c], strict=True)]
    return [rows[k][n] / rows[k][k] for k in range(n)]


def _step_rules(nodes: list[int], a: int) -> tuple[list[float], list[float]]:
    """Rules for ∫_a^{a+1} f and ∫_a^{a+1} (s − a) f on the given nodes (exact to degree 7)."""

    def mom(p: int) -> Fraction:
        return Fraction((a + 1) ** (p + 1) - a ** (p + 1), p + 1)

    n = len(nodes)
    w = _lagrange_weights(nodes, [mom(p) for p in range(n)])
    beta = _lagrange_weights(nodes, [mom(p + 1) - a * mom(p) for p in range(n)])
    return [float(v) for v in w], [float(v) for v in beta]


#: Samples before the step i -> i+1 that the centred rule uses (it spans i-3 .. i+4).
LOOK_BACK = 3
_centred_rules = _step_rules(list(range(-3, 5)), 0)
_start_rules = [_step_rules(list(range(8)), a) for a in range(3)]
#: Centred 8-point rule for ∫ f over [t_i, t_{i+1}] (units of dt), and for ∫ s f (s = (t−t_i)/dt).
CENTRED, CENTRED_RISING = np.array(_centred_rules[0]), np.array(_centred_rules[1])
#: One-sided 8-point rules for the first three steps of a stream (samples 0..7).
START = np.array([r[0] for r in _start_rules])
START_RISING = np.array([r[1] for r in _start_rules])
#: The same for ∫ (1 − s) f.
CENTRED_FALLING, START_FALLING = CENTRED - CENTRED_RISING, START - START_RISING


def stencil(
    v: FloatArray, lb: int, s0: int, count: int, mid: FloatArray, start: FloatArray
) -> FloatArray:
    """Σ_j weight_j v[i + j] for the steps i ∈ [s0, s0 + count); ``v[0]`` is global sample lb.

    The centred weights (samples i−3..i+4) everywhere except the first three steps of the
    stream, which use the one-sided rules on samples 0..7.
    """
    out = np.empty(count)
    for i in range(s0, min(3, s0 + count)):
        out[i - s0] = float(start[i] @ v[0:8])
    first = max(s0, 3)
    if first < s0 + count:
        vv = v[first - 3 - lb : s0 + count + 4 - lb]
        out[first - s0 :] = np.correlate(vv, mid, mode="valid")
    return out
