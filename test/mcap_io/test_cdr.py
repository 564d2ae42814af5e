"""The message decoders: recorded messages decode, damaged ones give one CdrError line."""

from __future__ import annotations

import struct
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from vibrogyro_ros.mcap_io import cdr
from vibrogyro_ros.mcap_io.reader import McapStream

DATA = Path(__file__).resolve().parents[1] / "data"
DECODERS = {
    "/imu": cdr.decode_imu,
    "/imu_truth": cdr.imu_numbers,
    "/identification": cdr.decode_diagnostic_array,
    "/mass_state": cdr.decode_joint_state,
    "/clock": cdr.stamp_ns,
}


def _samples() -> dict[str, bytes]:
    out: dict[str, bytes] = {}
    with McapStream(DATA / "identify.mcap") as s:
        for m in s.messages(topics=set(DECODERS) - {"/imu"}):
            out.setdefault(m.channel.topic, m.data)
    with McapStream(DATA / "rate.mcap") as s:
        out["/imu"] = next(m.data for m in s.messages(topics={"/imu"}))
    return out


SAMPLES = _samples()


def test_every_decoder_reads_a_recorded_message() -> None:
    assert set(SAMPLES) == set(DECODERS)
    t, statuses = cdr.decode_diagnostic_array(SAMPLES["/identification"])
    assert t > 0 and statuses and all(st.values for st in statuses)
    _, joints = cdr.decode_joint_state(SAMPLES["/mass_state"])
    assert set(joints) == {"x", "y"}
    imu = cdr.decode_imu(SAMPLES["/imu"])
    assert cdr.zero_padding(SAMPLES["/imu"], "sensor_msgs/msg/Imu") == SAMPLES["/imu"]
    assert imu.stamp_ns == cdr.stamp_ns(SAMPLES["/imu"])


@settings(max_examples=300, deadline=None)
@given(
    topic=st.sampled_from(sorted(DECODERS)),
    pos=st.integers(0, 10_000),
    kind=st.sampled_from(["cut", "set", "len"]),
    value=st.integers(0, 2**32 - 1),
)
def test_damaged_messages_give_one_cdr_error_line(
    topic: str, pos: int, kind: str, value: int
) -> None:
    raw = bytearray(SAMPLES[topic])
    pos %= len(raw)
    if kind == "cut":
        del raw[pos:]
    elif kind == "set":
        raw[pos] = value & 0xFF
    else:
        raw[pos : pos + 4] = struct.pack("<I", value)[: len(raw) - pos]
    try:
        DECODERS[topic](bytes(raw))
    except cdr.CdrError as exc:
        assert "\n" not in str(exc)


def test_wrong_encapsulation_is_named() -> None:
    for topic, decode in DECODERS.items():
        with pytest.raises(cdr.CdrError, match="encapsulation"):
            decode(b"\x00\x00\x00\x00" + SAMPLES[topic][4:])
