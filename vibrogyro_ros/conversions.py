"""The one mapping between ROS messages and numpy used by every node, test and replay tool.

Keeping it in one module is what lets the offline MCAP replay reproduce the live ``imu``
stream bit for bit: the live estimator_node and the replay both turn estimator outputs into
Imu numbers with :func:`imu_fields`.

Layouts (see the README, "ROS 2 interface"):

* ``mass_state_batch`` — ``std_msgs/Float64MultiArray``, ``dim[0] = ("samples", N, 7N)``,
  ``dim[1] = ("t,x,y,vx,vy,fx,fy", 7, 7)``, data row-major ``N × 7``. Chosen over a custom or
  per-sample type because it is a standard message that carries a whole integration block in
  one contiguous buffer (one DDS sample, one memcpy each side), so nothing is lost or aliased
  at full rate; the label names the columns so that recordings are self-describing. Its
  serialized form (encode/decode without a message object) is :mod:`vibrogyro_ros.batch_codec`.
* stamps — simulation time in seconds ↔ ``builtin_interfaces/Time`` rounded to the nanosecond.

Message modules are imported (they are plain rosidl Python classes), rclpy is not.
"""

from __future__ import annotations

import array
import math
from dataclasses import dataclass

import numpy as np
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Vector3Stamped
from numpy.typing import ArrayLike
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Imu, JointState
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

from vibrogyro_ros import batch_codec
from vibrogyro_ros.contract import BATCH_FIELDS, BATCH_LABEL, BATCH_ROWS_LABEL
from vibrogyro_ros.core.arrays import FloatArray
from vibrogyro_ros.core.error_stats import NOT_PROVIDED, Reading, quaternion_yaw, reading

#: Joint names of ``mass_state``.
JOINT_NAMES = ("x", "y")
#: Variance reported for the axes a single-axis gyroscope does not measure (x, y rotation
#: and rate): large enough that any fusion filter ignores them, finite so that it can invert.
UNMEASURED_VARIANCE = 1.0e6


# --------------------------------------------------------------------------- time
def seconds_to_ns(t: float) -> int:
    """Convert a simulation time (s, ``>= 0``) to integer nanoseconds (rounded)."""
    if not math.isfinite(t) or t < 0.0:
        raise ValueError(f"t: simulation time must be finite and >= 0, got {t!r}")
    return round(t * 1e9)


def time_msg(t: float) -> Time:
    """``builtin_interfaces/Time`` of a simulation time in seconds."""
    ns = seconds_to_ns(t)
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def stamp_seconds(stamp: Time) -> float:
    """Seconds of a ``builtin_interfaces/Time``."""
    return float(stamp.sec) + 1e-9 * float(stamp.nanosec)


def stamp_ns(stamp: Time) -> int:
    """Integer nanoseconds of a ``builtin_interfaces/Time``."""
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def clock_msg(t: float) -> Clock:
    """``rosgraph_msgs/Clock`` at simulation time ``t``."""
    return Clock(clock=time_msg(t))


# --------------------------------------------------------------------------- profile
def rate_msg(t: float, omega: ArrayLike, frame_id: str = "") -> Vector3Stamped:
    """``angular_rate_profile`` sample: ``(Ωx, Ωy, Ωz)`` rad/s at simulation time ``t``."""
    w = np.asarray(omega, dtype=np.float64).reshape(3)
    msg = Vector3Stamped()
    msg.header.stamp = time_msg(t)
    msg.header.frame_id = frame_id
    msg.vector.x, msg.vector.y, msg.vector.z = (float(w[0]), float(w[1]), float(w[2]))
    return msg


def rate_from_msg(msg: Vector3Stamped) -> tuple[float, float, float, float]:
    """``(t, Ωx, Ωy, Ωz)`` of an ``angular_rate_profile`` sample."""
    v = msg.vector
    return stamp_seconds(msg.header.stamp), float(v.x), float(v.y), float(v.z)


# --------------------------------------------------------------------------- batches
# The serialized batch (encode/decode) is vibrogyro_ros.batch_codec.


def batch_msg(t: ArrayLike, state: ArrayLike, force: ArrayLike | None = None) -> Float64MultiArray:
    """Full-rate batch of ``N`` samples: times ``(N,)``, states ``(N, 4)``, forces ``(N, 2)``."""
    rows = batch_codec.rows_of(t, state, force)
    n = rows.shape[0]
    msg = Float64MultiArray()
    f = len(BATCH_FIELDS)
    msg.layout.dim = [
        MultiArrayDimension(label=BATCH_ROWS_LABEL, size=n, stride=n * f),
        MultiArrayDimension(label=BATCH_LABEL, size=f, stride=f),
    ]
    # array.array from raw bytes is a memcpy; assigning the ndarray would copy element-wise
    msg.data = array.array("d", rows.tobytes())
    return msg


