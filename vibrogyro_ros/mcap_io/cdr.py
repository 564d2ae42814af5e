"""Decoding of the CDR messages the offline tools read, by rosbags' typestore.

The recorder stores the publishers' serialized bytes untouched; the offline tools decode
them with ``rosbags`` (``Typestore.deserialize_cdr``, the ROS 2 Kilted message definitions)
and keep only the fields they use (rosbags rather than ``mcap_ros2``: an Imu decodes in
13 µs against 38 µs, a JointState in 9 µs against 16 µs, best of 7 repeats on a loaded
machine). Any failure of a corrupt or hostile message is one
:class:`CdrError` line; rosbags checks its reads against the message (a lying sequence
length fails at the first element past the end, never allocates beyond the message).

Only little-endian plain CDR (encapsulation ``00 01``, what rmw_fastrtps emits) is
accepted. rosbags is a run-time dependency of the offline tools (setup.py, package.xml).
``mass_state_batch`` has its own codec, :mod:`vibrogyro_ros.batch_codec`; two
reads of a few bytes stay here by hand, each for a measured reason in its docstring:
:func:`stamp_ns` (the writer's log time of every message) and :func:`imu_numbers` (the
analysis' per-estimate read).
"""

from __future__ import annotations

import functools
import struct
from dataclasses import dataclass
from typing import Any

from vibrogyro_ros.core.error_stats import quaternion_yaw
from vibrogyro_ros.mcap_io.errors import CdrError

__all__ = [
    "CdrError",
    "DiagnosticStatus",
    "ImuSample",
    "decode_diagnostic_array",
    "decode_imu",
    "decode_joint_state",
    "deserialize",
    "imu_numbers",
    "stamp_ns",
    "zero_padding",
]

_ENCAP_LE = b"\x00\x01"
_NS = 1_000_000_000
_STAMP = struct.Struct("<iI")


@functools.cache
def _typestore() -> Any:
    # imported on first use: the writer (and so the recorder node) needs only stamp_ns
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_KILTED)


def _check_header(raw: bytes | memoryview) -> None:
    if len(raw) < 4:
        raise CdrError(f"message of {len(raw)} bytes is shorter than the CDR header")
    if bytes(raw[:2]) != _ENCAP_LE:
        raise CdrError(f"unsupported CDR encapsulation {bytes(raw[:2]).hex()}")


def deserialize(raw: bytes | memoryview, type_name: str) -> Any:
    """The rosbags message of a serialized ``type_name`` (``pkg/msg/Type``)."""
    _check_header(raw)
    try:
        return _typestore().deserialize_cdr(bytes(raw), type_name)
    except Exception as exc:  # rosbags raises struct, index, value and unicode errors
        reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise CdrError(f"{type_name} does not decode: {reason}") from None


def zero_padding(raw: bytes, type_name: str) -> bytes:
    """Return ``raw`` with every CDR alignment byte set to 0 (a rosbags round trip).

    ``rclpy.serialization.serialize_message`` leaves alignment bytes uninitialized, while
    the bytes a publisher puts on the wire (and the recorder stores) have them zeroed; the
    replay zeroes them so that replayed messages are byte-identical to live ones.
    """
    return bytes(_typestore().serialize_cdr(deserialize(raw, type_name), type_name))


def _stamp(sec: int, nsec: int) -> int:
    if nsec >= _NS:
        raise CdrError(f"time nanosec field {nsec} is not below 1e9")
    return sec * _NS + nsec


def stamp_ns(raw: bytes | memoryview) -> int:
    """Time of a message that starts with a ``Header`` or a ``Time`` (Clock), in ns.

    By hand: the writer takes every recorded message's log time from it. Its 8 bytes
    unpack in 0.9 µs; a rosbags decode of the ``Imu`` around them takes 5.7 µs, 4.8 µs more
    on the 16 µs per message the writer spends on the ``vibrogyro bench mcap`` run (0.77x).
    """
    _check_header(raw)
    if len(raw) < 12:
        raise CdrError(f"message truncated: {len(raw)} bytes hold no stamp")
    sec, nsec = _STAMP.unpack_from(raw, 4)
    return _stamp(sec, nsec)


