"""Tests of the estimators' output container, :mod:`...estimators.results`."""

from __future__ import annotations

import numpy as np
import pytest

from vibrogyro_ros.core.estimators import Estimates, Flag


def _part(t: list[float], flag: int) -> Estimates:
    v = np.asarray(t, dtype=np.float64)
    return Estimates(
        t=v,
        rate=v + 1.0,
        angle=v + 2.0,
        rate_var=v + 3.0,
        angle_var=v + 4.0,
        flags=np.full(v.shape, flag, dtype=np.uint8),
    )


def test_concat_joins_in_order() -> None:
    both = Estimates.concat([_part([0.0, 1.0], Flag.LOCK_IN), _part([2.0], Flag.UNSETTLED)])
    assert len(both) == 3
    np.testing.assert_array_equal(both.t, [0.0, 1.0, 2.0])
    np.testing.assert_array_equal(both.rate, [1.0, 2.0, 3.0])
    np.testing.assert_array_equal(both.angle_var, [4.0, 5.0, 6.0])
    np.testing.assert_array_equal(both.flags, [4, 4, 16])
    assert len(Estimates.concat([])) == 0 and len(Estimates.empty()) == 0


def test_unequal_lengths_are_refused() -> None:
    z = np.zeros(2)
    with pytest.raises(ValueError, match=r"^angle: shape \(3,\) differs from t \(2,\)"):
        Estimates(
            t=z, rate=z, angle=np.zeros(3), rate_var=z, angle_var=z, flags=np.zeros(2, np.uint8)
        )
