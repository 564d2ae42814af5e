"""Batched Cholesky solve of many small SPD systems, each independent of the batch."""

from __future__ import annotations

import numpy as np

from vibrogyro_ros.core.arrays import FloatArray


def solve_spd(a: FloatArray, b: FloatArray) -> FloatArray:
    """Solve many small SPD systems ``a[k] x = b[k]`` by Cholesky, across the batch.

    Written out over the matrix order (loops of at most 5), each operation on a contiguous
    batch vector, so that each system's result depends only on its own numbers:
    block-split invariance down to the last bit.
    """
    n, r = a.shape[1], b.shape[2]
    aa = [[np.ascontiguousarray(a[:, i, j]) for j in range(n)] for i in range(n)]
    low: list[list[FloatArray]] = [[] for _ in range(n)]
    for j in range(n):
        diag = aa[j][j]
        for c in range(j):
            diag = diag - low[j][c] * low[j][c]
        ljj = np.sqrt(np.maximum(diag, 1e-300))
        for i in range(j + 1, n):
            v = aa[i][j]
            for c in range(j):
                v = v - low[i][c] * low[j][c]
            low[i].append(v / ljj)
        low[j].append(ljj)
    x = np.empty_like(b)
    for col in range(r):
        z: list[FloatArray] = []
        for i in range(n):
            v = np.ascontiguousarray(b[:, i, col])
            for c in range(i):
                v = v - low[i][c] * z[c]
            z.append(v / low[i][i])
        for i in reversed(range(n)):
            v = z[i]
            for c in range(i + 1, n):
                v = v - low[c][i] * x[:, c, col]
            x[:, i, col] = v / low[i][i]
    return x
