"""The bag writer without a network (issue 14, item 2): each key on its ROS 2 channel and its
raw channel, log times that are sim times, malformed payloads kept raw and counted, and a bag
that the rosbags reader and the MCAP project's own reader both open."""

from __future__ import annotations

import struct
from pathlib import Path

import lz4.frame
import numpy as np
import pytest
from mcap.reader import make_reader
from rosbags.rosbag2 import Reader

from common import ros2
from common.messages import Clock, Header, Image, Int32, LaserScan, SimTruth, Time
from common.ros2_scene import DERIVED
from common.topics import TOPICS
from deploy.bag import (
    RAW_PREFIX,
    SPOOL_MAGIC,
    BagRecorder,
    BagWriter,
    Spool,
    SpoolError,
    SpoolReader,
    convert_spool,
    info,
    info_main,
    main,
    spool_path,
    topic_of_channel,
)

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


def samples() -> list[tuple[str, bytes]]:
    """What a recorder hears: 12 ticks of a run, then a malformed scan and a key of no topic."""
    out = []
    for tick in range(12):
        out.append((key("clock"), clock(tick).encode()))
        if tick % 6 == 0:
            out.append((key("scan"), scan(tick * 10_000_000).encode()))
        if tick % 3 == 0:
            out.append((key("image"), image(tick * 10_000_000).encode()))
        truth = SimTruth(Header.at(tick * 10_000_000), [0.1 * tick, 0, 0], 0, [0, 0, 1, 0])
        out.append((key("truth"), truth.encode()))
    out.append((key("mix_mode"), Int32(Header.at(110_000_000), 1).encode()))
    out.append((key("scan"), b"\x93not a scan"))  # at the last clock's time
    out.append((f"{NS}/someone/else", b"\x01\x02"))
    return out


@pytest.fixture
def bag(tmp_path: Path) -> Path:
    path = tmp_path / "bag"
    writer = BagWriter(path, NS)
    for sample in samples():
        writer.write(*sample)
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


# --- the spool: what a recording writes while the run goes on --------------------------------

RUN = {"scenario_name": "armchair", "clock": "lockstep"}


@pytest.fixture
def spool(tmp_path: Path) -> Path:
    spool = Spool(spool_path(tmp_path / "bag"), NS, RUN)
    for sample in samples():
        spool.append(*sample)
    spool.close()
    spool.append(key("clock"), clock(12).encode())  # too late: not kept
    assert spool.count == len(samples())
    return spool.path


def test_a_spool_gives_back_its_samples_in_order(spool: Path) -> None:
    assert spool.name == "bag.spool"
    reader = SpoolReader(spool)
    assert (reader.namespace, reader.run) == (NS, RUN)
    assert list(reader) == samples()
    assert reader.cut is None  # its end mark was read


def test_the_bag_from_a_spool_is_the_bag_written_live(spool: Path, bag: Path) -> None:
    converted, cut = convert_spool(spool, spool.with_name("converted"))
    assert cut is None and converted.path == spool.with_name("converted")
    assert converted.malformed == {key("scan"): 1}
    live = read_rosbags(bag)
    from_spool = read_rosbags(converted.path)
    run_channel = from_spool.pop("/reactive_nav/run")  # the run's settings, for a replay
    assert from_spool == live
    text = ros2.TYPESTORE.deserialize_cdr(run_channel[0][1], "std_msgs/msg/String")
    assert (
        run_channel[0][0] == 0 and text.data == '{"scenario_name": "armchair", "clock": "lockstep"}'
    )


