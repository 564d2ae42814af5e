"""core.error_stats: the pairing, wrapping and statistics of ``run`` and ``analyze``."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest

from vibrogyro_ros.core.error_stats import (
    ErrorStats,
    ErrorTotals,
    TruthPairer,
    compare,
    quaternion_yaw,
    reading,
    wrap_angle,
)


def test_error_statistics_over_blocks_and_at_huge_magnitudes() -> None:
    rng = np.random.default_rng(3)
    blocks = [rng.normal(size=n) * s for n, s in ((100, 1.0), (7, 50.0), (300, 0.01))]
    st = ErrorStats()
    for b in blocks:
        st.add(b)
    e = np.concatenate(blocks)
    d = st.as_dict()
    assert d["n"] == e.size and d["max_abs"] == np.max(np.abs(e))
    assert d["rms"] == pytest.approx(float(np.sqrt(np.mean(e**2))), rel=1e-13)
    assert d["mean"] == pytest.approx(float(np.mean(e)), rel=1e-12)
    # errors of 1e200 (a damaged recording): squares would overflow; the rms does not
    big = ErrorStats()
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        big.add(np.array([1e200, -1e200, 0.0, 3e199]))
    assert big.as_dict()["rms"] == pytest.approx(math.sqrt((1.0 + 1.0 + 0.0 + 0.09) / 4) * 1e200)


def test_reading_marks_what_rep145_does_not_provide() -> None:
    assert reading(1_500_000_000, 0.25, 1.0, rate_cov0=0.0, yaw_cov0=1e6) == (1.5, 0.25, 1.0)
    _, rate, yaw = reading(0, 0.25, 1.0, rate_cov0=-1.0, yaw_cov0=0.0)
    assert math.isnan(rate) and yaw == 1.0
    _, rate, yaw = reading(0, 0.25, 1.0, rate_cov0=0.0, yaw_cov0=-1.0)
    assert rate == 0.25 and math.isnan(yaw)


def test_wrap_angle_into_minus_pi_to_pi() -> None:
    a = np.array([0.0, math.pi, -math.pi, 3.0 * math.pi / 2.0, -7.0, 1e-3])
    w = wrap_angle(a)
    assert np.all(w >= -math.pi) and np.all(w < math.pi)
    assert np.allclose(np.exp(1j * w), np.exp(1j * a), atol=1e-14)
    assert w[0] == 0.0 and w[1] == -math.pi and abs(w[-1] - 1e-3) < 1e-15


def test_pairing_interpolates_the_unwrapped_truth_and_counts_what_it_leaves_out() -> None:
    # truth turning at 2 rad/s, its yaw given wrapped into (-π, π] as an Imu carries it
    t = np.arange(0.0, 5.0, 0.1)
    pairer = TruthPairer()
    for k, tk in enumerate(t):
        yaw = math.atan2(math.sin(2.0 * tk), math.cos(2.0 * tk))
        assert pairer.add_truth((float(tk), 2.0, yaw))
        if k == 10:
            assert not pairer.add_truth((float(tk) + 0.05, math.nan, 0.0))
    # estimates half-way between truth samples, one before and one after the truth's span
    te = np.concatenate([[-1.0], t[:-1] + 0.05, [9.0]])
    pairer.pending = [(float(x), 2.0 + 1e-3, 2.0 * float(x) + 1e-4) for x in te]
    pairs = pairer.drain(final=True)
    assert pairs is not None and pairer.pending == []
    assert pairer.unmatched == 2 and pairer.nonfinite_truth == 1
    assert pairer.rate_max_abs == 2.0
    assert np.allclose(pairs.rows[:, 4], 2.0 * pairs.t, atol=1e-12)  # unwrapped truth angle
    assert np.allclose(pairs.rate_error, 1e-3, atol=1e-12)
    assert np.allclose(pairs.angle_error, 1e-4, atol=1e-12)


def test_a_non_final_drain_waits_for_the_truth_to_cover_the_estimates() -> None:
    pairer = TruthPairer()
    pairer.add_truth((0.0, 0.0, 0.0))
    pairer.add_truth((1.0, 0.0, 0.0))
    pairer.pending = [(0.5, 0.0, 0.0)] * (TruthPairer.BLOCK - 1) + [(2.0, 0.0, 0.0)]
    pairs = pairer.drain(final=False)
    assert pairs is not None and pairs.rows.shape[0] == TruthPairer.BLOCK - 1
    assert pairer.pending == [(2.0, 0.0, 0.0)] and pairer.unmatched == 0
    assert pairer.drain(final=False) is None  # fewer than a block waiting


def test_totals_leave_out_and_count_the_estimates_without_a_finite_value() -> None:
    truth = [(0.1 * k, 1.0, 0.1 * k) for k in range(11)]
    est = [(0.1 * k + 0.05, 1.0 + 0.01 * k, 0.1 * k + 0.05 + 0.001) for k in range(10)]
    est[3] = (est[3][0], math.nan, est[3][2])  # no rate estimate
    est[6] = (est[6][0], est[6][1], math.inf)  # a damaged angle
    est[0] = (est[0][0], math.nan, math.nan)  # before the window: not counted at all
    res = compare(est, truth, settle=0.1)
    tot = res.totals
    # the window opens settle s after the first finite truth sample, where it lies
    assert res.from_t == 0.1
    late = [(math.nan, 1.0, 0.0), *truth[1:]]
    assert compare(est, late, settle=0.1).from_t == pytest.approx(0.2, rel=1e-15)
    assert tot.no_rate_estimate == 1 and tot.no_angle_estimate == 1
    rate_err = np.array([0.01 * k for k in range(1, 10) if k != 3])
    assert tot.paired == tot.rate.n == rate_err.size
    d = tot.rate.as_dict()
    assert d["max_abs"] == pytest.approx(0.09, rel=1e-12)
    assert d["rms"] == pytest.approx(float(np.sqrt(np.mean(rate_err**2))), rel=1e-12)
    assert tot.angle.n == 8 and tot.angle.as_dict()["max_abs"] == pytest.approx(1e-3, rel=1e-9)
    assert tot.true_rate.as_dict()["mean"] == pytest.approx(1.0, rel=1e-15)
    assert res.unmatched == 0 and res.nonfinite_truth == 0 and res.truth_rate_max_abs == 1.0
    empty = ErrorTotals()
    assert empty.rate.as_dict() == {"n": 0, "rms": None, "max_abs": None, "mean": None}
    assert compare(est, [], settle=0.0).unmatched == len(est)


@pytest.mark.parametrize("angle", [0.0, 0.3, -1.2, 3.0, -3.1, math.pi])
def test_quaternion_yaw_is_the_angle_of_a_rotation_about_z(angle: float) -> None:
    x, y, z, w = 0.0, 0.0, math.sin(0.5 * angle), math.cos(0.5 * angle)
    assert quaternion_yaw(x, y, z, w) == pytest.approx(angle, abs=1e-15)
    # the same rotation with the opposite sign of the quaternion
    assert quaternion_yaw(-x, -y, -z, -w) == pytest.approx(angle, abs=1e-15)
