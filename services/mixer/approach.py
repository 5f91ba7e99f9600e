"""The pose approach: a position-based leg for when IBVS stalls with the head on its stop.
Pure, no I/O.

IBVS of (v, ω, ω_p) settles where the image error lies along what the three cannot move
together: with the head pinned at ±75° the base's forward motion is mostly sideways for the
camera, and IBVS brings every command to zero with the tag 15-150 px off (100 rooms, seed 1:
11 of the 23 failures). The way out is the switch of Gans and Hutchinson's hybrid visual
servoing: go to the goal pose by its position, then give the image back to IBVS. The goal
pose comes from the same four corners: each vertical side's length gives its depth (it is not
foreshortened by the tag's yaw), so the two sides place the tag's centre and its normal; the
goal is ``standoff`` along that normal (the tag placed as for the head, by
:func:`services.mixer.tracking.tag_pose_in_camera`). A unicycle's posture law (Astolfi's
polar coordinates) drives the base there, forward only, while the head keeps to the tag; where
the tag leaves the head's reach on the way, the goal is carried along by the wheels' odometry.

Frames as in :mod:`services.mixer.tracking`: robot x forward, y left; the camera's optical
centre on the pan axis, ``delta_m`` ahead.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from common.odometry import Odometry, base_motion, move_point
from common.robot import Robot
from services.mixer.tracking import camera_to_robot, tag_pose_in_camera


@dataclass(frozen=True)
class PostureGains:
    """Astolfi's law ``v = k_ρ·ρ·cos α``, ``ω = k_α·α + k_β·β`` (β = goal heading - α);
    locally stable for ``k_ρ > 0``, ``k_β < 0``, ``k_α > k_ρ`` (its linearisation about the
    goal, Siegwart & Nourbakhsh §3.6.2.4), which ``MixerParams.check`` enforces."""

    rho: float
    alpha: float
    beta: float


def _wrap(angle: float) -> float:
    return math.atan2(math.sin(angle), math.cos(angle))


def goal_in_robot_frame(
    features: np.ndarray, head_pan: float, tag_size_m: float, standoff_m: float, delta_m: float
) -> tuple[float, float, float] | None:
    """The goal base pose (x, y, heading) in the robot frame: the camera ``standoff_m`` in
    front of the tag along its normal, facing it, the head straight; None from features that
    are no tag's image. The tag is placed as for the head (:func:`tag_pose_in_camera`), so
    head and base aim at the same tag."""
    tag = tag_pose_in_camera(features, tag_size_m)
    if tag is None:
        return None
    forward, left, normal = tag
    camera = (forward + standoff_m * math.cos(normal), left + standoff_m * math.sin(normal))
    x, y = camera_to_robot(camera, head_pan, delta_m)
    goal_heading = _wrap(normal + math.pi + head_pan)
    return (
        x - delta_m * math.cos(goal_heading),
        y - delta_m * math.sin(goal_heading),
        goal_heading,
    )


def carry_pose(
    pose: tuple[float, float, float], forward_m: float, turn_rad: float
) -> tuple[float, float, float]:
    """A fixed pose's coordinates in the robot frame after the base moved ``forward_m`` along
    an arc turning by ``turn_rad``: the goal followed by odometry while the tag is out of
    view (the posture law may turn the base away from it on the way)."""
    x, y = move_point(pose[:2], forward_m, turn_rad)
    return x, y, _wrap(pose[2] - turn_rad)


@dataclass(frozen=True)
class GoalEstimate:
    """The goal base pose in the robot frame and the wheel angles it refers to."""

    pose: tuple[float, float, float]
    odometry: Odometry


def update_goal(
    estimate: GoalEstimate | None,
    odometry: Odometry,
    features: np.ndarray | None,
    head_pan: float,
    tag_size_m: float,
    standoff_m: float,
    robot: Robot,
) -> GoalEstimate | None:
    """The goal placed anew from fresh ``features`` (a tag's image); otherwise the last one
    carried along the base's motion since; None before the tag was ever seen."""
    pose = None
    if features is not None:
        pose = goal_in_robot_frame(features, head_pan, tag_size_m, standoff_m, robot.head_delta_m)
    if pose is not None:
        return GoalEstimate(pose, odometry)
    if estimate is None:
        return None
    moved = base_motion(estimate.odometry, odometry, robot)
    return GoalEstimate(carry_pose(estimate.pose, *moved), odometry)


def posture_command(
    goal: tuple[float, float, float], gains: PostureGains, in_place_m: float = 0.0
) -> tuple[float, float]:
    """(v, ω) towards ``goal`` (robot frame), forward only: ``v`` falls with ``cos α`` and
    is zero while the goal is behind, where the base turns towards it in place. Within
    ``in_place_m`` of the goal's position it turns in place to the goal's heading
    (ω = k_α·heading): there α, the bearing of a point the base stands on, is noise, and
    the polar law bangs ω between its limits (two_l_sofas: ±1 rad/s for 12 s)."""
    x, y, heading = goal
    rho = math.hypot(x, y)
    if rho < in_place_m:
        return 0.0, gains.alpha * heading
    alpha = math.atan2(y, x)
    beta = _wrap(heading - alpha)
    v = max(gains.rho * rho * math.cos(alpha), 0.0)
    return v, gains.alpha * alpha + gains.beta * beta


def at_goal(goal: tuple[float, float, float], distance_m: float, heading_rad: float) -> bool:
    """Whether the base is within ``distance_m`` and ``heading_rad`` of ``goal``."""
    return math.hypot(goal[0], goal[1]) < distance_m and abs(goal[2]) < heading_rad
