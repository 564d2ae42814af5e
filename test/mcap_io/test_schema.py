"""ros2msg schema text and offered_qos_profiles in rosbag2's form."""

from __future__ import annotations

import pytest
from rosbags.rosbag2.metadata import parse_qos
from rosbags.typesys import get_types_from_msg

from vibrogyro_ros.contract import QosSpec
from vibrogyro_ros.mcap_io.schema import (
    SchemaError,
    normalize_type,
    offered_qos_yaml,
    qos_for,
    ros2msg_definition,
)
from vibrogyro_ros.mcap_io.topics import contract_type, parse_topics

SEP = "=" * 80


def test_imu_definition_has_every_dependency_once_in_rosbag2_order() -> None:
    text = ros2msg_definition("sensor_msgs/msg/Imu")
    blocks = text.split("\n" + SEP + "\n")
    assert "geometry_msgs/Quaternion orientation" in blocks[0]
    names = [b.splitlines()[0] for b in blocks[1:]]
    # Depth first, dependencies of each file sorted (std::set order), each type once.
    assert names == [
        "MSG: geometry_msgs/Quaternion",
        "MSG: geometry_msgs/Vector3",
        "MSG: std_msgs/Header",
        "MSG: builtin_interfaces/Time",
    ]
    assert all(len(line) == 80 for line in text.splitlines() if set(line) == {"="})


def test_definitions_parse_with_an_independent_parser() -> None:
    for t in (
        "sensor_msgs/msg/Imu",
        "sensor_msgs/msg/JointState",
        "std_msgs/msg/Float64MultiArray",
        "geometry_msgs/msg/Vector3Stamped",
        "diagnostic_msgs/msg/DiagnosticArray",
        "rosgraph_msgs/msg/Clock",
    ):
        text = ros2msg_definition(t)
        head, *deps = text.split("\n" + SEP + "\n")
        types = get_types_from_msg(head, t)
        for d in deps:
            name, _, body = d.partition("\n")
            types.update(get_types_from_msg(body, name.removeprefix("MSG: ")))
        assert normalize_type(t) in types


def test_missing_type_and_bad_names() -> None:
    with pytest.raises(SchemaError, match="no definition"):
        ros2msg_definition("std_msgs/msg/NoSuchType")
    with pytest.raises(SchemaError, match="not a message type"):
        normalize_type("Imu")


def test_qos_yaml_reads_back_with_rosbags() -> None:
    qos = parse_qos(offered_qos_yaml([qos_for("/gyro/identification"), QosSpec()]))
    assert [q.durability.name for q in qos] == ["TRANSIENT_LOCAL", "VOLATILE"]
    assert [q.reliability.name for q in qos] == ["RELIABLE", "RELIABLE"]
    assert [q.depth for q in qos] == [10, 10]
    # what sim_node offers, not what its followers subscribe with
    assert qos_for("/clock").reliability == "reliable"
    assert parse_qos(offered_qos_yaml([qos_for("mass_state_batch")]))[0].history.name == "KEEP_ALL"
    with pytest.raises(ValueError, match="^history:"):
        QosSpec(history="forever")


def test_topic_parameter() -> None:
    specs = parse_topics(["imu", "/gyro/imu_truth", "/clock", "chatter:std_msgs/String"])
    assert [s.type_name for s in specs] == [
        "sensor_msgs/msg/Imu",
        "sensor_msgs/msg/Imu",
        "rosgraph_msgs/msg/Clock",
        "std_msgs/msg/String",
    ]
    assert contract_type("/a/b/identification") == "diagnostic_msgs/msg/DiagnosticArray"
    cases = (([], "at least one"), (["chatter"], "not a contract"), (["imu", "imu"], "twice"))
    for bad, msg in cases:
        with pytest.raises(ValueError, match=f"^topics: .*{msg}"):
            parse_topics(bad)