def test_a_spool_cut_short_gives_the_samples_before_the_cut(tmp_path: Path) -> None:
    spool = Spool(tmp_path / "long.spool", NS)
    written = samples() * 200  # ~500 kB: several LZ4 blocks of 64 kB
    for sample in written:
        spool.append(*sample)
    spool.close()
    cut = tmp_path / "cut.spool"
    data = spool.path.read_bytes()
    cut.write_bytes(data[: len(data) // 2])  # a recorder killed mid-write
    reader = SpoolReader(cut)
    got = list(reader)
    assert 0 < len(got) < len(written)
    assert got == written[: len(got)]
    assert reader.cut is not None and f"cut.spool: cut short after {len(got)} samples" in reader.cut


def test_a_file_that_is_no_spool_is_named(tmp_path: Path) -> None:
    other = tmp_path / "other.spool"
    other.write_bytes(lz4.frame.compress(b"hello, world" * 4))
    with pytest.raises(SpoolError, match=r"other\.spool: not a reactive-nav spool"):
        SpoolReader(other)
    truncated = tmp_path / "short.spool"
    truncated.write_bytes(lz4.frame.compress(SPOOL_MAGIC + b"\x10"))
    with pytest.raises(SpoolError, match=r"short\.spool: its header is unreadable"):
        SpoolReader(truncated)
    header = b'{"run": null}'
    nameless = tmp_path / "nameless.spool"
    nameless.write_bytes(lz4.frame.compress(SPOOL_MAGIC + struct.pack("<I", len(header)) + header))
    with pytest.raises(SpoolError, match=r"nameless\.spool: its header has no namespace"):
        SpoolReader(nameless)


def test_bag_convert_writes_the_bag_and_removes_the_spool(
    spool: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert info_main(["convert", str(spool)]) == 0
    assert not spool.exists()
    bag = spool.with_suffix("")
    assert "messages on" in capsys.readouterr().out
    assert len(read_rosbags(bag)["/clock"]) == 12
    assert info_main(["convert", str(bag)]) == 2  # not a spool: said, nothing touched
    assert "expected a spool" in capsys.readouterr().err


def test_bag_convert_keeps_a_spool_cut_short(
    spool: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    cut = tmp_path / "cut.spool"
    cut.write_bytes(spool.read_bytes()[:-40])  # its last block cut, as at a kill
    assert info_main(["convert", str(cut)]) == 0
    assert "cut short after" in capsys.readouterr().err and cut.exists()
    assert (tmp_path / "cut").is_dir()


class _Subscription:
    """What a session would hand the recorder's callback; the test calls it instead."""

    def __init__(self) -> None:
        self.callback = None
        self.key_expr = ""

    def declare_subscriber(self, key_expr: str, callback):
        self.key_expr, self.callback = key_expr, callback
        return self

    def undeclare(self) -> None:
        self.callback = None


class _Sample:
    def __init__(self, key: str, payload: bytes) -> None:
        self.key_expr, self._payload = key, payload
        self.payload = self

    def to_bytes(self) -> bytes:
        return self._payload


@pytest.mark.parametrize("live", [False, True])
def test_a_recording_spooled_or_live_makes_the_same_bag(
    live: bool, bag: Path, tmp_path: Path
) -> None:
    session = _Subscription()
    path = tmp_path / "recorded"
    recorder = BagRecorder(session, NS, path, run=RUN, live=live)
    assert session.key_expr == f"{NS}/**"
    assert spool_path(path).exists() != live  # spooled: nothing in the bag until it stops
    for sample in samples():
        session.callback(_Sample(*sample))
    recorder.close()
    assert session.callback is None and not spool_path(path).exists()
    channels = read_rosbags(path)
    assert len(channels.pop("/reactive_nav/run")) == 1
    assert channels == read_rosbags(bag)
    assert "messages on" in recorder.summary()


def test_a_recording_never_overwrites_a_bag(bag: Path) -> None:
    with pytest.raises(FileExistsError, match="a bag is never overwritten"):
        BagRecorder(_Subscription(), NS, bag)


def test_a_spool_with_no_end_mark_was_cut_short(tmp_path: Path) -> None:
    spool = Spool(tmp_path / "killed.spool", NS)
    for sample in samples():
        spool.append(*sample)  # still in LZ4's buffer: only the header is on disk
    killed = tmp_path / "at_the_kill.spool"
    killed.write_bytes(spool.path.read_bytes())
    spool.close()
    reader = SpoolReader(killed)
    assert reader.namespace == NS and list(reader) == []
    assert reader.cut is not None and "no end mark" in reader.cut


def test_a_conversion_killed_before_is_done_again(spool: Path) -> None:
    partial = spool.with_name("bag.partial")
    (partial / "bag").mkdir(parents=True)  # what a conversion killed midway leaves
    (partial / "bag" / "bag.mcap").write_bytes(b"half")
    bag = spool.with_suffix("")
    writer, cut = convert_spool(spool, bag)
    assert cut is None and writer.path == bag and not partial.exists()
    assert len(read_rosbags(bag)["/clock"]) == 12
    with pytest.raises(FileExistsError, match="a bag is never overwritten"):
        convert_spool(spool, bag)


def test_a_sample_the_bag_cannot_take_is_left_out(
    spool: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    write = BagWriter.write

    def failing(self: BagWriter, key_: str, payload: bytes) -> None:
        if key_ == key("truth") and payload == next(p for k, p in samples() if k == key_):
            raise ValueError("a writer's failure")
        write(self, key_, payload)

    monkeypatch.setattr(BagWriter, "write", failing)
    writer, _ = convert_spool(spool, spool.with_suffix(""))
    assert len(read_rosbags(writer.path)["/sim/truth"]) == 11  # of 12: the rest are kept


def test_a_spool_that_cannot_be_written_says_so_when_closed(tmp_path: Path) -> None:
    spool = Spool(tmp_path / "full.spool", NS)
    spool.append(*samples()[0])

    class FullDisk:
        closed = False

        def write(self, _data: bytes) -> None:
            raise OSError(28, "No space left on device")

        def close(self) -> None:
            self.closed = True

    real, spool._file = spool._file, FullDisk()
    spool.append(*samples()[1])
    spool.append(*samples()[2])  # not tried: nothing is kept after a failed write
    real.close()
    with pytest.raises(OSError, match=r"full\.spool: spooling stopped after 1 samples"):
        spool.close()


def test_record_says_a_leftover_spool_is_converted_by_hand(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bag = tmp_path / "bag"
    spool_path(bag).write_bytes(b"")
    assert main(["--out", str(bag)]) == 2
    assert f"reactive-nav bag convert {spool_path(bag)}" in capsys.readouterr().err
    assert not bag.exists()
