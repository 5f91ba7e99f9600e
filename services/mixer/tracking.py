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
from common.odometry import Odometry, base_motion, move_point
from common.robot import Robot


def tag_in_robot_frame(
    features: np.ndarray, head_pan: float, tag_size_m: float, delta_m: float
) -> tuple[float, float] | None:
    """The tag's centre (x, y) in the robot frame from its 8 features and the head angle; None
    from features that are no tag's image (no depth)."""
    depth = depth_from_tag(features, tag_size_m)
    if depth is None:
        return None
    left = float(np.mean(np.asarray(features, float)[1::2])) * depth  # col = -x/z: + is left
    c, sn = math.cos(head_pan), math.sin(head_pan)
    return delta_m + depth * c - left * sn, depth * sn + left * c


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
    """Measure the tag when ``features`` are fresh (and a tag's image); otherwise carry the
    last estimate along the base's motion since the previous update."""
    point = None
    if features is not None:
        point = tag_in_robot_frame(features, head_pan, tag_size_m, robot.head_delta_m)
    if point is not None:
        return TagEstimate(point, t_s, odometry)
    if estimate.point is None or estimate.odometry is None:
        return TagEstimate(None, estimate.seen_s, odometry)
    forward, turn = base_motion(estimate.odometry, odometry, robot)
    return TagEstimate(move_point(estimate.point, forward, turn), estimate.seen_s, odometry)
