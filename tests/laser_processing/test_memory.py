"""O_s remembered behind the laser's field of view (the default profile's memory)."""

import math

import pytest

from common.odometry import Odometry
from common.robot import load_robot
from services.laser_processing.memory import ObstacleMemory, in_laser_view, recall, side_to_hold

ROBOT = load_robot()
MARGIN = math.radians(5.0)


def turned(start: Odometry, turn_rad: float) -> Odometry:
    """Wheel angles after the base turned in place by ``turn_rad`` (left positive)."""
    arc = turn_rad * ROBOT.wheel_separation_m / 2 / ROBOT.wheel_radius_m
    return Odometry(start.left_rad - arc, start.right_rad + arc)


def test_an_obstacle_gone_behind_the_field_of_view_is_remembered_where_it_went() -> None:
    start = Odometry(0.0, 0.0)
    memory, point, count = recall(ObstacleMemory(), (0.0, 0.75), 1, 0.0, start, 3.0, MARGIN, ROBOT)
    assert point == (0.0, 0.75) and count == 1
    # the base turns right by 40°: the obstacle, at the robot's left, falls behind the laser
    memory, point, count = recall(
        memory, None, 0, 0.5, turned(start, -math.radians(40)), 3.0, MARGIN, ROBOT
    )
    assert count == 1
    assert math.degrees(math.atan2(point[1], point[0])) == pytest.approx(130.0, abs=0.5)
    assert math.hypot(*point) == pytest.approx(0.75, abs=1e-6)
    assert not in_laser_view(point, ROBOT, MARGIN)


def test_what_the_laser_should_see_and_does_not_is_gone() -> None:
    memory, _, _ = recall(ObstacleMemory(), (1.5, 0.0), 1, 0.0, Odometry(0, 0), 3.0, MARGIN, ROBOT)
    _, point, count = recall(memory, None, 0, 0.1, Odometry(0, 0), 3.0, MARGIN, ROBOT)
    assert point is None and count == 0


def test_memory_fades_and_the_thesis_has_none() -> None:
    start = Odometry(0.0, 0.0)
    behind = turned(start, -math.radians(40))
    memory, _, _ = recall(ObstacleMemory(), (0.0, 0.75), 1, 0.0, start, 3.0, MARGIN, ROBOT)
    assert recall(memory, None, 0, 3.5, behind, 3.0, MARGIN, ROBOT)[1] is None
    assert recall(memory, None, 0, 0.5, behind, 0.0, MARGIN, ROBOT)[1] is None


def test_the_nearest_obstacle_gone_behind_wins_over_a_farther_one_on_the_other_side() -> None:
    """Seed 137's room_013: the spiral, nearer than d*, turned a cylinder 0.6 m off to straight
    behind the robot, and O_s jumped to a table 2.9 m off on the other side."""
    start = Odometry(0.0, 0.0)
    memory, _, _ = recall(
        ObstacleMemory(), (0.0, 0.6), 1, 0.0, start, 1.0, MARGIN, ROBOT, nearer_than_seen=True
    )
    behind = turned(start, -math.radians(80))  # the cylinder at 170°, 60° past the laser's edge
    far = (-0.5, -2.85)  # in view, at -100°
    memory, point, count = recall(
        memory, far, 2, 0.5, behind, 1.0, MARGIN, ROBOT, math.radians(30), nearer_than_seen=True
    )
    assert math.degrees(math.atan2(point[1], point[0])) == pytest.approx(170.0, abs=0.5)
    assert count == 2
    # without the rule, or once the memory is older than memory_s, what the scan found
    assert recall(memory, far, 2, 0.6, behind, 1.0, MARGIN, ROBOT, math.radians(30))[1] == far
    late = recall(memory, far, 2, 1.1, behind, 1.0, MARGIN, ROBOT, nearer_than_seen=True)
    assert late[1] == far
    # one found on the same side is that obstacle's part still in view, or another there: as ever
    same_side = (-0.5, 2.85)
    taken = recall(memory, same_side, 2, 0.6, behind, 1.0, MARGIN, ROBOT, nearer_than_seen=True)
    assert taken[1] == same_side
    # a found obstacle nearer than the remembered one is the nearest
    near = (0.5, 0.0)
    nearer = recall(memory, near, 2, 0.6, behind, 1.0, MARGIN, ROBOT, nearer_than_seen=True)
    assert nearer[1] == near


def test_while_one_is_held_the_last_found_is_remembered_too() -> None:
    """Held against a farther O_s, the nearer one must not stand for the scans' own memory: once
    it is given up, a scan that finds nothing still has the last O_s found (seed 137's
    room_020, where a first form of the hold dropped the box being circled)."""
    start = Odometry(0.0, 0.0)
    memory, _, _ = recall(
        ObstacleMemory(), (0.0, 0.6), 1, 0.0, start, 1.0, MARGIN, ROBOT, nearer_than_seen=True
    )
    behind = turned(start, -math.radians(80))
    far = (-0.5, -2.85)
    memory, _, _ = recall(memory, far, 2, 0.5, behind, 1.0, MARGIN, ROBOT, nearer_than_seen=True)
    # the base turns left by 20°: the farther one goes just past the field's edge, and the
    # held one, found at t = 0, is older than memory_s at t = 1.2
    memory, point, count = recall(
        memory,
        None,
        0,
        1.2,
        turned(behind, math.radians(20)),
        1.0,
        MARGIN,
        ROBOT,
        math.radians(30),
        nearer_than_seen=True,
    )
    assert count == 2
    assert math.hypot(*point) == pytest.approx(math.hypot(*far), abs=1e-6)
    assert not in_laser_view(point, ROBOT, MARGIN)


def test_the_side_is_held_only_while_the_base_turns_in_place() -> None:
    start = Odometry(0.0, 0.0)
    spun = turned(start, math.radians(10))
    step = 0.01 / ROBOT.wheel_radius_m  # both wheels 1 cm forward
    ahead = Odometry(start.left_rad + step, start.right_rad + step)
    assert side_to_hold((0.3, 0.2), start, spun, ROBOT, 0.005) == 1
    assert side_to_hold((0.3, -0.2), start, spun, ROBOT, 0.005) == -1
    assert side_to_hold((0.3, 0.2), start, ahead, ROBOT, 0.005) == 0
    assert side_to_hold((0.3, 0.2), start, ahead, ROBOT, 0.02) == 1
    assert side_to_hold(None, start, spun, ROBOT, 0.005) == 0
    assert side_to_hold((0.3, 0.2), None, spun, ROBOT, 0.005) == 0
