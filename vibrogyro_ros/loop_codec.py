"""The ``loop_state`` message: the closed-loop controller's rows on the wire.

Layout (:mod:`vibrogyro_ros.core.closed_loop_sim`, the one place it is defined): a
``std_msgs/Float64MultiArray`` of ``K`` rows of
:data:`~vibrogyro_ros.core.closed_loop_sim.LOOP_FIELDS`.
sim_node publishes :func:`loop_state_msg`; estimator_node, the replay and the analysis read
the serialized bytes with :func:`decode`, so all three see the same numbers.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from vibrogyro_ros.contract import LOOP_STATE
from vibrogyro_ros.core.arrays import FloatArray
from vibrogyro_ros.core.closed_loop_sim import (
    LOOP_FIELDS,
    LOOP_LABEL,
    LOOP_ROWS_LABEL,
    check_loop_rows,
)
from vibrogyro_ros.mcap_io import cdr


def loop_state_msg(rows: FloatArray) -> Any:
    """The ``std_msgs/Float64MultiArray`` of ``rows`` ``(K, len(LOOP_FIELDS))``."""
    # imported here: the readers of recordings (replay, analyze) need no message classes
    from std_msgs.msg import Float64MultiArray, MultiArrayDimension

    r = np.ascontiguousarray(rows, dtype=np.float64)
    k, m = r.shape[0], len(LOOP_FIELDS)
    msg = Float64MultiArray()
    msg.layout.dim = [
        MultiArrayDimension(label=LOOP_ROWS_LABEL, size=k, stride=k * m),
        MultiArrayDimension(label=LOOP_LABEL, size=m, stride=m),
    ]
    msg.data = r.reshape(-1)
    return msg


def decode(raw: bytes | memoryview) -> FloatArray:
    """The rows of a serialized ``loop_state`` message (ValueError / CdrError if malformed)."""
    msg = cdr.deserialize(raw, LOOP_STATE.type_name)
    if msg.layout.data_offset != 0:
        raise ValueError(f"layout: data_offset must be 0, got {msg.layout.data_offset}")
    return check_loop_rows([d.label for d in msg.layout.dim], msg.data)