def batch_rows(msg: Float64MultiArray) -> FloatArray:
    """Return the ``N × 7`` rows ``t, x, y, vx, vy, fx, fy`` of a batch (read-only view).

    Raises
    ------
    ValueError
        If the layout is not the ``mass_state_batch`` layout.
    """
    dims = msg.layout.dim
    f = len(BATCH_FIELDS)
    if len(dims) != 2 or dims[1].size != f or dims[1].label != BATCH_LABEL:
        raise ValueError(f"layout: expected dims (samples, {BATCH_LABEL!r}) in a batch")
    n = int(dims[0].size)
    data = np.frombuffer(msg.data, dtype=np.float64) if len(msg.data) else np.empty(0)
    if data.size != n * f or int(msg.layout.data_offset) != 0:
        raise ValueError(f"layout: {n} samples × {f} fields but {data.size} values")
    return data.reshape(n, f)


def joint_state_msg(
    t: float, state: ArrayLike, force: ArrayLike, *, frame_id: str = ""
) -> JointState:
    """``mass_state``: positions, velocities and force per unit mass of the proof mass.

    ``frame_id`` is the case frame the coordinates x, y are taken in (sim_node's).
    """
    s = np.asarray(state, dtype=np.float64).reshape(4)
    fv = np.asarray(force, dtype=np.float64).reshape(2)
    msg = JointState()
    msg.header.stamp = time_msg(t)
    msg.header.frame_id = frame_id
    msg.name = list(JOINT_NAMES)
    msg.position = [float(s[0]), float(s[1])]
    msg.velocity = [float(s[2]), float(s[3])]
    msg.effort = [float(fv[0]), float(fv[1])]
    return msg


# --------------------------------------------------------------------------- imu
def yaw_quaternion(angle: float) -> tuple[float, float, float, float]:
    """Quaternion ``(x, y, z, w)`` of a rotation by ``angle`` about z."""
    return (0.0, 0.0, math.sin(0.5 * angle), math.cos(0.5 * angle))


@dataclass(frozen=True, kw_only=True)
class ImuFields:
    """The numbers of one ``sensor_msgs/Imu`` (REP 145), independent of rclpy.

    Attributes
    ----------
    stamp_ns
        Simulation time of the state the estimate refers to (ns).
    orientation
        ``(x, y, z, w)``; rotation about z by the estimated angle.
    orientation_covariance, angular_velocity_covariance, linear_acceleration_covariance
        Row-major 3 × 3 covariances.
    angular_velocity
        ``(0, 0, Ωz estimate)`` rad/s.
    """

    stamp_ns: int
    orientation: tuple[float, float, float, float]
    orientation_covariance: tuple[float, ...]
    angular_velocity: tuple[float, float, float]
    angular_velocity_covariance: tuple[float, ...]
    linear_acceleration_covariance: tuple[float, ...]


def _variance(v: float) -> float:
    # An estimator with no uncertainty figure yet (NaN/inf, e.g. before its window fills)
    # is reported as "unmeasured" rather than as a falsely confident 0.
    return float(v) if math.isfinite(v) and v >= 0.0 else UNMEASURED_VARIANCE


#: REP 145's "this quantity is not provided": element 0 of its covariance −1, the rest 0.
_NOT_PROVIDED_COV = (NOT_PROVIDED, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)


def _covariance(v: float) -> tuple[float, ...]:
    """The z-axis covariance of an estimate's variance ``v`` (:data:`NOT_PROVIDED`: REP 145)."""
    if v == NOT_PROVIDED:
        return _NOT_PROVIDED_COV
    u = UNMEASURED_VARIANCE
    return (u, 0.0, 0.0, 0.0, u, 0.0, 0.0, 0.0, _variance(v))


