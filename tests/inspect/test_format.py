"""What ``echo``, ``hz`` and the key resolution print and compute, without a network."""

from __future__ import annotations

import msgpack
import numpy as np
import pytest

from common.messages import (
    Header,
    Image,
    JointTrajectory,
    JointTrajectoryPoint,
    LaserScan,
    Time,
)
from common.topics import TOPICS
from deploy.inspect import Arrivals, format_array, format_fields, main, render, resolve_key

BEAMS = 666
ANGLE_MAX_RAD = 1.9198


def laser_scan(ranges: np.ndarray | None = None) -> LaserScan:
    """A scan of the sim's laser: 666 beams over ±1.9198 rad."""
    return LaserScan(
        header=Header(Time(12, 340_000_000), "base_laser_link"),
        angle_min=-ANGLE_MAX_RAD,
        angle_max=ANGLE_MAX_RAD,
        angle_increment=2 * ANGLE_MAX_RAD / (BEAMS - 1),
        scan_time=1 / 15,
        range_min=0.05,
        range_max=10.0,
        ranges=np.linspace(0.5, 9.5, BEAMS).astype(np.float32) if ranges is None else ranges,
    )


@pytest.mark.parametrize(
    ("spec", "key"),
    [
        ("scan", "ns1/scan_raw"),
        ("scan_raw", "ns1/scan_raw"),
        ("/scan_raw", "ns1/scan_raw"),
        ("ns1/scan_raw", "ns1/scan_raw"),
        ("robot2/scan_raw", "robot2/scan_raw"),
        ("fleet/robot2/xtion/rgb/image_raw", "fleet/robot2/xtion/rgb/image_raw"),
    ],
)
def test_a_key_is_a_name_a_suffix_or_a_full_key(spec: str, key: str) -> None:
    resolved, topic = resolve_key(spec, "ns1")
    assert resolved == key
    assert topic.suffix in key


def test_an_unknown_key_lists_the_known_topics(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["no/such/key", "--namespace", "ns1"], command="echo") == 2
    err = capsys.readouterr().err
    assert "unknown key 'no/such/key'" in err
    for topic in TOPICS.values():
        assert topic.key("ns1") in err


def test_a_scan_prints_its_stamp_and_a_summary_of_its_ranges() -> None:
    ranges = np.linspace(0.5, 9.5, BEAMS).astype(np.float32)
    ranges[:2] = np.nan
    ranges[-3:] = np.inf
    lines = format_fields(laser_scan(ranges))
    assert lines[:5] == [
        "header:",
        "  stamp:",
        "    sec: 12",
        "    nanosec: 340000000",
        "  frame_id: base_laser_link",
    ]
    (line,) = [line for line in lines if line.startswith("ranges:")]
    first = ", ".join(str(r) for r in ranges[2:5])
    assert line.startswith(f"ranges: [nan, nan, {first}, ...]")
    assert line.endswith(f"# {BEAMS} values, min {ranges[2]!s}, max {ranges[-4]!s}, 2 NaN, 3 inf")
    assert "intensities: []" in lines


def test_full_prints_every_value() -> None:
    assert format_array(np.arange(20, dtype=np.float32), full=True).count(",") == 19
    assert format_array(np.arange(20, dtype=np.float32)).endswith(
        "# 20 values, min 0.0, max 19.0, 0 NaN, 0 inf"
    )


def test_an_image_shows_its_size_and_encoding_not_its_bytes() -> None:
    pixels = np.zeros((480, 640, 3), np.uint8)
    lines = format_fields(Image.from_array(Header(Time(1, 0), "camera"), pixels), full=True)
    assert "height: 480" in lines and "width: 640" in lines and "encoding: rgb8" in lines
    assert "data: <921600 bytes>" in lines
    assert max(map(len, lines)) < 80


def test_a_list_of_messages_prints_as_yaml_items() -> None:
    point = JointTrajectoryPoint([0.25, 0.0], [], Time(0, 10_000_000))
    lines = format_fields(JointTrajectory(Header(), ["head_1_joint", "head_2_joint"], [point]))
    assert lines[lines.index("points:") + 1 :] == [
        "- positions: [0.25, 0.0]",
        "  velocities: []",
        "  time_from_start:",
        "    sec: 0",
        "    nanosec: 10000000",
    ]
    assert '  frame_id: ""' in lines


@pytest.mark.parametrize(
    ("payload", "reason"),
    [
        (b"\xc1 not msgpack", "not a msgpack payload"),
        (msgpack.packb({"header": 3}), "LaserScan.header: expected a map"),
        (laser_scan(np.ones(3, np.float32)).encode(), "LaserScan.ranges: expected 666 values"),
    ],
)
def test_a_malformed_payload_is_one_error_line(payload: bytes, reason: str) -> None:
    valid, text = render(payload, "ns1/scan_raw", TOPICS["scan"], raw=False, full=False)
    assert not valid
    assert "\n" not in text
    assert text.startswith("# error: malformed payload on ns1/scan_raw")
    assert reason in text


def test_raw_prints_the_map_as_sent() -> None:
    valid, text = render(laser_scan().encode(), "k", TOPICS["scan"], raw=True, full=False)
    assert valid
    assert f"ranges: <{4 * BEAMS} bytes>" in text


def test_arrivals_give_the_rate_and_the_spread_of_the_period() -> None:
    arrivals = Arrivals(window=4)
    for t in (0.0, 0.1, 0.2, 0.3, 0.5, 0.6, 0.7):
        arrivals.add(t)
    window = arrivals.windowed()
    overall = arrivals.overall()
    assert window is not None and overall is not None
    assert window.count == 4
    assert window.mean == pytest.approx(0.125)
    assert (window.min, window.max) == pytest.approx((0.1, 0.2))
    assert overall.count == 6
    assert overall.rate_hz == pytest.approx(6 / 0.7)
    assert overall.std == pytest.approx(np.std([0.1, 0.1, 0.1, 0.2, 0.1, 0.1]))
    assert overall.max == pytest.approx(0.2)


def test_one_arrival_gives_no_rate() -> None:
    arrivals = Arrivals(window=10)
    arrivals.add(1.0)
    assert arrivals.windowed() is None and arrivals.overall() is None
    assert arrivals.count == 1
