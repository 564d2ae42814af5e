"""Our recordings open in the tools users have: rosbags and mcap + mcap_ros2."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rosbags.rosbag2.storage_mcap import McapReader
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

SEP = "\n" + "=" * 80 + "\n"


def _register(typestore: object, name: str, text: str) -> None:
    head, *deps = text.split(SEP)
    types = get_types_from_msg(head, name)
    for d in deps:
        dep, _, body = d.partition("\n")
        types.update(get_types_from_msg(body, dep.removeprefix("MSG: ")))
    typestore.register(types)  # type: ignore[attr-defined]


@pytest.mark.parametrize("compression", ["none", "zstd", "lz4"])
def test_rosbags_reads_and_deserializes_every_message(
    make_recording: Callable[..., Path], compression: str
) -> None:
    path = make_recording(compression=compression, seconds=1.0)
    reader = McapReader(path)
    reader.open()
    try:
        assert {c.topic for c in reader.connections} == {"/imu", "/imu_truth", "/mass_state_batch"}
        store = get_typestore(Stores.EMPTY)
        for c in reader.connections:
            assert c.msgdef.data, "schema text must be stored"
            _register(store, c.msgtype, c.msgdef.data)
            assert c.ext.offered_qos_profiles[0].reliability.name == "RELIABLE"
        n = 0
        for conn, timestamp, data in reader.messages(reader.connections):
            msg = store.deserialize_cdr(data, conn.msgtype)
            if conn.topic == "/imu_truth":
                assert msg.angular_velocity.z == 0.5
                stamp = msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec
                assert timestamp == stamp  # log time is simulation time
            n += 1
        assert n == 3 * 50
    finally:
        reader.close()


def test_mcap_ros2_decodes_every_message_and_summary_is_complete(
    make_recording: Callable[..., Path],
) -> None:
    path = make_recording(compression="zstd", seconds=1.0)
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        assert summary is not None and summary.statistics is not None
        assert summary.statistics.message_count == 150
        assert summary.chunk_indexes and all(c.compression == "zstd" for c in summary.chunk_indexes)
        # 1 s at 0.25 s per chunk: the sim-time bound, not the byte bound, cut the chunks.
        assert len(summary.chunk_indexes) == 4
        assert reader.get_header().profile == "ros2"
        meta = {m.name: m.metadata for m in reader.iter_metadata()}
        assert '"k_xx": 4.0' in meta["vibrogyro"]["config_json"]
        counts: dict[str, int] = {}
        for _schema, channel, _message, decoded in reader.iter_decoded_messages():
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
            if channel.topic == "/mass_state_batch":
                assert decoded.layout.dim[1].label == "t,x,y,vx,vy,fx,fy"
        assert counts == {"/imu": 50, "/imu_truth": 50, "/mass_state_batch": 50}
