"""Messages <-> numpy: the one mapping shared by nodes, tests and the offline replay."""

from __future__ import annotations

import math

import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from std_msgs.msg import Float64MultiArray

from vibrogyro_ros import batch_codec
from vibrogyro_ros import conversions as cv


def test_stamps_round_to_the_nanosecond() -> None:
    m = cv.time_msg(12.3456789012)
    assert (m.sec, m.nanosec) == (12, 345678901)
    assert cv.stamp_ns(m) == 12_345_678_901
    assert cv.stamp_seconds(cv.time_msg(0.5)) == 0.5
    with pytest.raises(ValueError, match="^t:"):
        cv.time_msg(-1.0)
    with pytest.raises(ValueError, match="^t:"):
        cv.time_msg(math.nan)


@pytest.mark.parametrize("n", [1, 2, 7, 320])
def test_batch_cdr_is_the_serialized_batch_message(n: int) -> None:
    rng = np.random.default_rng(n)
    t = np.arange(n) * 1e-3
    s = rng.normal(size=(n, 4))
    f = rng.normal(size=(n, 2))
    raw = batch_codec.encode(t, s, f)
    # rclpy leaves alignment padding uninitialized, so compare the decoded messages
    mine = deserialize_message(raw, Float64MultiArray)
    ref = deserialize_message(serialize_message(cv.batch_msg(t, s, f)), Float64MultiArray)
    assert mine == ref
    rows = cv.batch_rows(mine)
    # the raw decoder reads the same rows from either serializer's bytes
    assert np.array_equal(batch_codec.decode(raw), rows)
    assert np.array_equal(batch_codec.decode(serialize_message(cv.batch_msg(t, s, f))), rows)
    assert rows.shape == (n, 7)
    assert np.array_equal(rows[:, 0], t)
    assert np.array_equal(rows[:, 1:5], s)
    assert np.array_equal(rows[:, 5:7], f)
    assert [d.label for d in mine.layout.dim] == ["samples", "t,x,y,vx,vy,fx,fy"]
    assert [(d.size, d.stride) for d in mine.layout.dim] == [(n, 7 * n), (7, 7)]


def test_batch_rows_rejects_other_layouts() -> None:
    m = Float64MultiArray()
    m.data = [1.0, 2.0]
    with pytest.raises(ValueError, match="^layout"):
        cv.batch_rows(m)
    with pytest.raises(ValueError, match="^layout"):
        batch_codec.decode(serialize_message(m))
    good = cv.batch_msg(np.zeros(2), np.zeros((2, 4)))
    raw = batch_codec.encode(np.zeros(2), np.zeros((2, 4)))
    with pytest.raises(ValueError, match="^layout"):
        batch_codec.decode(raw[:-8])  # truncated
    good.layout.dim[0].size = 3
    with pytest.raises(ValueError, match="^layout"):
        cv.batch_rows(good)
    with pytest.raises(ValueError, match="^layout"):
        batch_codec.decode(serialize_message(good))


def test_imu_fields_rep145() -> None:
    f = cv.imu_fields(t=1.25, rate=0.3, angle=2.0, rate_variance=1e-8, angle_variance=4e-10)
    assert f is not None
    assert f.stamp_ns == 1_250_000_000
    assert f.orientation == pytest.approx((0.0, 0.0, math.sin(1.0), math.cos(1.0)))
    assert f.angular_velocity == (0.0, 0.0, 0.3)
    assert f.angular_velocity_covariance[8] == 1e-8
    assert f.orientation_covariance[8] == 4e-10
    assert f.linear_acceleration_covariance[0] == -1.0
    msg = cv.imu_msg(f, frame_id="gyro_link")
    ns, w, a = cv.imu_rate_angle(msg)
    assert (ns, w) == (1_250_000_000, 0.3) and a == pytest.approx(2.0, abs=1e-15)
    # no uncertainty figure yet: reported as unmeasured, never as a confident 0
    g = cv.imu_fields(t=0.0, rate=0.1, angle=0.0, rate_variance=math.nan, angle_variance=-2.0)
    assert g is not None
    assert g.angular_velocity_covariance[8] == cv.UNMEASURED_VARIANCE
    assert g.orientation_covariance[8] == cv.UNMEASURED_VARIANCE
    # the estimator cannot estimate it (NOT_PROVIDED, −1): REP 145's element 0 = −1
    n = cv.imu_fields(t=0.0, rate=0.1, angle=0.0, rate_variance=-1.0, angle_variance=-1.0)
    assert n is not None
    for cov in (n.angular_velocity_covariance, n.orientation_covariance):
        assert cov == (-1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    msg = cv.imu_msg(n, frame_id="gyro_link")
    assert all(math.isnan(v) for v in cv.imu_reading(msg)[1:])  # the analysis skips it
    # no estimate (0/0 of eq. 22): no Imu at all
    assert cv.imu_fields(t=0.0, rate=math.nan, angle=0.0, rate_variance=0, angle_variance=0) is None


def test_truth_and_profile_messages() -> None:
    m = cv.imu_truth_msg(t=0.5, omega=(0.0, 0.0, 1.5), phi=-3.0, frame_id="gyro_link")
    ns, w, a = cv.imu_rate_angle(m)
    assert (ns, w) == (500_000_000, 1.5) and a == pytest.approx(-3.0, abs=1e-15)
    v = cv.rate_msg(2.0, (0.1, 0.2, 0.3))
    assert cv.rate_from_msg(v) == (2.0, 0.1, 0.2, 0.3)
    js = cv.joint_state_msg(0.1, (1.0, 2.0, 3.0, 4.0), (5.0, 6.0), frame_id="gyro_link")
    assert list(js.name) == ["x", "y"] and list(js.effort) == [5.0, 6.0]
    assert js.header.frame_id == "gyro_link"
    d = cv.diagnostic_array(t=1.0, statuses=[("s", "m", {"h": 0.1 + 0.2, "n": 3})], hardware_id="x")
    vals = cv.diagnostic_values(d.status[0])
    assert float(vals["h"]) == 0.1 + 0.2 and vals["n"] == "3"


def test_status_time_reads_a_finite_time_or_names_the_key() -> None:
    def status(value: str | None) -> object:
        kv = {} if value is None else {"last_t": value}
        return cv.diagnostic_array(t=0.0, statuses=[("s", "ok", kv)], hardware_id="h").status[0]

    assert cv.status_time(status("2.5")) == 2.5
    assert cv.status_time(status(None)) is None
    for bad in ("nan", "inf", "-1", "soon", ""):
        with pytest.raises(ValueError, match="^last_t:"):
            cv.status_time(status(bad))
