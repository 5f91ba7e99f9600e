"""Every message type round-trips through msgpack; every kind of malformed payload raises the
one error type, naming the message and the field."""

import math

import msgpack
import numpy as np
import pytest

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
    MessageError,
    MixStatus,
    PointCloud,
    SimTruth,
    TagDetection,
    Time,
    Twist,
    Vector3,
)
from common.topics import TOPICS, topic_for_key

HEADER = Header(Time(12, 345_000_000), "base_link")


def scan() -> LaserScan:
    n = 666
    ranges = np.linspace(0.5, 9.0, n).astype(np.float32)
    ranges[::50] = np.inf
    ranges[3] = np.nan
    return LaserScan(HEADER, -1.9198, 1.9198, 2 * 1.9198 / (n - 1), 0.0, 1 / 15, 0.05, 10.0, ranges)


SAMPLES = [
    Time(3, 999_999_999),
    HEADER,
    Float32MultiArray(HEADER, [1.0, math.nan]),
    Int32(HEADER, 3),
    scan(),
    Image.from_array(
        HEADER, np.arange(480 * 640 * 3, dtype=np.uint64).astype(np.uint8).reshape(480, 640, 3)
    ),
    JointState(HEADER, ["head_1_joint", "head_2_joint"], [0.1, 0.0], [0.5, 0.0], []),
    PointCloud(HEADER, np.arange(30, dtype=np.float32).reshape(10, 3)),
    Twist.planar(HEADER, 0.2, -0.1),
    JointTrajectory(
        HEADER,
        ["head_1_joint", "head_2_joint"],
        [JointTrajectoryPoint([0.3, 0.0], [], Time(0, 10_000_000))],
    ),
    Marker(
        HEADER,
        "os",
        3,
        Marker.SPHERE,
        Marker.ADD,
        Vector3(1, 2, 0),
        Vector3(0.1, 0.1, 0.1),
        (1.0, 0.0, 1.0, 1.0),
    ),
    TagDetection(HEADER, True, 0, [1.0, 2, 3, 4, 5, 6, 7, 8]),
    TagDetection(HEADER, False, -1, []),
    MixStatus(HEADER, 2, "prediction", "spiral", False, False, 0.77, math.nan, True, 5, 6),
    SimTruth(
        HEADER, [1.0, 2.0, 0.5], 0.1, [1.1, 2.0, 1.1, 0.6], [0.2, 0.0], ["armchair_seat"], 0.31, 2
    ),
    Clock(Time(1, 0), 100, 10_000_000, True, False),
]


def same(a, b) -> bool:
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        return np.array_equal(np.asarray(a), np.asarray(b), equal_nan=True)
    if isinstance(a, float) and isinstance(b, float):
        return a == b or (math.isnan(a) and math.isnan(b))
    if isinstance(a, list | tuple):
        return len(a) == len(b) and all(same(x, y) for x, y in zip(a, b, strict=True))
    if hasattr(a, "__dataclass_fields__"):
        return all(same(getattr(a, f), getattr(b, f)) for f in a.__dataclass_fields__)
    return a == b


@pytest.mark.parametrize("msg", SAMPLES, ids=lambda m: type(m).__name__)
def test_round_trip(msg) -> None:
    decoded = type(msg).decode(msg.encode())
    assert same(decoded, msg)


def test_large_arrays_travel_as_binary() -> None:
    raw = msgpack.unpackb(scan().encode(), raw=False)
    assert isinstance(raw["ranges"], bytes) and len(raw["ranges"]) == 666 * 4
    image = msgpack.unpackb(SAMPLES[5].encode(), raw=False)
    assert isinstance(image["data"], bytes) and len(image["data"]) == 480 * 640 * 3


def test_ros_field_names() -> None:
    raw = msgpack.unpackb(Twist.planar(HEADER, 0.2, 0.1).encode(), raw=False)
    assert raw["linear"]["x"] == 0.2 and raw["angular"]["z"] == 0.1
    assert raw["header"]["stamp"] == {"sec": 12, "nanosec": 345_000_000}
    raw = msgpack.unpackb(SAMPLES[9].encode(), raw=False)
    assert raw["points"][0]["positions"] == [0.3, 0.0]


