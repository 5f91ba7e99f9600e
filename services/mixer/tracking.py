"""Where the tag is when the camera no longer sees it (SPEC §3.5's first remedy). Pure, no I/O.

From each detection the tag's centre is placed in the robot frame (its bearing from the mean
column feature and the head angle, its depth from its apparent size); between detections the
base's own motion, from the wheels' joint states, moves that estimate: so the head can turn to
where the tag should be, and a search can start from there.

Frames: robot frame x forward, y left, origin at the wheel-axis midpoint; the camera's optical
centre is on the pan axis, ``delta_m`` ahead.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from common.camera import depth_from_tag
from common.robot import Robot


@dataclass(frozen=True)
class Odometry:
    """Wheel angles (rad) at one instant, to difference with the next."""

    left_rad: float
    right_rad: float


def base_motion(before: Odometry, after: Odometry, robot: Robot) -> tuple[float, float]:
    """The base's (distance forward (m), turn (rad)) between two wheel readings."""
    left = (after.left_rad - before.left_rad) * robot.wheel_radius_m
    right = (after.right_rad - before.right_rad) * robot.wheel_radius_m
    return (left + right) / 2, (right - left) / robot.wheel_separation_m


def tag_in_robot_frame(
    features: np.ndarray, head_pan: float, tag_size_m: float, delta_m: float
) -> tuple[float, float]:
    """The tag's centre (x, y) in the robot frame from its 8 features and the head angle."""
    depth = depth_from_tag(features, tag_size_m)
    left = float(np.mean(np.asarray(features, float)[1::2])) * depth  # col = -x/z: + is left
    c, sn = math.cos(head_pan), math.sin(head_pan)
    return delta_m + depth * c - left * sn, depth * sn + left * c


def move_point(
    point: tuple[float, float], forward_m: float, turn_rad: float
) -> tuple[float, float]:
    """A fixed point's coordinates in the robot frame after the base moved ``forward_m`` along
    an arc turning by ``turn_rad``."""
    half = turn_rad / 2
    dx, dy = forward_m * math.cos(half), forward_m * math.sin(half)
    x, y = point[0] - dx, point[1] - dy
    c, s = math.cos(turn_rad), math.sin(turn_rad)
    return c * x + s * y, -s * x + c * y


def pan_towards(point: tuple[float, float], delta_m: float, limit_rad: float) -> float:
    """The head angle (rad) that points the camera at ``point``, within the pan limit."""
    return float(np.clip(math.atan2(point[1], point[0] - delta_m), -limit_rad, limit_rad))


@dataclass(frozen=True)
class TagEstimate:
    """The tag's centre in the robot frame and when it was last seen (s), or nothing yet."""

    point: tuple[float, float] | None = None
    seen_s: float | None = None
    odometry: Odometry | None = None


def update_estimate(
    estimate: TagEstimate,
    t_s: float,
    odometry: Odometry,
    features: np.ndarray | None,
    head_pan: float,
    tag_size_m: float,
    robot: Robot,
) -> TagEstimate:
    """Measure the tag when ``features`` are fresh; otherwise carry the last estimate along the
    base's motion since the previous update."""
    if features is not None:
        point = tag_in_robot_frame(features, head_pan, tag_size_m, robot.head_delta_m)
        return TagEstimate(point, t_s, odometry)
    if estimate.point is None or estimate.odometry is None:
        return TagEstimate(None, estimate.seen_s, odometry)
    forward, turn = base_motion(estimate.odometry, odometry, robot)
    return TagEstimate(move_point(estimate.point, forward, turn), estimate.seen_s, odometry)
