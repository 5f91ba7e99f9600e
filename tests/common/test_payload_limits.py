"""Payloads that decode into what no algorithm can take (issue 18, item 3): each is refused at
decode time with the one error type, and a decoder raises nothing else on any payload."""

import contextlib
import math
import random

import msgpack
import numpy as np
import pytest

from common.camera import reference_features
from common.messages import (
    Float32MultiArray,
    Header,
    Image,
    LaserScan,
    MessageError,
    Time,
)
from common.robot import load_robot
from common.topics import TOPICS

HEADER = Header(Time(12, 345_000_000), "base_link")
ROBOT = load_robot()
FEATURES = reference_features(
    np.array([3.0, 0.0, 1.1]),
    math.pi,
    0.2,
    1.0,
    ROBOT.camera_z_m,
    ROBOT.camera_f_px,
    ROBOT.camera_cx_px,
    ROBOT.camera_cy_px,
)


def scan(angle_min=-1.9198, angle_max=1.9198, increment=None, n=666, **fields) -> LaserScan:
    increment = (angle_max - angle_min) / (n - 1) if increment is None else increment
    values = {"range_min": 0.05, "range_max": 10.0} | fields
    ranges = np.full(n, 2.0, np.float32)
    return LaserScan(HEADER, angle_min, angle_max, increment, 0.0, 1 / 15, **values, ranges=ranges)


def refused(topic: str, payload: bytes, field: str) -> MessageError:
    with pytest.raises(MessageError) as info:
        TOPICS[topic].decode(payload)
    assert info.value.field == field
    return info.value


# --- LaserScan -------------------------------------------------------------------------------


def test_a_subnormal_angle_increment_is_a_message_error() -> None:
    refused("scan", scan(increment=5e-324, n=3).encode(), "angle_increment")


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"angle_min": -4.0, "angle_max": 4.0}, "angle_max"),  # over a turn
        ({"angle_min": -100.0, "angle_max": -99.0}, "angle_min"),  # beyond ±2π
        ({"angle_min": 1.0, "angle_max": -1.0}, "angle_max"),
        ({"increment": 0.01}, "ranges"),  # the angles imply 385 beams, 666 sent
        ({"range_min": -1.0}, "range_min"),
        ({"range_min": 5.0, "range_max": 1.0}, "range_max"),
    ],
)
def test_scan_angles_and_ranges_must_be_usable(kwargs, field) -> None:
    refused("scan", scan(**kwargs).encode(), field)


def test_a_full_turn_scan_decodes() -> None:
    n = 720
    full = scan(-math.pi, math.pi, 2 * math.pi / (n - 1), n)
    assert TOPICS["scan"].decode(full.encode()).ranges.size == n


# --- Image -----------------------------------------------------------------------------------


@pytest.mark.parametrize(("height", "width", "field"), [(0, 640, "height"), (480, 0, "width")])
def test_an_empty_image_is_a_message_error(height, width, field) -> None:
    image = Image(HEADER, height, width, "rgb8", 0, width * 3, b"\x00" * (height * width * 3))
    refused("image", image.encode(), field)


def test_a_depth_image_on_the_colour_key_is_a_message_error() -> None:
    """A 32FC1 depth image is a valid Image, but not what the detector can take (cv2.error)."""
    depth = Image.from_array(HEADER, np.ones((48, 64), np.float32), Image.DEPTH_ENCODING)
    refused("image", depth.encode(), "encoding")
    mono = Image.from_array(HEADER, np.zeros((48, 64), np.uint8), "mono8")
    assert TOPICS["image"].decode(mono.encode()).encoding == "mono8"


# --- the features (NS/ibvs/vf) ---------------------------------------------------------------


@pytest.mark.parametrize(
    "data",
    [
        [0.0] * 8,  # every corner at the image centre: no side, no depth
        [0.1, 0.1, 0.1, 0.2, 0.1, 0.2, 0.1, 0.1],  # flat: the vertical sides have no length
        [1e200, 0.0, 1e200, 0.1, -1e200, 0.1, -1e200, 0.0],  # beyond any camera's view
        [*FEATURES[:7], math.nan],  # half lost
        [*FEATURES[:7], math.inf],
    ],
)
def test_degenerate_features_are_a_message_error(data) -> None:
    refused("vf", Float32MultiArray(HEADER, list(data)).encode(), "data")