def imu_fields(
    *, t: float, rate: float, angle: float, rate_variance: float, angle_variance: float
) -> ImuFields | None:
    """REP 145 Imu numbers of one estimate, or None when the estimate is not finite.

    ``linear_acceleration_covariance[0] = -1`` (not provided); the unmeasured x and y axes get
    :data:`UNMEASURED_VARIANCE`. A variance of
    :data:`~vibrogyro_ros.core.estimators.NOT_PROVIDED` (the estimator cannot estimate the
    quantity there: forced mode not settled, amplitude decayed) makes that covariance REP
    145's "not provided" (element 0 = −1) too; the value is still filled in.
    """
    if not (math.isfinite(rate) and math.isfinite(angle)):
        return None
    return ImuFields(
        stamp_ns=seconds_to_ns(t),
        orientation=yaw_quaternion(angle),
        orientation_covariance=_covariance(angle_variance),
        angular_velocity=(0.0, 0.0, float(rate)),
        angular_velocity_covariance=_covariance(rate_variance),
        linear_acceleration_covariance=(-1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
    )


def imu_msg(fields: ImuFields, *, frame_id: str) -> Imu:
    """``sensor_msgs/Imu`` from :class:`ImuFields`."""
    msg = Imu()
    msg.header.stamp = Time(
        sec=fields.stamp_ns // 1_000_000_000, nanosec=fields.stamp_ns % 1_000_000_000
    )
    msg.header.frame_id = frame_id
    q = msg.orientation
    q.x, q.y, q.z, q.w = fields.orientation
    msg.orientation_covariance = np.asarray(fields.orientation_covariance)
    av = msg.angular_velocity
    av.x, av.y, av.z = fields.angular_velocity
    msg.angular_velocity_covariance = np.asarray(fields.angular_velocity_covariance)
    msg.linear_acceleration_covariance = np.asarray(fields.linear_acceleration_covariance)
    return msg


def imu_truth_msg(*, t: float, omega: ArrayLike, phi: float, frame_id: str) -> Imu:
    """``imu_truth``: true case rate ``(Ωx, Ωy, Ωz)`` and orientation (rotation by φ about z).

    Covariances are 0 (the truth is exact; by the sensor_msgs/Imu convention an all-zero
    matrix also reads as "unknown", which a consumer of the truth can take either way), except
    linear acceleration, which is not provided (-1).
    """
    w = np.asarray(omega, dtype=np.float64).reshape(3)
    msg = Imu()
    msg.header.stamp = time_msg(t)
    msg.header.frame_id = frame_id
    q = msg.orientation
    q.x, q.y, q.z, q.w = yaw_quaternion(phi)
    av = msg.angular_velocity
    av.x, av.y, av.z = float(w[0]), float(w[1]), float(w[2])
    cov = np.zeros(9)
    cov[0] = -1.0
    msg.linear_acceleration_covariance = cov
    return msg


def imu_rate_angle(msg: Imu) -> tuple[int, float, float]:
    """``(stamp ns, Ωz, angle about z)`` of an Imu (estimate or truth)."""
    q = msg.orientation
    return (
        stamp_ns(msg.header.stamp),
        float(msg.angular_velocity.z),
        quaternion_yaw(q.x, q.y, q.z, q.w),
    )


def imu_reading(m: Imu, rate_angle: tuple[int, float, float] | None = None) -> Reading:
    """``(t, Ωz, yaw)`` of an Imu as the analysis reads it from a recording.

    See :func:`~vibrogyro_ros.core.error_stats.reading`: NaN where REP 145 says "no
    estimate". ``rate_angle``: the message's :func:`imu_rate_angle` if already at
    hand.
    """
    ns, w, a = imu_rate_angle(m) if rate_angle is None else rate_angle
    return reading(
        ns,
        w,
        a,
        rate_cov0=float(m.angular_velocity_covariance[0]),
        yaw_cov0=float(m.orientation_covariance[0]),
    )


# --------------------------------------------------------------------------- diagnostics
def diagnostic_array(
    *,
    t: float,
    statuses: list[tuple[str, str, dict[str, float | int | str]]],
    hardware_id: str,
    levels: dict[str, int] | None = None,
) -> DiagnosticArray:
    """DiagnosticArray of ``(name, message, {key: value})``; floats as ``repr`` (full precision).

    ``levels``: a status name's level (``DiagnosticStatus.WARN`` etc.; default OK).
    """
    arr = DiagnosticArray()
    arr.header.stamp = time_msg(t)
    for name, message, values in statuses:
        level = (levels or {}).get(name, 0)
        st = DiagnosticStatus(level=bytes([level]), name=name, message=message)
        st.hardware_id = hardware_id
        st.values = [
            KeyValue(key=k, value=repr(float(v)) if isinstance(v, float) else str(v))
            for k, v in values.items()
        ]
        arr.status.append(st)
    return arr


def diagnostic_values(status: DiagnosticStatus) -> dict[str, str]:
    """``{key: value}`` of a DiagnosticStatus."""
    return {kv.key: kv.value for kv in status.values}


def status_time(status: DiagnosticStatus, key: str = "last_t") -> float | None:
    """The time (s) a status reports under ``key``, or None when it has none.

    Raises ValueError (naming the key) for a value that is not a finite number >= 0.
    """
    raw = diagnostic_values(status).get(key)
    if raw is None:
        return None
    try:
        t = float(raw)
    except ValueError:
        raise ValueError(f"{key}: not a number: {raw!r}") from None
    if not (math.isfinite(t) and t >= 0.0):
        raise ValueError(f"{key}: must be a finite time >= 0, got {raw!r}")
    return t
