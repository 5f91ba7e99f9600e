"""The ROS 2 layer (issue 14, item 1): every message type round-trips through its ROS 2 form's
CDR bytes; the bytes are CDR as ROS 2 writes it; what ROS 2 narrows is rounded, and said so."""

from __future__ import annotations

import math
import struct

import numpy as np
import pytest

from common import ros2
from common.messages import (
    Clock,
    Float32MultiArray,
    Header,
    Image,
    Int32,
    JointState,
    JointTrajectory,
    JointTrajectoryPoint,
    LaserScan,
    Marker,
    Message,
    MixStatus,
    PointCloud,
    SimTruth,
    TagDetection,
    Time,
    Twist,
    Vector3,
)
from common.topics import TOPICS

HEADER = Header.at(12_345_678_901, "base_footprint")
CDR_LE = b"\x00\x01\x00\x00"  # the encapsulation header: plain CDR, little endian

# One of each, with values a float32 field holds exactly (rounding has its own test).
MESSAGES: list[Message] = [
    LaserScan(
        HEADER,
        -1.5,
        1.5,
        0.0078125,
        0.0,
        0.0625,
        0.0625,
        10.0,
        np.array([1.25, np.inf, np.nan, 0.5], np.float32),
        np.zeros(4, np.float32),
    ),
    Image(HEADER, 2, 3, "rgb8", 0, 9, bytes(range(18))),
    Image(HEADER, 1, 2, "32FC1", 0, 8, np.array([1.5, np.nan], np.float32).tobytes()),
    JointState(HEADER, ["head_1_joint", "wheel_left_joint"], [0.1, -2.0], [0.2, 0.3], []),
    PointCloud(HEADER, np.array([[1.5, 2.0, 0.1], [4.0, -5.0, 0.6]], np.float32)),
    PointCloud(HEADER, np.zeros((0, 3), np.float32)),
    Twist(HEADER, Vector3(0.3, 0.0, 0.0), Vector3(0.0, 0.0, -0.2)),
    JointTrajectory(
        HEADER, ["head_1_joint"], [JointTrajectoryPoint([0.3], [0.1], Time(0, 10_000_000))]
    ),
    Float32MultiArray(HEADER, [0.5, -1.25, math.nan]),
    Int32(HEADER, -7),
    Marker(HEADER, "os", 3, 2, 0, Vector3(1.1, 2.2, 0.0), Vector3(0.1, 0.1, 0.1), (1, 0.5, 0, 1)),
    TagDetection(HEADER, True, 0, [301.5, 200.25, 340.0, 200.0, 340.0, 240.0, 300.0, 240.5]),
    TagDetection(HEADER, False, -1, []),
    MixStatus(HEADER, 2, "prediction", "spiral", False, False, 0.73, math.nan, True, 5, -1),
    SimTruth(HEADER, [0.1, 0.2, 0.3], 0.1, [1.0, 2.0, 1.1, 0.4], [0.1, 0.0], ["table"], 0.3, 2),
    Clock(Time(1, 5), 100, 10_000_000, True, False, True, 1, 1),
]


@pytest.mark.parametrize("message", MESSAGES, ids=lambda m: type(m).__name__)
def test_every_message_round_trips_through_its_cdr_bytes(message: Message) -> None:
    data = ros2.serialize(message)
    assert data[:4] == CDR_LE
    back = ros2.deserialize(data, type(message), HEADER)
    assert type(back) is type(message)
    assert back.encode() == message.encode()  # every field, NaN and inf included


def test_every_type_on_a_key_has_a_ros2_form() -> None:
    for topic in TOPICS.values():
        assert ros2.ros2_type(topic.type) in ros2.TYPESTORE.types, topic.name
    assert {type(m) for m in MESSAGES} == {topic.type for topic in TOPICS.values()}


def test_the_bytes_are_cdr_as_ros2_lays_them_out() -> None:
    """Written by hand from the CDR rules (4-byte encapsulation header, little endian, each
    primitive aligned to its size from after that header), not by the library under test."""
    twist = Twist(HEADER, Vector3(1.0, 2.0, 3.0), Vector3(4.0, 5.0, 6.0))
    assert ros2.serialize(twist) == CDR_LE + struct.pack("<6d", 1, 2, 3, 4, 5, 6)
    assert ros2.serialize(Int32(HEADER, -7)) == CDR_LE + struct.pack("<i", -7)
    array = Float32MultiArray(HEADER, [0.5, 2.0])
    # layout: an empty dim sequence (uint32 0), data_offset 0; then data: count and floats
    assert ros2.serialize(array) == CDR_LE + struct.pack("<IIIff", 0, 0, 2, 0.5, 2.0)


def test_a_header_is_stamp_then_frame_id() -> None:
    """stamp (int32 sec, uint32 nanosec), then frame_id: its length with the NUL, its bytes."""
    joints = JointState(Header.at(3_000_000_007, "ab"), [], [], [], [])
    data = ros2.serialize(joints)
    assert data[4:20] == struct.pack("<iII", 3, 7, 3) + b"ab\x00" + b"\x00"
    assert data[20:] == struct.pack("<IIII", 0, 0, 0, 0)  # four empty sequences


def test_what_ros2_narrows_is_rounded_to_float32() -> None:
    scan = LaserScan(HEADER, -1.9, 1.9, 0.1, 0.0, 1 / 15, 0.05, 10.0, np.ones(3, np.float32))
    back = ros2.deserialize(ros2.serialize(scan), LaserScan)
    assert back.angle_min == float(np.float32(-1.9)) != -1.9
    assert back.range_min == pytest.approx(0.05, rel=1e-7)
    array = ros2.deserialize(ros2.serialize(Float32MultiArray(HEADER, [0.1])), Float32MultiArray)
    assert array.data == [float(np.float32(0.1))]


def test_a_headerless_ros2_type_takes_the_header_it_had() -> None:
    twist = Twist(HEADER, Vector3(0.3, 0, 0), Vector3(0, 0, 0.1))
    assert ros2.deserialize(ros2.serialize(twist), Twist).header == Header()
    assert ros2.deserialize(ros2.serialize(twist), Twist, HEADER).header == HEADER


def test_a_point_cloud_of_another_layout_is_refused_by_name() -> None:
    ros = ros2.to_ros2(PointCloud(HEADER, np.zeros((2, 3), np.float32)))
    ros.fields[2].datatype = 8  # FLOAT64
    with pytest.raises(ValueError, match="PointCloud2: expected little-endian float32 x, y, z"):
        ros2.from_ros2(ros, PointCloud)


def test_our_own_types_have_schemas_with_their_dependencies() -> None:
    schema = ros2.msgdef("reactive_nav_msgs/msg/MixStatus")
    assert schema.startswith("std_msgs/Header header\n")
    assert "MSG: builtin_interfaces/Time" in schema
    assert ros2.ros2_type(Clock) == "reactive_nav_msgs/msg/Clock"
    assert "uint8[] payload" in ros2.msgdef(ros2.PAYLOAD_TYPE)


def test_a_type_without_a_ros2_form_is_named() -> None:
    with pytest.raises(KeyError, match="Vector3 has no ROS 2 form"):
        ros2.ros2_type(Vector3)
