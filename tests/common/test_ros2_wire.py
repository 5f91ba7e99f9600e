"""A ROS 2 robot's topics on Zenoh (issue 15): keys, type names, hashes, liveliness tokens and
attachments against rmw_zenoh's documented format (its docs/design.md) and the type hashes that
`ros2 topic info -v` prints on Jazzy; zenoh-bridge-ros2dds' keys."""

from __future__ import annotations

import struct

import pytest
import xxhash

from common import ros2_wire
from common.ros2_wire import ROBOT_TOPICS, Layout, RosNode

# Published by `ros2 topic info -v` on Jazzy (and in rmw_zenoh keys seen on robots); the same
# strings rmw_zenoh puts in its keys (rosidl_stringify_type_hash).
JAZZY_HASHES = {
    "sensor_msgs/msg/LaserScan": (
        "RIHS01_64c191398013af96509d518dac71d5164f9382553fce5c1f8cca5be7924bd828"
    ),
    "sensor_msgs/msg/Image": (
        "RIHS01_d31d41a9a4c4bc8eae9be757b0beed306564f7526c88ea6a4588fb9582527d47"
    ),
    "sensor_msgs/msg/JointState": (
        "RIHS01_a13ee3a330e346c9d87b5aa18d24e11690752bd33a0350f11c5882bc9179260e"
    ),
    "geometry_msgs/msg/Twist": (
        "RIHS01_9c45bf16fe0983d80e3cfe750d6835843d265a9a6c46bd2e609fcddde6fb8d2a"
    ),
    "trajectory_msgs/msg/JointTrajectory": (
        "RIHS01_179b33eba59d676f6d967ac71fe35e7ca2f64b2f3928f4a018cec115e213796e"
    ),
    "std_msgs/msg/String": (
        "RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18"
    ),
}
ZID = "296e40f3f587d6e11980b481cf4a40a0"


@pytest.mark.parametrize(("ros_type", "expected"), JAZZY_HASHES.items())
def test_type_hashes_are_the_ones_jazzy_publishes(ros_type: str, expected: str) -> None:
    assert ros2_wire.type_hash(ros_type) == expected
    assert ros2_wire.type_hash(ros_type, "humble") == "TypeHashNotSupported"


def test_every_robot_topic_type_is_one_whose_hash_was_checked() -> None:
    assert {t.ros_type for t in ROBOT_TOPICS} <= set(JAZZY_HASHES)


def test_data_keys_are_rmw_zenohs() -> None:
    # design.md: "0/chatter/std_msgs::msg::dds_::String_/RIHS01_df668c...", and /robot1/chatter
    hash_ = JAZZY_HASHES["std_msgs/msg/String"]
    assert ros2_wire.rmw_zenoh_key(0, "/chatter", "std_msgs/msg/String") == (
        f"0/chatter/std_msgs::msg::dds_::String_/{hash_}"
    )
    assert ros2_wire.rmw_zenoh_key(0, "/robot1/chatter", "std_msgs/msg/String").startswith(
        "0/robot1/chatter/std_msgs::msg::dds_::String_/"
    )
    scan = ROBOT_TOPICS[0]
    assert Layout("rmw_zenoh", 3, "/tiago").key(scan) == (
        f"3/tiago/scan_raw/sensor_msgs::msg::dds_::LaserScan_/{JAZZY_HASHES[scan.ros_type]}"
    )
    assert Layout("rmw_zenoh").key(scan, "/base_scan").startswith("0/base_scan/")


def test_bridge_keys_are_the_topic_under_the_bridges_namespace() -> None:
    cmd_vel = next(t for t in ROBOT_TOPICS if t.name == "cmd_vel")
    assert Layout("bridge", prefix="bot1").key(cmd_vel) == "bot1/mobile_base_controller/cmd_vel"
    assert Layout("bridge").key(cmd_vel) == "mobile_base_controller/cmd_vel"


def test_liveliness_tokens_are_rmw_zenohs() -> None:
    node = RosNode(0, ZID, 0, "gw")
    assert node.token() == f"@ros2_lv/0/{ZID}/0/0/NN/%/%/gw"
    token = node.endpoint_token(1, "MP", "/scan", "sensor_msgs/msg/LaserScan")
    assert token == (
        f"@ros2_lv/0/{ZID}/0/1/MP/%/%/gw/%scan/sensor_msgs::msg::dds_::LaserScan_/"
        f"{JAZZY_HASHES['sensor_msgs/msg/LaserScan']}/::,10:,:,:,,"
    )
    namespaced = RosNode(2, ZID, 4, "listener", namespace="/robot1")
    sub = namespaced.endpoint_token(10, "MS", "/robot1/chatter", "std_msgs/msg/String")
    assert sub.startswith(f"@ros2_lv/2/{ZID}/4/10/MS/%/%robot1/listener/%robot1%chatter/")
    with pytest.raises(ValueError, match="endpoint kind 'XX'"):
        node.endpoint_token(1, "XX", "/scan", "sensor_msgs/msg/LaserScan")


def test_the_attachment_is_33_bytes_sequence_time_and_gid() -> None:
    gid = bytes(range(16))
    data = ros2_wire.attachment(1, 2, gid)
    assert data.hex() == "0100000000000000020000000000000010" + gid.hex()
    assert ros2_wire.parse_attachment(data) == (1, 2, gid)
    with pytest.raises(ValueError, match="expected 33 bytes, got 32"):
        ros2_wire.parse_attachment(data[:-1])
    with pytest.raises(ValueError, match="a GID of 16 bytes"):
        ros2_wire.parse_attachment(struct.pack("<qqB", 1, 2, 15) + gid)


def test_a_gid_is_the_xxh3_128_of_its_token_low_half_first() -> None:
    token = RosNode(0, ZID, 0, "gw").endpoint_token(1, "MP", "/scan", "sensor_msgs/msg/LaserScan")
    value = xxhash.xxh3_128_intdigest(token.encode())
    low, high = value & (2**64 - 1), value >> 64
    assert ros2_wire.gid(token) == low.to_bytes(8, "little") + high.to_bytes(8, "little")


def test_names_and_modes_are_checked() -> None:
    assert ros2_wire.fully_qualified("", "/scan_raw") == "/scan_raw"
    assert ros2_wire.fully_qualified("/tiago/", "scan_raw") == "/tiago/scan_raw"
    with pytest.raises(ValueError, match="expected a name"):
        ros2_wire.fully_qualified("/tiago", "/")
    with pytest.raises(ValueError, match="ROS 2 mode 'dds'"):
        Layout("dds")
