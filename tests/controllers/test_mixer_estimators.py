"""The head's tag estimate (tracking) and the base's goal pose (approach) come from one
placement of the tag, exact on exact features (issue 18's suspicion that they can aim head
and base at different places)."""

import math

import numpy as np
import pytest

from services.mixer.approach import goal_in_robot_frame
from services.mixer.tracking import tag_in_robot_frame
from tests.controllers.test_mixer_remedies import ROBOT, TAG, TAG_SIZE, TAG_YAW, features_from

STANDOFF_M = 1.0


def robot_viewing(view_deg: float, distance_m: float, pan: float) -> tuple[float, float, float]:
    """A robot pose whose camera is ``distance_m`` from the tag, ``view_deg`` off its normal,
    looking at it with the head at ``pan``."""
    normal = TAG_YAW + math.radians(view_deg)
    camera = TAG[:2] + distance_m * np.array([math.cos(normal), math.sin(normal)])
    heading = normal + math.pi - pan
    d = ROBOT.head_delta_m
    return camera[0] - d * math.cos(heading), camera[1] - d * math.sin(heading), heading


def in_robot_frame(point: np.ndarray, pose: tuple[float, float, float]) -> tuple[float, float]:
    x, y, heading = pose
    dx, dy = point[0] - x, point[1] - y
    c, s = math.cos(heading), math.sin(heading)
    return c * dx + s * dy, -s * dx + c * dy


@pytest.mark.parametrize(
    ("view_deg", "distance_m", "pan"),
    [(0.0, 2.0, 0.0), (30.0, 1.5, 0.4), (-45.0, 2.5, -0.8), (72.0, 0.9, 1.0), (-70.0, 3.0, 0.2)],
)
def test_head_and_base_aim_at_the_same_tag_centre(view_deg, distance_m, pan) -> None:
    pose = robot_viewing(view_deg, distance_m, pan)
    s = features_from(*pose, pan)
    point = tag_in_robot_frame(s, pan, TAG_SIZE, ROBOT.head_delta_m)
    gx, gy, gh = goal_in_robot_frame(s, pan, TAG_SIZE, STANDOFF_M, ROBOT.head_delta_m)
    # the tag the goal was placed from: standoff ahead of the goal's camera, along its heading
    reach = ROBOT.head_delta_m + STANDOFF_M
    aimed = (gx + reach * math.cos(gh), gy + reach * math.sin(gh))
    assert point == pytest.approx(aimed, abs=1e-9)
    assert point == pytest.approx(in_robot_frame(TAG, pose), abs=1e-9)
