"""The mass_state_batch codec: round trip, and lying or truncated bytes refused with one line."""

from __future__ import annotations

import struct

import numpy as np
import pytest

from vibrogyro_ros import batch_codec
from vibrogyro_ros.mcap_io.errors import CdrError


def test_round_trip_is_a_read_only_view_of_the_rows() -> None:
    rng = np.random.default_rng(3)
    t, s, f = np.arange(5) * 1e-3, rng.normal(size=(5, 4)), rng.normal(size=(5, 2))
    rows = batch_codec.decode(batch_codec.encode(t, s, f))
    assert np.array_equal(rows, batch_codec.rows_of(t, s, f))
    assert not rows.flags.writeable
    assert batch_codec.decode(batch_codec.encode(np.zeros(0), np.zeros((0, 4)))).shape == (0, 7)


def test_lying_and_truncated_batches_are_refused() -> None:
    raw = batch_codec.encode(np.zeros(3), np.zeros((3, 4)))
    with pytest.raises(CdrError, match="^layout: sequence of 4294967295 dimensions exceeds"):
        batch_codec.decode(raw[:4] + struct.pack("<I", 0xFFFFFFFF) + raw[8:])
    with pytest.raises(CdrError, match="^layout: truncated batch \\(label\\)"):
        batch_codec.decode(raw[:8] + struct.pack("<I", 10**6) + raw[12:])
    for cut in (0, 7, 20, len(raw) - 1):
        with pytest.raises(CdrError, match="^layout"):
            batch_codec.decode(raw[:cut])
    with pytest.raises(CdrError, match="^layout: not a little-endian"):
        batch_codec.decode(b"\x01\x00" + raw[2:])
