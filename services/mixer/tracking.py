"""Where the tag is when the camera no longer sees it (the default profile's first remedy,
docs/design.md#arrival-and-target-lost). Pure, no I/O.

From each detection the tag's centre is placed in the robot frame (each vertical side's
length gives that side's depth, the two sides the centre and the printed face's normal; the
head angle turns it into the robot frame); between detections the base's own motion, from the
wheels' joint states, moves that estimate: so the head can turn to where the tag should be,
and a search can start from there. The pose approach places its goal from the same placement
(:func:`tag_pose_in_camera`), so head and base aim at one tag.

Frames: robot frame x forward, y left, origin at the wheel-axis midpoint; the camera's optical
centre is on the pan axis, ``delta_m`` ahead.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from common.camera import tag_features_problem
from common.odometry import Odometry, base_motion, move_point
from common.robot import Robot


def tag_pose_in_camera(
    features: np.ndarray, tag_size_m: float
) -> tuple[float, float, float] | None:
    """The tag's centre (forward, left) and the direction (rad) of its printed face's normal,
    in the camera's heading frame, from its 8 features (App. C: per corner row, col = -x/z;
    the corners top-left, top-right, bottom-right, bottom-left); None from features that are
    no tag's image (:func:`common.camera.tag_features_problem`: a side without depth).

    A vertical side of the upright tag, seen by the level camera, is ``size/z`` long at its
    own depth z whatever the tag's yaw: each side is placed exactly, and the centre is their
    midpoint (one depth for both sides, from their mean length, errs by up to 8 cm seen 72°
    off the normal from 0.9 m)."""
    if tag_features_problem(features) is not None:
        return None
    c = np.asarray(features, float).reshape(4, 2)
    sides = []
    for top, bottom in ((0, 3), (1, 2)):  # the viewer's left side, then the right
        depth = tag_size_m / abs(c[bottom, 0] - c[top, 0])
        sides.append((depth, depth * (c[top, 1] + c[bottom, 1]) / 2))
    (fl, ll), (fr, lr) = sides
    right = (fr - fl, lr - ll)  # the viewer's right; the normal is it turned clockwise
    return (fl + fr) / 2, (ll + lr) / 2, math.atan2(-right[0], right[1])


def camera_to_robot(
    point: tuple[float, float], head_pan: float, delta_m: float
) -> tuple[float, float]:
    """A point (forward, left) of the camera's heading frame in the robot frame: turned by the
    head angle about the pan axis, ``delta_m`` ahead of the base centre."""
    c, s = math.cos(head_pan), math.sin(head_pan)
    return delta_m + point[0] * c - point[1] * s, point[0] * s + point[1] * c


def tag_in_robot_frame(
    features: np.ndarray, head_pan: float, tag_size_m: float, delta_m: float
) -> tuple[float, float] | None:
    """The tag's centre (x, y) in the robot frame from its 8 features and the head angle; None
    from features that are no tag's image."""
    tag = tag_pose_in_camera(features, tag_size_m)
    return None if tag is None else camera_to_robot(tag[:2], head_pan, delta_m)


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