def test_a_tags_features_and_the_lost_tags_nan_decode() -> None:
    assert np.allclose(
        TOPICS["vf"].decode(Float32MultiArray(HEADER, FEATURES.tolist()).encode()).data,
        FEATURES,
    )
    lost = TOPICS["vf"].decode(Float32MultiArray(HEADER, [math.nan] * 8).encode())
    assert all(math.isnan(v) for v in lost.data)


# --- the spiral centre (NS/spiral/center) ----------------------------------------------------


@pytest.mark.parametrize(
    "data",
    [
        [0.5, math.inf],  # math.cos(inf) in the guard's corridor test
        [0.5, math.nan],
        [math.inf, 0.0],
        [-0.5, 0.0],
        [0.5, 4.0],  # a bearing beyond ±π
    ],
)
def test_an_unusable_spiral_centre_is_a_message_error(data) -> None:
    refused("spiral_center", Float32MultiArray(HEADER, data).encode(), "data")


@pytest.mark.parametrize("data", [[math.nan, math.nan], [0.8, -math.pi], [1.2, 0.3]])
def test_a_centre_or_no_obstacle_decodes(data) -> None:
    """NaN d is "no obstacle", as laser_processing publishes it ([NaN, NaN])."""
    decoded = TOPICS["spiral_center"].decode(Float32MultiArray(HEADER, data).encode()).data
    assert np.array_equal(decoded, data, equal_nan=True)


# --- any payload -----------------------------------------------------------------------------

ODD_VALUES = [
    0,
    -1,
    1,
    2**63 - 1,
    -(2**63),
    0.0,
    -0.0,
    5e-324,
    1e308,
    -1e308,
    math.inf,
    -math.inf,
    math.nan,
    True,
    None,
    "",
    "rgb8",
    b"",
    b"\x00" * 12,
    [],
    [0.0] * 8,
    [math.nan] * 2,
    {},
]


def leaves(node, path=()):
    """Every (path, value) of a decoded msgpack tree."""
    if isinstance(node, dict):
        for key, value in node.items():
            yield from leaves(value, (*path, key))
    elif isinstance(node, list) and node and isinstance(node[0], dict | list):
        for i, value in enumerate(node):
            yield from leaves(value, (*path, i))
    else:
        yield path, node


def with_leaf(tree, path, value):
    if not path:
        return value
    copy = dict(tree) if isinstance(tree, dict) else list(tree)
    copy[path[0]] = with_leaf(tree[path[0]], path[1:], value)
    return copy


def good_payloads() -> dict[str, bytes]:
    """One valid payload per topic, each through its own constraints."""
    from tests.common.test_messages import SAMPLES

    by_type = {type(m): m for m in SAMPLES}
    payloads = {}
    for name, topic in TOPICS.items():
        if topic.type is Float32MultiArray:
            n = topic.constraints.get("length", 2)
            data = FEATURES.tolist() if n == 8 else [0.5, 0.1, 0.0][:n]
            payloads[name] = Float32MultiArray(HEADER, data).encode()
        else:
            payloads[name] = by_type[topic.type].encode()
        TOPICS[name].decode(payloads[name])
    return payloads


@pytest.mark.parametrize("topic", sorted(TOPICS))
def test_a_decoder_raises_only_message_errors(topic: str) -> None:
    """Every leaf of a valid payload replaced by odd values, one at a time and a few at
    once: each decodes or is a MessageError, never another exception."""
    tree = msgpack.unpackb(good_payloads()[topic], raw=False)
    paths = [p for p, _ in leaves(tree)]
    rng = random.Random(topic)
    trials = [[(p, v)] for p in paths for v in ODD_VALUES]
    trials += [[(rng.choice(paths), rng.choice(ODD_VALUES)) for _ in range(3)] for _ in range(200)]
    for changes in trials:
        mutated = tree
        for path, value in changes:
            mutated = with_leaf(mutated, path, value)
        with contextlib.suppress(MessageError):
            TOPICS[topic].decode(msgpack.packb(mutated, use_bin_type=True))
