"""The bag writer without a network (issue 14, item 2): each key on its ROS 2 channel and its
raw channel, log times that are sim times, malformed payloads kept raw and counted, and a bag
that the rosbags reader and the MCAP project's own reader both open."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from rosbags.rosbag2 import Reader

from common import ros2
from common.messages import Clock, Header, Image, Int32, LaserScan, SimTruth, Time
from common.ros2_scene import DERIVED
from common.topics import TOPICS
from deploy.bag import RAW_PREFIX, BagWriter, info, topic_of_channel

NS = "robot1"


def key(name: str) -> str:
    return TOPICS[name].key(NS)


def clock(tick: int) -> Clock:
    return Clock(Time.from_ns(tick * 10_000_000), tick, 10_000_000, tick % 6 == 0, tick % 3 == 0)


def scan(stamp_ns: int) -> LaserScan:
    ranges = np.linspace(0.5, 4.0, 9, dtype=np.float32)
    return LaserScan(
        Header.at(stamp_ns, "base_laser_link"),
        -1.5,
        1.5,
        0.375,
        0,
        0,
        0.0625,
        10,
        ranges,
        np.zeros(9, np.float32),
    )


def image(stamp_ns: int) -> Image:
    return Image(Header.at(stamp_ns, "xtion_rgb_optical_frame"), 2, 2, "rgb8", 0, 6, bytes(12))


@pytest.fixture
def bag(tmp_path: Path) -> Path:
    path = tmp_path / "bag"
    writer = BagWriter(path, NS)
    for tick in range(12):
        writer.write(key("clock"), clock(tick).encode())
        if tick % 6 == 0:
            writer.write(key("scan"), scan(tick * 10_000_000).encode())
        if tick % 3 == 0:
            writer.write(key("image"), image(tick * 10_000_000).encode())
        truth = SimTruth(Header.at(tick * 10_000_000), [0.1 * tick, 0, 0], 0, [0, 0, 1, 0])
        writer.write(key("truth"), truth.encode())
    writer.write(key("mix_mode"), Int32(Header.at(110_000_000), 1).encode())
    writer.write(key("scan"), b"\x93not a scan")  # at the last clock's time
    writer.write(f"{NS}/someone/else", b"\x01\x02")
    writer.close()
    assert writer.malformed == {key("scan"): 1}
    return path


def read_rosbags(path: Path) -> dict[str, list[tuple[int, bytes, str]]]:
    with Reader(path) as reader:
        channels: dict[str, list[tuple[int, bytes, str]]] = {
            c.topic: [] for c in reader.connections
        }
        for connection, timestamp, data in reader.messages():
            channels[connection.topic].append((timestamp, bytes(data), connection.msgtype))
    return channels


def test_each_key_is_on_its_ros2_channel_and_its_raw_channel(bag: Path) -> None:
    channels = read_rosbags(bag)
    assert len(channels["/clock"]) == len(channels[f"{RAW_PREFIX}/clock"]) == 12
    assert len(channels["/scan_raw"]) == 2
    assert len(channels[f"{RAW_PREFIX}/scan_raw"]) == 3  # the malformed one too
    assert len(channels["/xtion/rgb/image_raw"]) == 4
    assert f"{RAW_PREFIX}/xtion/rgb/image_raw" not in channels  # its ROS 2 form is exact
    assert [m[2] for m in channels[f"{RAW_PREFIX}/someone/else"]] == [ros2.PAYLOAD_TYPE]
    for channel, messages in channels.items():
        topic = topic_of_channel(channel)
        for _, data, msgtype in messages:
            if channel in DERIVED:
                assert msgtype == DERIVED[channel]
                ros2.TYPESTORE.deserialize_cdr(data, msgtype)
            elif topic is None:
                ros2.payload_from_cdr(data)
            else:
                assert msgtype == ros2.ros2_type(topic.type)
                ros2.deserialize(data, topic.type)


def test_the_raw_channel_holds_the_exact_payloads(bag: Path) -> None:
    channels = read_rosbags(bag)
    payloads = [ros2.payload_from_cdr(data) for _, data, _ in channels[f"{RAW_PREFIX}/scan_raw"]]
    assert payloads[0] == (key("scan"), scan(0).encode())
    assert payloads[2] == (key("scan"), b"\x93not a scan")
    image_back = ros2.deserialize(channels["/xtion/rgb/image_raw"][1][1], Image)
    assert image_back.encode() == image(30_000_000).encode()


def test_log_times_are_sim_times(bag: Path) -> None:
    channels = read_rosbags(bag)
    assert [t for t, _, _ in channels["/clock"]] == [tick * 10_000_000 for tick in range(12)]
    assert [t for t, _, _ in channels["/scan_raw"]] == [0, 60_000_000]
    assert [t for t, _, _ in channels["/mix/mode"]] == [110_000_000]  # its header's stamp
    assert channels[f"{RAW_PREFIX}/scan_raw"][2][0] == 110_000_000  # the last clock's


def test_mcaps_own_reader_sees_ros2_channels_with_schemas(bag: Path) -> None:
    with (bag / "bag.mcap").open("rb") as f:
        reader = make_reader(f)
        assert reader.get_header().profile == "ros2"
        counts: dict[str, int] = {}
        for schema, channel, message in reader.iter_messages():
            assert channel.message_encoding == "cdr"
            assert schema.encoding == "ros2msg" and schema.data
            assert message.log_time == message.publish_time
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
    assert counts == {topic: len(m) for topic, m in read_rosbags(bag).items()}


def test_a_bag_is_never_overwritten(bag: Path) -> None:
    with pytest.raises(Exception, match="exists"):
        BagWriter(bag, NS)


def test_info_says_what_the_bag_holds(bag: Path) -> None:
    text = info(bag)
    assert "Duration:          0.110 s" in text
    lines = {
        line.split()[0]: line.split()[1:] for line in text.splitlines() if line.startswith("  ")
    }
    assert lines["/clock"] == ["reactive_nav_msgs/msg/Clock", "12"]
    assert lines["/xtion/rgb/image_raw"] == ["sensor_msgs/msg/Image", "4"]


def test_the_scene_the_view_shows_is_kept_too(bag: Path) -> None:
    channels = read_rosbags(bag)
    assert len(channels["/tf"]) == 12  # a TFMessage each truth
    assert len(channels["/path"]) == 2  # a pose each 0.1 s of sim time: at 0 and 0.1 s
    tf = ros2.TYPESTORE.deserialize_cdr(channels["/tf"][-1][1], "tf2_msgs/msg/TFMessage")
    base = next(t for t in tf.transforms if t.child_frame_id == "base_footprint")
    assert base.transform.translation.x == pytest.approx(1.1)
