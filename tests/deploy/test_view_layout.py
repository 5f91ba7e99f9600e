"""The Foxglove layout shipped with ``view`` names only channels that the view advertises, each
field it plots exists in that channel's ROS 2 type, and the view's drawing and frames."""

from __future__ import annotations

import json
import math
import re

import cv2
import numpy as np
import pytest

from common import ros2
from common.messages import Header, Image, SimTruth
from common.robot import load_robot
from common.ros2_scene import tf_message
from deploy.view import CHANNELS, LAYOUT, annotated_jpeg


def layout_paths() -> list[str]:
    text = LAYOUT.read_text()
    return re.findall(r'"(/[A-Za-z0-9_/]+(?:\.[A-Za-z0-9_.\[\]]+)?)"', text)


def test_the_layout_names_channels_the_view_has_and_fields_their_types_have() -> None:
    json.loads(LAYOUT.read_text())
    paths = layout_paths()
    assert paths
    for path in paths:
        topic, _, fields = path.partition(".")
        assert topic in CHANNELS, topic
        ros_type = CHANNELS[topic]
        for field in filter(None, re.split(r"\.|\[\d+\]", fields)):
            _, defs = ros2.TYPESTORE.fielddefs[ros_type]
            kinds = dict(defs)
            assert field in kinds, f"{path}: {ros_type} has no field {field!r}"
            kind, detail = kinds[field]
            if kind.name == "NAME":
                ros_type = detail
            elif kind.name in ("SEQUENCE", "ARRAY") and detail[0][0].name == "NAME":
                ros_type = detail[0][1]


def test_the_camera_frame_looks_along_the_cameras_yaw() -> None:
    truth = SimTruth(Header.at(0), [1.0, 2.0, 0.3], 0.0, [1.1, 2.0, 1.1, 0.3], [0, 0], [], 1.0, 0)
    tf = {t.child_frame_id: t.transform for t in tf_message(truth, load_robot()).transforms}
    q = tf["xtion_rgb_optical_frame"].rotation
    # the optical z axis (third column of the rotation) is the world's (cos yaw, sin yaw, 0)
    z = (2 * (q.x * q.z + q.w * q.y), 2 * (q.y * q.z - q.w * q.x), 1 - 2 * (q.x**2 + q.y**2))
    assert z == pytest.approx((math.cos(0.3), math.sin(0.3), 0.0), abs=1e-12)


def test_the_corners_are_drawn_on_the_image() -> None:
    image = Image.from_array(Header.at(0), np.zeros((48, 64, 3), np.uint8))
    plain = cv2.imdecode(np.frombuffer(annotated_jpeg(image, None, None), np.uint8), 1)
    drawn = cv2.imdecode(
        np.frombuffer(annotated_jpeg(image, [10, 10, 50, 10, 50, 40, 10, 40], None), np.uint8), 1
    )
    assert plain.max() < 30
    assert drawn[10, 30, 1] > 150  # the green top edge
