"""The base's own motion from its wheels' joint states, and what it does to a point fixed in the
world seen from the robot frame (x forward, y left; m, rad). Pure, no I/O."""

from __future__ import annotations

import math
from dataclasses import dataclass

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


def advance_pose(
    pose: tuple[float, float, float], forward_m: float, turn_rad: float
) -> tuple[float, float, float]:
    """The base's pose after it moved ``forward_m`` along an arc turning by ``turn_rad``: the
    chord at the mean heading (the inverse of :func:`move_point`)."""
    x, y, yaw = pose
    heading = yaw + turn_rad / 2
    return x + forward_m * math.cos(heading), y + forward_m * math.sin(heading), yaw + turn_rad
