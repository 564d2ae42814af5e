"""The balanced Taylor exponential against scipy's."""

from __future__ import annotations

import math

import numpy as np

from vibrogyro_ros.core.propagator import expm_batched


def test_balanced_taylor_exponential_matches_scipy():
    import scipy.linalg

    wn = 2 * math.pi * 1e4
    a = np.array([[0.0, 1.0], [-(wn**2), -wn / 100]])
    h = 2 * math.pi / wn / 8
    expected = scipy.linalg.expm(a * h)
    got = expm_batched((a * h)[None], scale=np.array([wn, 1.0]))[0]
    assert np.max(np.abs((got - expected) * np.array([[1, 1 / wn], [wn, 1]]) ** -1)) < 1e-13