def corrupt(msg, path: str, value):
    """The encoded ``msg`` with the field at dotted ``path`` set to ``value`` (or removed)."""
    raw = msgpack.unpackb(msg.encode(), raw=False)
    *parents, last = path.split(".")
    node = raw
    for key in parents:
        node = node[int(key)] if key.isdigit() else node[key]
    if value is REMOVE:
        del node[last]
    else:
        node[last] = value
    return msgpack.packb(raw, use_bin_type=True)


REMOVE = object()


@pytest.mark.parametrize(
    ("msg", "path", "value", "field"),
    [
        (scan(), "angle_min", "wide", "angle_min"),  # wrong type
        (scan(), "range_max", REMOVE, "range_max"),  # missing field
        (scan(), "ranges", np.zeros(10, "<f4").tobytes(), "ranges"),  # wrong length
        (scan(), "ranges", [1.0] * 666, "ranges"),  # list, not binary
        (scan(), "header.stamp.nanosec", 2_000_000_000, "header.stamp.nanosec"),
        (scan(), "header", REMOVE, "header"),
        (Twist.planar(HEADER, 0.1, 0.2), "linear.x", math.nan, "linear.x"),  # NaN command
        (Twist.planar(HEADER, 0.1, 0.2), "angular.z", math.inf, "angular.z"),
        (Twist.planar(HEADER, 0.1, 0.2), "angular", REMOVE, "angular"),
        (SAMPLES[6], "position", [0.1], "position"),  # names vs values
        (SAMPLES[6], "name", [1, 2], "name"),
        (SAMPLES[5], "data", b"\x00" * 10, "data"),
        (SAMPLES[5], "encoding", "yuv422", "encoding"),
        (SAMPLES[9], "points.0.positions", [0.1], "points[0].positions"),
        (SAMPLES[9], "points.0.positions", [math.nan, 0.0], "points[0].positions"),
        (SAMPLES[11], "corners", [1.0, 2.0], "corners"),
        (SAMPLES[14], "pose", [1.0, 2.0], "pose"),
        (SAMPLES[15], "scan", 1, "scan"),
    ],
)
def test_malformed_payload_names_the_field(msg, path, value, field) -> None:
    with pytest.raises(MessageError) as info:
        type(msg).decode(corrupt(msg, path, value))
    assert info.value.message == type(msg).__name__
    assert info.value.field == field
    assert field in str(info.value)


@pytest.mark.parametrize("payload", [b"", b"\xc1", scan().encode()[:-7], b"\x93\x01\x02\x03"])
def test_truncated_or_foreign_bytes(payload: bytes) -> None:
    with pytest.raises(MessageError) as info:
        LaserScan.decode(payload)
    assert info.value.message == "LaserScan"


def test_topic_constraints_apply() -> None:
    vf = TOPICS["vf"]
    with pytest.raises(MessageError, match="data"):
        vf.decode(Float32MultiArray(HEADER, [0.0] * 7).encode())
    spiral_cmd = TOPICS["spiral_cmd"]
    with pytest.raises(MessageError, match="finite"):
        spiral_cmd.decode(Float32MultiArray(HEADER, [0.0, math.nan, 0.0]).encode())
    assert TOPICS["spiral_center"].decode(Float32MultiArray(HEADER, [math.nan] * 2).encode())


def test_keys_mirror_the_ros_topics() -> None:
    assert TOPICS["scan"].key("tiago") == "tiago/scan_raw"
    assert TOPICS["cmd_vel"].key("r2") == "r2/mobile_base_controller/cmd_vel"
    assert topic_for_key("tiago/xtion/rgb/image_raw", "tiago").name == "image"
    assert len({t.suffix for t in TOPICS.values()}) == len(TOPICS)