@dataclass(frozen=True, kw_only=True)
class ImuSample:
    """The parts of ``sensor_msgs/Imu`` the analysis uses.

    ``orientation_valid``/``rate_valid`` are False when element 0 of the matching covariance
    is −1 (REP 145: "no estimate").
    """

    stamp_ns: int
    frame_id: str
    orientation: tuple[float, float, float, float]  # x, y, z, w
    angular_velocity: tuple[float, float, float]
    orientation_valid: bool
    rate_valid: bool

    @property
    def yaw(self) -> float:
        """Rotation about z of the orientation quaternion (rad, in (−π, π])."""
        return quaternion_yaw(*self.orientation)


def decode_imu(raw: bytes | memoryview) -> ImuSample:
    """Decode a ``sensor_msgs/msg/Imu``."""
    m = deserialize(raw, "sensor_msgs/msg/Imu")
    q, w = m.orientation, m.angular_velocity
    return ImuSample(
        stamp_ns=_stamp(m.header.stamp.sec, m.header.stamp.nanosec),
        frame_id=m.header.frame_id,
        orientation=(q.x, q.y, q.z, q.w),
        angular_velocity=(w.x, w.y, w.z),
        orientation_valid=bool(m.orientation_covariance[0] != -1.0),
        rate_valid=bool(m.angular_velocity_covariance[0] != -1.0),
    )


_IMU_BODY = struct.Struct("<37d")  # quaternion, cov, angular velocity, cov, accel, cov


def imu_numbers(raw: bytes | memoryview) -> tuple[int, float, float, float, float]:
    """``(stamp_ns, Ωz, yaw, qcov[0], wcov[0])`` of an Imu, for the analysis, by hand.

    The analysis reads every ``imu`` and ``imu_truth`` message through this (2000 per
    simulated second of the ``vibrogyro bench mcap`` run). ``analyze`` of that run's 30 s
    recording takes 0.60 s of CPU with this read and 1.00 s with rosbags'
    (:func:`decode_imu`'s path): 0.71x of the baseline's throughput, below the 0.8x
    floor (``python -m vibrogyro_ros.bench.mcap_read``, best of 7 interleaved rounds). Checked
    like rosbags: the encapsulation, the frame id's length against the bytes left, and the
    37 doubles present.
    """
    _check_header(raw)
    if len(raw) < 16:
        raise CdrError(f"message truncated: {len(raw)} bytes hold no Imu header")
    sec, nsec, n = struct.unpack_from("<iII", raw, 4)
    if n == 0:
        raise CdrError("string without its terminating NUL")
    pos = 16 + n
    pos += -(pos - 4) % 8
    if pos + _IMU_BODY.size > len(raw):
        raise CdrError(f"sensor_msgs/msg/Imu truncated: needs {pos + _IMU_BODY.size} bytes")
    v = _IMU_BODY.unpack_from(raw, pos)
    x, y, z, w = v[0], v[1], v[2], v[3]
    yaw = quaternion_yaw(x, y, z, w)
    return _stamp(sec, nsec), v[15], yaw, v[4], v[16]


@dataclass(frozen=True, kw_only=True)
class DiagnosticStatus:
    """One ``diagnostic_msgs/msg/DiagnosticStatus``."""

    level: int
    name: str
    message: str
    hardware_id: str
    values: dict[str, str]


def decode_diagnostic_array(raw: bytes | memoryview) -> tuple[int, list[DiagnosticStatus]]:
    """Decode a ``diagnostic_msgs/msg/DiagnosticArray`` → ``(stamp_ns, statuses)``."""
    m = deserialize(raw, "diagnostic_msgs/msg/DiagnosticArray")
    return _stamp(m.header.stamp.sec, m.header.stamp.nanosec), [
        DiagnosticStatus(
            level=int(st.level),
            name=st.name,
            message=st.message,
            hardware_id=st.hardware_id,
            values={kv.key: kv.value for kv in st.values},
        )
        for st in m.status
    ]


def decode_joint_state(raw: bytes | memoryview) -> tuple[int, dict[str, tuple[float, ...]]]:
    """Decode a ``sensor_msgs/msg/JointState`` → ``(stamp_ns, {name: (pos, vel, effort)})``.

    Missing velocity/effort entries become NaN.
    """
    m = deserialize(raw, "sensor_msgs/msg/JointState")
    pos, vel, eff = m.position, m.velocity, m.effort

    def at(a: Any, i: int) -> float:
        return float(a[i]) if i < len(a) else float("nan")

    return _stamp(m.header.stamp.sec, m.header.stamp.nanosec), {
        n: (at(pos, i), at(vel, i), at(eff, i)) for i, n in enumerate(m.name)
    }
