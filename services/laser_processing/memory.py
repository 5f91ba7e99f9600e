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
from dataclasses import dataclass

from common.odometry import Odometry, base_motion, move_point
from common.robot import Robot

Point = tuple[float, float]


@dataclass(frozen=True)
class ObstacleMemory:
    """The last O_s the scan found (robot frame, m) as it moves with the base, the obstacle
    count then, when it was found (s) and the wheel angles both points were last moved to; and
    with ``nearer_than_seen`` the nearest O_s gone out of view, held against farther ones found
    since, and when it was last found."""

    point: Point | None = None
    count: int = 0
    seen_s: float = -math.inf
    odometry: Odometry | None = None
    held: Point | None = None
    held_s: float = -math.inf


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

    With ``nearer_than_seen`` a remembered O_s gone out of view is also held against one the
    scan finds farther away on the robot's other side: the spiral latched its sense (α*'s sign)
    on entry, and a centre that jumps from the left to the right turns the circle round. The
    spiral's law, nearer than d*, turns the base to put its obstacle straight behind; the
    scan then found a table 2.9 m off on the other side, and the robot circled back and forth
    for 150 s (seed 137's room_013). Held wherever behind the robot it lies, for ``memory_s``
    from when it was last found. The last O_s found is remembered beside it as before, so a
    scan that then finds nothing still has that; and one found on the same side (the same
    obstacle's part still in view) is taken as ever."""

    def carry(point: Point | None, found_s: float, beyond_rad: float) -> Point | None:
        return _carried(
            point, found_s, memory.odometry, t_s, odometry, memory_s, margin_rad, robot, beyond_rad
        )

    held, held_s = None, -math.inf
    if nearer_than_seen:
        candidates = [(memory.held, memory.held_s)]
        if seen is not None:
            candidates.append((memory.point, memory.seen_s))
        for point, found_s in candidates:
            carried = carry(point, found_s, math.pi)
            if carried is not None and (held is None or _norm(carried) < _norm(held)):
                held, held_s = carried, found_s
    if seen is not None:
        if held is not None and not (_norm(held) < _norm(seen) and _other_sides(held, seen)):
            held, held_s = None, -math.inf
        kept = ObstacleMemory(seen, count, t_s, odometry, held, held_s)
        return kept, seen if held is None else held, count
    last = carry(memory.point, memory.seen_s, max_beyond_rad)
    kept = ObstacleMemory(last, memory.count, memory.seen_s, odometry, held, held_s)
    if held is not None and (last is None or _norm(held) < _norm(last)):
        return kept, held, memory.count
    if last is None:
        return ObstacleMemory(), None, 0
    return kept, last, memory.count


def side_to_hold(
    last: Point | None,
    last_wheels: Odometry | None,
    wheels: Odometry | None,
    robot: Robot,
    in_place_m: float,
) -> int:
    """The side (+1 left, -1 right) of the last O_s published, for ``spiral_center``'s
    ``prefer_side``, while the base turns in place: it went less than ``in_place_m`` forward or
    back since then (its wheels at ``last_wheels``, now ``wheels``); else 0, no side held."""
    if last is None or last_wheels is None or wheels is None:
        return 0
    if abs(base_motion(last_wheels, wheels, robot)[0]) >= in_place_m:
        return 0
    return 1 if last[1] > 0 else -1


def _norm(point: Point) -> float:
    return math.hypot(*point)


def _other_sides(a: Point, b: Point) -> bool:
    """Whether ``a`` and ``b`` lie on opposite sides of the robot's heading (left, right)."""
    return (a[1] > 0) != (b[1] > 0)


def _carried(
    point: Point | None,
    found_s: float,
    moved_at: Odometry | None,
    t_s: float,
    odometry: Odometry | None,
    memory_s: float,
    margin_rad: float,
    robot: Robot,
    max_beyond_rad: float,
) -> Point | None:
    """``point``, found at ``found_s`` and last moved at the wheel angles ``moved_at``, moved
    along the base's motion to ``odometry``, while it is younger than ``memory_s`` and out of
    the laser's view by no more than ``max_beyond_rad``; else None."""
    if point is None or memory_s <= 0 or t_s - found_s > memory_s:
        return None
    if odometry is not None and moved_at is not None:
        point = move_point(point, *base_motion(moved_at, odometry, robot))
    beyond = beyond_laser_view_rad(point, robot)
    if in_laser_view(point, robot, margin_rad) or beyond > max_beyond_rad:
        return None
    return point
