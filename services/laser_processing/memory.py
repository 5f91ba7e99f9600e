"""O_s remembered behind the laser's field of view (a remedy of the default profile,
docs/design.md#profiles).

The laser sees ±110° around the robot's heading. Entering the spiral, the base turns until the
obstacle is at its side, and can overshoot so that the obstacle passes behind that field: the
scan then holds nothing, the spiral's command is zero and the robot stands, or worse, believes
the way clear. Obstacles are static: one seen a moment ago, now where the laser cannot look, is
still there. So for ``memory_s`` the last O_s is carried along the base's own motion (the
wheels' odometry) and published as long as it lies outside the laser's field of view; inside
the field, what the laser does not see is not there. Pure, no I/O.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

from common.odometry import Odometry, base_motion, move_point
from common.robot import Robot

Point = tuple[float, float]


@dataclass(frozen=True)
class ObstacleMemory:
    """The last O_s (robot frame, m) as it moves with the base, the obstacle count then, when
    it was last seen (s) and the wheel angles it was last moved to."""

    point: Point | None = None
    count: int = 0
    seen_s: float = -math.inf
    odometry: Odometry | None = None


def beyond_laser_view_rad(point: Point, robot: Robot) -> float:
    """How far (rad) ``point``'s bearing from the laser lies beyond the laser's angles (0 or
    less inside)."""
    bearing = math.atan2(point[1], point[0] - robot.laser_x_m)
    return max(robot.laser_angle_min_rad - bearing, bearing - robot.laser_angle_max_rad)


def in_laser_view(point: Point, robot: Robot, margin_rad: float) -> bool:
    """Whether the laser would see ``point``: within its angles (less ``margin_rad``) and
    range."""
    dx, dy = point[0] - robot.laser_x_m, point[1]
    bearing = math.atan2(dy, dx)
    low, high = robot.laser_angle_min_rad + margin_rad, robot.laser_angle_max_rad - margin_rad
    return low <= bearing <= high and math.hypot(dx, dy) < robot.laser_range_max_m


def recall(
    memory: ObstacleMemory,
    seen: Point | None,
    count: int,
    t_s: float,
    odometry: Odometry | None,
    memory_s: float,
    margin_rad: float,
    robot: Robot,
    max_beyond_rad: float = math.pi,
    nearer_than_seen: bool = False,
) -> tuple[ObstacleMemory, Point | None, int]:
    """(memory, O_s to publish, count): what the scan found, else the remembered O_s while
    it is out of the laser's view, no more than ``max_beyond_rad`` past its edge (one well
    behind the robot is no reason to turn), and younger than ``memory_s`` (0: no memory).

    With ``nearer_than_seen`` the remembered O_s also wins over a found one farther away: the
    nearest obstacle gone behind the field of view is still the nearest, and a spiral that
    turned it out of sight must not jump to the next obstacle in view, metres off on the other
    side, and circle that the other way round (seed 137's room_013). It then holds wherever
    behind the robot it lies (``max_beyond_rad`` is for a scan that finds nothing): nearer
    than d*, the spiral's law turns the base to put the obstacle straight behind it. It keeps
    the time it was last seen, so it is given up after ``memory_s`` all the same."""
    if seen is not None:
        carried = (
            _carried(memory, t_s, odometry, memory_s, margin_rad, robot, math.pi)
            if nearer_than_seen
            else None
        )
        if carried is not None and math.hypot(*carried) < math.hypot(*seen):
            return replace(memory, point=carried, odometry=odometry), carried, count
        return ObstacleMemory(seen, count, t_s, odometry), seen, count
    carried = _carried(memory, t_s, odometry, memory_s, margin_rad, robot, max_beyond_rad)
    if carried is None:
        return ObstacleMemory(), None, 0
    return replace(memory, point=carried, odometry=odometry), carried, memory.count


def _carried(
    memory: ObstacleMemory,
    t_s: float,
    odometry: Odometry | None,
    memory_s: float,
    margin_rad: float,
    robot: Robot,
    max_beyond_rad: float,
) -> Point | None:
    """The remembered O_s moved along the base's motion since, while it is younger than
    ``memory_s`` and out of the laser's view by no more than ``max_beyond_rad``; else None."""
    if memory.point is None or memory_s <= 0 or t_s - memory.seen_s > memory_s:
        return None
    point = memory.point
    if odometry is not None and memory.odometry is not None:
        point = move_point(point, *base_motion(memory.odometry, odometry, robot))
    beyond = beyond_laser_view_rad(point, robot)
    if in_laser_view(point, robot, margin_rad) or beyond > max_beyond_rad:
        return None
    return point
