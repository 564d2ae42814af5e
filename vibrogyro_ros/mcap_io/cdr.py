"""Bounded decoding of the few CDR messages the offline tools read.

The recorder stores the publishers' serialized bytes untouched; the offline tools decode
only what they need with these small, strict readers instead of a general deserializer:
every length is checked against the bytes that remain before anything is allocated, so a
corrupt or hostile message raises :class:`CdrError` and never exhausts memory.

Only little-endian plain CDR (encapsulation ``00 01``, what rmw_fastrtps emits for ROS 2
messages) is accepted. Alignment is relative to the first byte after the 4-byte
encapsulation header, as in the DDS specification.
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from vibrogyro_ros.contract import BATCH_FIELDS, BATCH_LABEL

_ENCAP_LE = b"\x00\x01"
_NS = 1_000_000_000


class CdrError(ValueError):
    """A serialized message does not decode as the expected type."""


class _Cursor:
    """Read position in one CDR buffer with bounds and alignment checks."""

    __slots__ = ("buf", "end", "pos")

    def __init__(self, raw: bytes | memoryview) -> None:
        if len(raw) < 4:
            raise CdrError(f"message of {len(raw)} bytes is shorter than the CDR header")
        if bytes(raw[:2]) != _ENCAP_LE:
            raise CdrError(f"unsupported CDR encapsulation {bytes(raw[:2]).hex()}")
        self.buf = memoryview(raw)[4:]
        self.pos = 0
        self.end = len(self.buf)

    def _take(self, size: int, align: int) -> int:
        pos = self.pos + (-self.pos % align)
        if pos != self.pos:
            self._pad(self.pos, pos)
        if size < 0 or pos + size > self.end:
            raise CdrError(f"message truncated: needs {size} bytes at offset {pos}, has {self.end}")
        self.pos = pos + size
        return pos

    def _pad(self, start: int, end: int) -> None:
        """Alignment bytes ``[start, end)`` were skipped (hook for :func:`zero_padding`)."""

    def u8(self) -> int:
        return int(self.buf[self._take(1, 1)])

    def u32(self) -> int:
        return int(struct.unpack_from("<I", self.buf, self._take(4, 4))[0])

    def i32(self) -> int:
        return int(struct.unpack_from("<i", self.buf, self._take(4, 4))[0])

    def f64s(self, count: int) -> tuple[float, ...]:
        return struct.unpack_from(f"<{count}d", self.buf, self._take(8 * count, 8))

    def string(self) -> str:
        n = self.u32()
        if n == 0:
            raise CdrError("string without its terminating NUL")
        start = self._take(n, 1)
        raw = bytes(self.buf[start : start + n])
        if raw[-1] != 0:
            raise CdrError("string without its terminating NUL")
        try:
            return raw[:-1].decode("utf-8")
        except UnicodeDecodeError as exc:
            raise CdrError(f"string is not UTF-8: {exc.reason}") from None

    def count(self, elem_size: int) -> int:
        # A sequence length is only believed if the bytes for it are actually there.
        n = self.u32()
        if n * max(elem_size, 1) > self.end - self.pos:
            raise CdrError(f"sequence of {n} elements exceeds the message")
        return n

    def f64_array(self) -> NDArray[np.float64]:
        n = self.count(8)
        if n == 0:
            return np.empty(0)
        start = self._take(8 * n, 8)
        return np.frombuffer(self.buf, dtype="<f8", count=n, offset=start).astype(np.float64)

    def stamp_ns(self) -> int:
        sec = self.i32()
        nsec = self.u32()
        if nsec >= _NS:
            raise CdrError(f"time nanosec field {nsec} is not below 1e9")
        return sec * _NS + nsec


class _PadCursor(_Cursor):
    """A cursor that remembers where the alignment padding is."""

    __slots__ = ("pads",)

    def __init__(self, raw: bytes | memoryview) -> None:
        super().__init__(raw)
        self.pads: list[tuple[int, int]] = []

    def _pad(self, start: int, end: int) -> None:
        self.pads.append((start, end))


def zero_padding(raw: bytes, type_name: str) -> bytes:
    """Return ``raw`` with every CDR alignment byte set to 0.

    ``rclpy.serialization.serialize_message`` leaves alignment bytes uninitialized, while
    the bytes a publisher puts on the wire (and the recorder stores) have them zeroed; the
    replay zeroes them so that replayed messages are byte-identical to live ones.
    Supported: ``sensor_msgs/msg/Imu``, ``diagnostic_msgs/msg/DiagnosticArray``.
    """
    walk = {
        "sensor_msgs/msg/Imu": _walk_imu,
        "diagnostic_msgs/msg/DiagnosticArray": _walk_diagnostic_array,
    }[type_name]
    c = _PadCursor(raw)
    walk(c)
    out = bytearray(raw)
    for a, b in c.pads:
        out[4 + a : 4 + b] = bytes(b - a)
    return bytes(out)


def stamp_ns(raw: bytes | memoryview) -> int:
    """Time of a message that starts with a ``Header`` or a ``Time`` (Clock), in ns."""
    return _Cursor(raw).stamp_ns()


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
        x, y, z, w = self.orientation
        return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


_IMU_BODY = struct.Struct("<37d")  # quaternion, cov, angular velocity, cov, accel, cov


def imu_numbers(raw: bytes | memoryview) -> tuple[int, float, float, float, float]:
    """Fast path for the analysis: ``(stamp_ns, Ωz, yaw, qcov[0], wcov[0])`` of an Imu."""
    c = _Cursor(raw)
    t = c.stamp_ns()
    n = c.u32()
    c._take(n, 1)
    v = _IMU_BODY.unpack_from(c.buf, c._take(_IMU_BODY.size, 8))
    if n == 0:
        raise CdrError("string without its terminating NUL")
    x, y, z, w = v[0], v[1], v[2], v[3]
    yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return t, v[15], yaw, v[4], v[16]


def decode_imu(raw: bytes | memoryview) -> ImuSample:
    """Decode a ``sensor_msgs/msg/Imu``."""
    return _walk_imu(_Cursor(raw))


def _walk_imu(c: _Cursor) -> ImuSample:
    t = c.stamp_ns()
    frame = c.string()
    q = c.f64s(4)
    qcov = c.f64s(9)
    w = c.f64s(3)
    wcov = c.f64s(9)
    c.f64s(12)  # linear acceleration and its covariance: not used, must be present
    return ImuSample(
        stamp_ns=t,
        frame_id=frame,
        orientation=(q[0], q[1], q[2], q[3]),
        angular_velocity=(w[0], w[1], w[2]),
        orientation_valid=qcov[0] != -1.0,
        rate_valid=wcov[0] != -1.0,
    )


@dataclass(frozen=True, kw_only=True)
class MultiArray:
    """A decoded ``std_msgs/msg/Float64MultiArray``."""

    labels: tuple[str, ...]
    sizes: tuple[int, ...]
    strides: tuple[int, ...]
    data_offset: int
    data: NDArray[np.float64]


def decode_float64_multiarray(raw: bytes | memoryview) -> MultiArray:
    """Decode a ``std_msgs/msg/Float64MultiArray``."""
    c = _Cursor(raw)
    ndim = c.count(12)
    labels, sizes, strides = [], [], []
    for _ in range(ndim):
        labels.append(c.string())
        sizes.append(c.u32())
        strides.append(c.u32())
    offset = c.u32()
    data = c.f64_array()
    return MultiArray(
        labels=tuple(labels),
        sizes=tuple(sizes),
        strides=tuple(strides),
        data_offset=offset,
        data=data,
    )


#: Column order of a ``mass_state_batch`` row.


def decode_mass_state_batch(raw: bytes | memoryview) -> NDArray[np.float64]:
    """Decode a ``mass_state_batch`` message to its ``(N, 7)`` sample table.

    Checks the layout of the topic contract: dim 0 "samples" (N, stride 7 N), dim 1
    labelled ``t,x,y,vx,vy,fx,fy`` (7, stride 7), no data offset, ``N * 7`` values.
    """
    arr = decode_float64_multiarray(raw)
    if len(arr.sizes) != 2 or arr.sizes[1] != len(BATCH_FIELDS):
        raise CdrError(f"mass_state_batch layout {arr.sizes} is not (N, 7)")
    if arr.labels[1] != BATCH_LABEL or arr.data_offset != 0:
        raise CdrError(f"mass_state_batch columns {arr.labels[1]!r} are not t,x,y,vx,vy,fx,fy")
    n = arr.sizes[0]
    if arr.data.size != n * 7:
        raise CdrError(f"mass_state_batch holds {arr.data.size} values, layout says {n * 7}")
    return arr.data.reshape(n, 7)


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
    return _walk_diagnostic_array(_Cursor(raw))


def _walk_diagnostic_array(c: _Cursor) -> tuple[int, list[DiagnosticStatus]]:
    t = c.stamp_ns()
    c.string()
    out = []
    for _ in range(c.count(17)):
        level = c.u8()
        name, message, hw = c.string(), c.string(), c.string()
        values = {}
        for _ in range(c.count(10)):
            key = c.string()
            values[key] = c.string()
        out.append(
            DiagnosticStatus(level=level, name=name, message=message, hardware_id=hw, values=values)
        )
    return t, out


def decode_joint_state(raw: bytes | memoryview) -> tuple[int, dict[str, tuple[float, ...]]]:
    """Decode a ``sensor_msgs/msg/JointState`` → ``(stamp_ns, {name: (pos, vel, effort)})``.

    Missing velocity/effort entries become NaN.
    """
    c = _Cursor(raw)
    t = c.stamp_ns()
    c.string()
    names = [c.string() for _ in range(c.count(5))]
    pos, vel, eff = c.f64_array(), c.f64_array(), c.f64_array()

    def at(a: NDArray[np.float64], i: int) -> float:
        return float(a[i]) if i < a.size else float("nan")

    return t, {n: (at(pos, i), at(vel, i), at(eff, i)) for i, n in enumerate(names)}


def decode_vector3_stamped(raw: bytes | memoryview) -> tuple[int, tuple[float, float, float]]:
    """Decode a ``geometry_msgs/msg/Vector3Stamped`` → ``(stamp_ns, (x, y, z))``."""
    c = _Cursor(raw)
    t = c.stamp_ns()
    c.string()
    v = c.f64s(3)
    return t, (v[0], v[1], v[2])
