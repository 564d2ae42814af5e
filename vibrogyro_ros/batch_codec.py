"""The serialized ``mass_state_batch``: the one hand-written CDR codec of the package.

``mass_state_batch`` is a ``std_msgs/Float64MultiArray`` with the layout of
:mod:`vibrogyro_ros.contract` (``dim[0] = (BATCH_ROWS_LABEL, N, 7N)``,
``dim[1] = (BATCH_LABEL, 7, 7)``, no data offset, data row-major ``N × 7``). It carries every
integration sample, so it is the measured hot path of the whole pipeline: sim_node
publishes the bytes of :func:`encode`, estimator_node, the replay, the writer (log time) and
the analysis read them with :func:`decode`. Every other message is decoded by rosbags
(:mod:`vibrogyro_ros.mcap_io.cdr`).

Why by hand: the generated ``Float64MultiArray`` class validates every element of its
float64 sequence in Python on assignment and rclpy copies it again, so :func:`encode` is
about ten times faster than ``serialize_message(batch_msg(...))`` for large batches, with
the same bytes (tested); :func:`decode` returns a read-only numpy view on the message
bytes, 4.1 µs for a 800-sample batch against 4.7 µs for rosbags' ``deserialize_cdr``
(which also builds the message object, the layout then still to be checked).

Only little-endian plain CDR (encapsulation ``00 01``, what rmw_fastrtps emits) is
accepted. Alignment is relative to the first byte after the 4-byte encapsulation header;
padding is skipped on reading, never trusted, and written as zeros.

Imports no message classes (and no rclpy): the nodes, conversions and the recording layer
all import it.
"""

from __future__ import annotations

import struct

import numpy as np
from numpy.typing import ArrayLike, NDArray

from vibrogyro_ros.contract import BATCH_FIELDS, BATCH_LABEL, BATCH_ROWS_LABEL
from vibrogyro_ros.mcap_io.errors import CdrError

_ENCAP_LE = b"\x00\x01\x00\x00"
_FIELDS = len(BATCH_FIELDS)
_U32 = struct.Struct("<I")


def rows_of(t: ArrayLike, state: ArrayLike, force: ArrayLike | None = None) -> NDArray[np.float64]:
    """Rows ``t, x, y, vx, vy, fx, fy``: times ``(N,)``, states ``(N, 4)``, forces ``(N, 2)``."""
    tt = np.asarray(t, dtype=np.float64).reshape(-1)
    n = tt.size
    rows = np.empty((n, _FIELDS), dtype="<f8")
    rows[:, 0] = tt
    rows[:, 1:5] = np.asarray(state, dtype=np.float64).reshape(n, 4)
    rows[:, 5:7] = 0.0 if force is None else np.asarray(force, dtype=np.float64).reshape(n, 2)
    return rows


def encode(t: ArrayLike, state: ArrayLike, force: ArrayLike | None = None) -> bytes:
    """The serialized ``mass_state_batch`` of ``N`` samples (see :func:`rows_of`).

    Byte-identical to rclpy's serialization of ``conversions.batch_msg(t, state, force)``
    with its alignment bytes zeroed; ``Publisher.publish`` accepts these bytes as they are.
    """
    rows = rows_of(t, state, force)
    n = rows.shape[0]
    head = bytearray(_ENCAP_LE)

    def u32(v: int) -> None:
        head.extend(bytes(-(len(head) - 4) % 4))
        head.extend(_U32.pack(v))

    def label(text: str) -> None:
        raw = text.encode() + b"\x00"
        u32(len(raw))
        head.extend(raw)

    u32(2)  # layout.dim: two MultiArrayDimension
    for name, size, stride in ((BATCH_ROWS_LABEL, n, n * _FIELDS), (BATCH_LABEL, _FIELDS, _FIELDS)):
        label(name)
        u32(size)
        u32(stride)
    u32(0)  # layout.data_offset
    u32(n * _FIELDS)  # data: sequence<float64> length, then 8-byte aligned doubles
    head.extend(bytes(-(len(head) - 4) % 8))
    return bytes(head) + rows.tobytes()


def decode(raw: bytes | memoryview) -> NDArray[np.float64]:
    """The ``N × 7`` rows of a serialized ``mass_state_batch``: a read-only view on ``raw``.

    Every length is checked against the bytes that remain before it is used, so a corrupt
    or hostile message raises and never allocates.

    Raises
    ------
    CdrError
        (a ``ValueError``) ``"layout: ..."``: truncated or lying lengths, another
        encapsulation, or not the ``mass_state_batch`` layout.
    """
    buf = memoryview(raw).cast("B")
    end = len(buf)
    if end < 8 or bytes(buf[:2]) != _ENCAP_LE[:2]:
        raise CdrError("layout: not a little-endian CDR Float64MultiArray")
    pos = 4

    def u32() -> int:
        nonlocal pos
        pos += -(pos - 4) % 4
        if pos + 4 > end:
            raise CdrError("layout: truncated batch")
        (v,) = _U32.unpack_from(buf, pos)
        pos += 4
        return int(v)

    ndim = u32()
    if ndim * 12 > end - pos:  # a dimension is at least a label length, size and stride
        raise CdrError(f"layout: sequence of {ndim} dimensions exceeds the message")
    dims = []
    for _ in range(ndim):
        n_label = u32()
        if n_label < 1 or n_label > end - pos or buf[pos + n_label - 1] != 0:
            raise CdrError("layout: truncated batch (label)")
        label = bytes(buf[pos : pos + n_label - 1]).decode(errors="replace")
        pos += n_label
        dims.append((label, u32(), u32()))
    offset = u32()
    count = u32()
    pos += -(pos - 4) % 8
    if len(dims) != 2 or dims[1][0] != BATCH_LABEL or dims[1][1] != _FIELDS or offset != 0:
        raise CdrError(f"layout: expected dims (samples, {BATCH_LABEL!r}) in a batch")
    n = dims[0][1]
    if count != n * _FIELDS or 8 * count > end - pos:
        raise CdrError(f"layout: {n} samples × {_FIELDS} fields but {count} values")
    return np.frombuffer(buf, dtype="<f8", count=count, offset=pos).reshape(n, _FIELDS)
