"""The gap behaviour (services/mixer/gap.py): a way through a gap the footprint fits through,
found on synthetic scans of the laser of common/robot.toml, and what the base does on it."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from common.odometry import Odometry
from services.mixer.approach import GoalEstimate
from services.mixer.compose import step
from services.mixer.gap import (
    find_gap_way,
    gap_command,
    half_width_m,
    held,
    legs_clear,
    patience_of,
    patience_s,
    remembered,
    taken,
    trailed,
)
from services.mixer.guard import scan_points
from services.mixer.model import GapHold, LaserSight, MixerState
from tests.controllers.test_mixer_remedies import (
    DEFAULT,
    GOAL,
    ROBOT,
    THESIS,
    features_from,
    inputs,
)
from tests.laser_processing.scans import Circle, Laser, box, scan

GAP = replace(DEFAULT, take_the_gap=True)  # a candidate, off in the default profile for now
LASER = Laser.of(ROBOT)
START = Odometry(0.0, 0.0)


def doorway(gap_m: float, x_m: float = 2.0, depth_m: float = 0.6) -> list:
    """Two cabinets across the way, ``x_m`` ahead, ``gap_m`` apart about y = 0, reaching
    the side walls 2.5 m either side: the gap is the only way."""
    side = 2.5 - gap_m / 2
    centre = gap_m / 2 + side / 2
    return [
        box((x_m, centre), (depth_m, side)),
        box((x_m, -centre), (depth_m, side)),
        box((x_m, 2.55), (8.0, 0.1)),
        box((x_m, -2.55), (8.0, 0.1)),
    ]


def points_of(shapes: list, pose: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> np.ndarray:
    """The returns of a scan from ``pose`` in the robot frame, as the mixer gets them."""
    return scan_points(
        scan(shapes, pose, LASER),
        LASER.angle_min,
        LASER.angle_increment,
        0.15,
        LASER.range_max,
        ROBOT.laser_x_m,
    )


def sight(shapes: list, pose: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> LaserSight:
    """The laser's own scan from ``pose``, as the mixer keeps it."""
    return LaserSight(
        scan(shapes, pose, LASER), LASER.angle_min, LASER.angle_increment, LASER.range_max
    )


OTHER_ROBOT = box((2.0, 0.0), (0.3, 0.3))  # another robot's body, come into the doorway


def test_the_way_runs_through_the_middle_of_a_doorway_the_footprint_fits() -> None:
    points = points_of(doorway(1.0))
    way = find_gap_way(points, (4.5, 0.4), START, DEFAULT, ROBOT)
    assert way is not None
    x, y, heading = way.pose
    assert x == pytest.approx(1.7, abs=0.05)  # the middle of the gap's near side
    assert y == pytest.approx(0.0, abs=0.05)
    assert heading == pytest.approx(math.atan2(0.4 - y, 4.5 - x), abs=1e-6)
    h = half_width_m(DEFAULT, ROBOT)
    assert legs_clear(points, np.array([[x, y]]), (4.5, 0.4), h, DEFAULT.gap_beyond_m)[0]


def test_no_way_through_a_gap_narrower_than_the_footprint_and_its_margins() -> None:
    narrow = 2 * half_width_m(DEFAULT, ROBOT) - 0.04
    assert find_gap_way(points_of(doorway(narrow)), (4.5, 0.0), START, DEFAULT, ROBOT) is None


def test_no_way_into_an_obstacle_nor_beyond_the_goal() -> None:
    """A lone box: the middles of pairs across its corner lie inside it, and the way round it
    is no gap; a goal nearer than the doorway has no way through it."""
    lone = [box((2.0, 0.0), (1.0, 1.2))]
    assert find_gap_way(points_of(lone), (4.0, 0.0), START, DEFAULT, ROBOT) is None
    assert find_gap_way(points_of(doorway(1.0)), (1.0, 0.0), START, DEFAULT, ROBOT) is None


def test_a_way_is_given_up_for_another_then_waited_on_then_yielded() -> None:
    """A return that moved onto the legs: another way if there is one; with none the base
    stands, for its patience, then goes back gap_retreat_m facing away, turns round and waits
    for a way."""
    clear = points_of(doorway(1.0))
    goal = (4.5, 0.0)
    hold = taken(find_gap_way(clear, goal, START, DEFAULT, ROBOT), 0.0, sight(doorway(1.0)), START)
    assert held(hold, 0.1, clear, START, goal, DEFAULT, ROBOT).phase == "going"
    robot_in_gap = points_of([*doorway(1.0), OTHER_ROBOT])
    now = sight([*doorway(1.0), OTHER_ROBOT])
    waiting = held(hold, 0.1, robot_in_gap, START, goal, DEFAULT, ROBOT, now)
    assert (waiting.phase, waiting.since_s) == ("waiting", 0.1)
    assert gap_command(waiting, DEFAULT) == (0.0, 0.0)
    patience = DEFAULT.gap_patience * DEFAULT.gap_wait_s
    still = held(waiting, 0.1 + patience - 0.01, robot_in_gap, START, goal, DEFAULT, ROBOT, now)
    assert still.phase == "waiting"
    assert held(waiting, 0.2, clear, START, goal, DEFAULT, ROBOT).phase == "going"
    backing = held(waiting, 0.1 + patience, robot_in_gap, START, goal, DEFAULT, ROBOT, now)
    assert backing.phase == "backing"
    assert backing.way.pose == pytest.approx((-DEFAULT.gap_retreat_m, 0.0, math.pi))
    v, omega = gap_command(backing, DEFAULT)
    assert v == -DEFAULT.gap_speed_mps and omega != 0.0  # a step back as it turns round
    stepped = replace(backing, way=GoalEstimate((-0.8, 0.0, math.pi), START))
    v, omega = gap_command(stepped, DEFAULT)
    assert v == 0.0 and omega != 0.0  # then round on the spot
    there = GapHold(GoalEstimate((0.0, 0.0, 0.0), START), "backing", 5.0)
    turning = held(there, 6.0, robot_in_gap, START, goal, DEFAULT, ROBOT)
    assert turning.phase == "turning"
    assert turning.way.pose == pytest.approx((0.0, 0.0, math.pi))
    round_ = GapHold(GoalEstimate((0.0, 0.0, 0.0), START), "turning", 6.0)
    yielded = held(round_, 7.0, robot_in_gap, START, goal, DEFAULT, ROBOT)
    assert yielded.standing
    assert held(yielded, 7.1, clear, START, goal, DEFAULT, ROBOT).phase == "going"
    late = 7.0 + DEFAULT.gap_wait_s
    assert held(yielded, late, robot_in_gap, START, goal, DEFAULT, ROBOT).way is None


def test_before_the_gap_the_base_yields_only_to_what_moved_onto_the_way() -> None:
    """The same box on the second leg, waited on for the patience; then the base backs off
    where the laser saw its place free when the hold began (it came there: another robot);
    the way ends (the spiral goes round) where the laser did not see that place then (from
    2 m to the left, behind a cabinet), for a table's top over legs that stood (the laser
    sees under the top), for what only the fused scan has (the depth's memory of a robot gone
    on), and with no laser scan. Backing off and coming back before a table's top kept a
    robot of seed 211 from its goal for the whole run; ending the way where it stood wedged
    one of seed 137 at a table's corner, so the base backs out of it first."""
    goal = (4.5, 0.0)
    shapes = doorway(1.0)
    way = find_gap_way(points_of(shapes), goal, START, DEFAULT, ROBOT)
    beyond = box((2.6, 0.0), (0.2, 0.3))
    legs = [Circle((2.6, y), 0.02) for y in (-0.13, 0.13)]
    left = (0.0, 2.0, 0.0)
    came = taken(way, 0.0, sight(shapes), START)
    cases = {  # (the hold, the fused returns, the laser's own scan now)
        "came": (came, points_of([*shapes, beyond]), sight([*shapes, beyond])),
        "hidden": (
            replace(came, seen=sight(shapes, left), seen_from=GoalEstimate(left, START)),
            points_of([*shapes, beyond]),
            sight([*shapes, beyond]),
        ),
        "table": (
            taken(way, 0.0, sight([*shapes, *legs]), START),
            points_of([*shapes, *legs, beyond]),
            sight([*shapes, *legs]),
        ),
        "remembered": (came, points_of([*shapes, beyond]), sight(shapes)),
        "no scan": (came, points_of([*shapes, beyond]), None),
    }
    patience = DEFAULT.gap_patience * DEFAULT.gap_wait_s
    after = {}
    for name, (hold, points, now) in cases.items():
        waiting = held(hold, 0.1, points, START, goal, DEFAULT, ROBOT, now)
        assert waiting.phase == "waiting", name
        later = held(waiting, 0.1 + patience, points, START, goal, DEFAULT, ROBOT, now)
        assert later.phase == "backing", name
        after[name] = later.giving_up
    assert after == {
        "came": False,
        "hidden": True,
        "table": True,
        "remembered": True,
        "no scan": True,
    }


def test_a_gap_given_up_is_backed_out_of_and_not_sought_again_before_the_spiral() -> None:
    """Backing out of a way given up for what stood there: round, gap_retreat_m back, round
    again, then no way held and none sought: the entry due before the same doorway goes to
    the spiral, which clears the mark."""
    clear = points_of(doorway(1.0))
    goal = (4.5, 0.0)
    backed = GapHold(GoalEstimate((0.0, 0.0, 0.0), START), "backing", 5.0, giving_up=True)
    turning = held(backed, 6.0, clear, START, goal, DEFAULT, ROBOT)
    assert turning.phase == "turning" and turning.giving_up
    round_ = replace(turning, way=GoalEstimate((0.0, 0.0, 0.0), START))
    given_up = held(round_, 7.0, clear, START, goal, DEFAULT, ROBOT)
    assert (given_up.way, given_up.phase) == (None, "given_up")
    assert held(given_up, 60.0, clear, START, goal, DEFAULT, ROBOT) == given_up
    points = points_of(doorway(1.0, x_m=1.0))
    seen = features_from(0.0, 0.0, 0.0, 0.0)
    tick = inputs(0.0, center=(0.75, 0.6), n=1, features=seen, visible=True, points=points)
    tick = replace(tick, odometry=START)
    new, out = step(MixerState(gap=given_up), tick, GAP, GOAL, ROBOT)
    assert out.controller == "spiral" and new.gap == GapHold(trail=new.gap.trail)
    _, out = step(MixerState(), tick, GAP, GOAL, ROBOT)
    assert out.controller == "gap"


def test_a_back_off_the_guard_holds_is_given_up_after_as_long_as_a_leg() -> None:
    """Backing out towards a return that came behind the base: the guard holds it short of
    the retreat's point; after as long as a leg may take it yields (or gives the gap up) where
    it stands instead of standing there for good."""
    far = GapHold(GoalEstimate((-1.0, 0.0, math.pi), START), "backing", 0.0)
    bound = DEFAULT.gap_lookahead_m / DEFAULT.gap_speed_mps
    clear = points_of(doorway(1.0))
    goal = (4.5, 0.0)
    assert held(far, bound, clear, START, goal, DEFAULT, ROBOT).phase == "backing"
    assert held(far, bound + 0.01, clear, START, goal, DEFAULT, ROBOT).phase == "yielded"
    giving_up = replace(far, giving_up=True)
    assert held(giving_up, bound + 0.01, clear, START, goal, DEFAULT, ROBOT).phase == "given_up"


def test_at_the_gaps_middle_the_way_goes_on_along_its_second_leg() -> None:
    clear = points_of(doorway(1.0))
    at_middle = GapHold(GoalEstimate((0.0, 0.0, 0.0), START), "going", 0.0)
    onward = held(at_middle, 1.0, clear, START, (4.5, 0.0), DEFAULT, ROBOT)
    assert (onward.leg, onward.phase) == (2, "going")
    assert onward.way.pose == pytest.approx((DEFAULT.gap_beyond_m, 0.0, 0.0))


def test_two_robots_draw_different_patience_the_same_at_every_run() -> None:
    assert patience_of("west") == patience_of("west")
    assert patience_of("west") != patience_of("east")
    assert all(0.0 <= patience_of(n) < 1.0 for n in ("west", "east", "fleet_00"))


def test_an_entry_due_before_a_doorway_drives_through_it_instead() -> None:
    """IBVS drives at a doorway 2 m ahead; the fixed criterion's entry is due (O_s 0.75 m
    off); with take_the_gap the entry is refused and the base drives to the gap's middle; the
    default profile (the behaviour off) and the thesis' enter the spiral."""
    points = points_of(doorway(1.0, x_m=1.0))
    seen = features_from(0.0, 0.0, 0.0, 0.0)  # the tag at (4, 1), its goal pose beyond
    tick = inputs(0.0, center=(0.75, 0.6), n=1, features=seen, visible=True, points=points)
    tick = replace(tick, odometry=START)
    new, out = step(MixerState(), tick, GAP, GOAL, ROBOT)
    assert new.state == 0 and out.controller == "gap"
    assert new.gap.way is not None and new.gap.way.pose[1] == pytest.approx(0.0, abs=0.05)
    assert out.v > 0
    _, thesis = step(MixerState(), tick, THESIS, GOAL, ROBOT)
    assert thesis.controller == "spiral"
    _, default = step(MixerState(), tick, DEFAULT, GOAL, ROBOT)
    assert default.controller == "spiral"


def test_past_the_gap_a_return_on_the_way_to_the_goal_is_waited_on_then_left_to_ibvs() -> None:
    """At the second leg's end with no gap ahead: a return within gap_beyond_m on the straight
    way to the goal (the other robot backing off) is waited on for the patience, no longer;
    with the way clear the hold ends at once (IBVS drives on). What stood there when the hold
    began (a table's top the depth shows late) is backed out of, and the gap given up."""
    goal = (3.0, 0.0)
    end = replace(taken(GoalEstimate((0.0, 0.0, 0.0), START), 0.0, sight([]), START), leg=2)
    assert held(end, 1.0, np.zeros((0, 2)), START, goal, DEFAULT, ROBOT).way is None
    backing_off = [box((0.95, 0.0), (0.3, 0.5))]
    other, now = points_of(backing_off), sight(backing_off)
    waiting = held(end, 1.0, other, START, goal, DEFAULT, ROBOT, now)
    assert (waiting.phase, waiting.leg) == ("waiting", 3)
    patience = DEFAULT.gap_patience * DEFAULT.gap_wait_s
    assert held(waiting, 1.0 + patience - 0.01, other, START, goal, DEFAULT, ROBOT, now).standing
    assert held(waiting, 1.0 + patience, other, START, goal, DEFAULT, ROBOT, now).way is None
    stood = replace(end, seen=now)  # there when the hold began: furniture, backed out of
    waiting = held(stood, 1.0, other, START, goal, DEFAULT, ROBOT, now)
    out_of_it = held(waiting, 1.0 + patience, other, START, goal, DEFAULT, ROBOT, now)
    assert (out_of_it.phase, out_of_it.giving_up) == ("backing", True)


def test_a_way_on_the_edge_of_clear_counts_every_wait_towards_the_patience() -> None:
    """Blocked, clear for a tick, blocked again: the waits add up, so a way that comes and
    goes (the other robot's edge on the way's) does not hold the base for good."""
    clear = points_of(doorway(1.0))
    goal = (4.5, 0.0)
    robot_in_gap = points_of([*doorway(1.0), OTHER_ROBOT])
    now = sight([*doorway(1.0), OTHER_ROBOT])
    way = find_gap_way(clear, goal, START, DEFAULT, ROBOT)
    hold = taken(way, 0.0, sight(doorway(1.0)), START)
    patience = DEFAULT.gap_patience * DEFAULT.gap_wait_s
    hold = held(hold, 0.0, robot_in_gap, START, goal, DEFAULT, ROBOT, now)  # waits from 0
    hold = held(hold, 0.6 * patience, clear, START, goal, DEFAULT, ROBOT)  # on, for a tick
    assert hold.phase == "going"
    hold = held(hold, 0.6 * patience + 0.01, robot_in_gap, START, goal, DEFAULT, ROBOT, now)
    assert hold.phase == "waiting"
    hold = held(hold, 1.1 * patience, robot_in_gap, START, goal, DEFAULT, ROBOT, now)
    assert hold.phase == "backing"  # 0.6 + 0.5 of the patience waited


def test_a_leg_that_takes_longer_than_the_slowest_drive_is_given_up() -> None:
    """The guard can hold the base short of a waypoint (a face it drove too near): a leg
    driven for longer than gap_lookahead_m at gap_speed_mps is given up, backed out of first
    (seed 137's room_011: the spiral entered there, 0.07 m from a table's corner, wedged)."""
    clear = points_of(doorway(1.0))
    way = find_gap_way(clear, (4.5, 0.0), START, DEFAULT, ROBOT)
    bound = DEFAULT.gap_lookahead_m / DEFAULT.gap_speed_mps
    hold = GapHold(way, "going", 0.0)
    assert held(hold, bound, clear, START, (4.5, 0.0), DEFAULT, ROBOT).way is not None
    out_of_it = held(hold, bound + 0.01, clear, START, (4.5, 0.0), DEFAULT, ROBOT)
    assert (out_of_it.phase, out_of_it.giving_up) == ("backing", True)


def test_a_block_that_recedes_at_the_end_of_the_patience_is_waited_on() -> None:
    """Two robots facing each other at a gap: the first to yield steps back as it turns; the
    other, whose patience ends a moment later, sees its block recede and waits on (to
    gap_wait_s) instead of yielding too; one that comes no nearer nor goes is yielded to."""
    goal = (4.5, 0.0)
    shapes = doorway(1.0)
    hold = taken(
        find_gap_way(points_of(shapes), goal, START, DEFAULT, ROBOT), 0.0, sight(shapes), START
    )
    near = [*shapes, box((2.6, 0.0), (0.3, 0.3))]
    gone_back = [*shapes, box((2.7, 0.0), (0.3, 0.3))]
    waiting = held(hold, 0.0, points_of(near), START, goal, DEFAULT, ROBOT, sight(near))
    assert waiting.phase == "waiting"
    patience = DEFAULT.gap_patience * DEFAULT.gap_wait_s
    later = held(
        waiting, patience, points_of(gone_back), START, goal, DEFAULT, ROBOT, sight(gone_back)
    )
    assert later.phase == "waiting"
    assert (
        held(
            later,
            DEFAULT.gap_wait_s,
            points_of(gone_back),
            START,
            goal,
            DEFAULT,
            ROBOT,
            sight(gone_back),
        ).phase
        == "backing"
    )
    stands = held(waiting, patience, points_of(near), START, goal, DEFAULT, ROBOT, sight(near))
    assert stands.phase == "backing"


def test_the_patience_is_drawn_again_after_each_back_off() -> None:
    """Two robots that yielded together and came back together do not wait alike again."""
    hold = GapHold(GoalEstimate((1.0, 0.0, 0.0), START), "waiting", 0.0)
    first = patience_s(hold, DEFAULT)
    assert first == DEFAULT.gap_patience * DEFAULT.gap_wait_s
    again = patience_s(replace(hold, yields=1), DEFAULT)
    other = patience_s(replace(hold, yields=1), replace(DEFAULT, gap_patience=0.42))
    assert again != first and again != other
    assert patience_s(replace(hold, yields=1), DEFAULT) == again  # the same at every run


def test_past_the_gap_the_other_robot_beside_the_way_is_waited_on() -> None:
    """At the second leg's end: another robot 0.5 m beside the straight way on (it came there
    since the hold began) is waited on, where the spiral's entry would take this one round it;
    furniture there as the hold began is not."""
    goal = (3.0, 0.0)
    end = replace(taken(GoalEstimate((0.0, 0.0, 0.0), START), 0.0, sight([]), START), leg=2)
    beside = [box((0.8, -0.55), (0.3, 0.3))]
    other, now = points_of(beside), sight(beside)
    assert (
        held(end, 1.0, other, START, goal, replace(DEFAULT, gap_beside_m=0.0), ROBOT, now).way
        is None
    )
    waiting = held(end, 1.0, other, START, goal, DEFAULT, ROBOT, now)
    assert (waiting.phase, waiting.leg) == ("waiting", 3)
    furniture = replace(end, seen=now)
    assert held(furniture, 1.0, other, START, goal, DEFAULT, ROBOT, now).way is None


def test_where_a_way_was_given_up_no_way_goes_again() -> None:
    """Giving a way up records where the base stood; the search then finds no way whose legs
    pass near that place (the doorway's only gap, 0.5 m short of it), and the memory
    outlives the spiral."""
    clear = points_of(doorway(1.0))
    goal = (4.5, 0.0)
    way = find_gap_way(clear, goal, START, DEFAULT, ROBOT)
    assert way is not None
    hold = replace(taken(way, 0.0, sight(doorway(1.0)), START), since_s=0.0)
    bound = DEFAULT.gap_lookahead_m / DEFAULT.gap_speed_mps
    out_of_it = held(hold, bound + 0.01, clear, START, goal, DEFAULT, ROBOT)
    assert out_of_it.giving_up
    assert [g.pose for g in out_of_it.given_up_at] == [(0.0, 0.0, 0.0)]
    stuck = (GoalEstimate((1.5, 0.0, 0.0), START),)
    assert find_gap_way(clear, goal, START, DEFAULT, ROBOT, stuck) is None
    aside = (GoalEstimate((1.5, 1.5, 0.0), START),)  # beside the way, not on it
    assert find_gap_way(clear, goal, START, DEFAULT, ROBOT, aside) is not None
    past = (GoalEstimate((3.5, 0.2, 0.0), START),)  # past the second leg's end, 0.5 m on
    assert find_gap_way(clear, goal, START, DEFAULT, ROBOT, past) is None
    points = points_of(doorway(1.0, x_m=1.0))
    seen = features_from(0.0, 0.0, 0.0, 0.0)
    tick = inputs(0.0, center=(0.75, 0.6), n=1, features=seen, visible=True, points=points)
    tick = replace(tick, odometry=START)
    remembered = GapHold(given_up_at=(GoalEstimate((0.5, 0.0, 0.0), START),))
    new, out = step(MixerState(gap=remembered), tick, GAP, GOAL, ROBOT)
    assert out.controller == "spiral" and new.gap.given_up_at == remembered.given_up_at
    lost = replace(tick, features=None, tag_visible=False)  # no goal pose while the tag is lost
    new, _ = step(MixerState(gap=remembered), lost, GAP, GOAL, ROBOT)
    assert new.gap.given_up_at == remembered.given_up_at


def test_the_places_given_up_are_carried_at_every_tick_and_forgotten_far_off() -> None:
    """A place 2 m ahead: after 1 m forward it lies 1 m ahead; after a quarter turn on the
    spot, to the side; carried in steps, as the mixer does every tick, spiral or not (one
    reading's difference over a long drive is no arc of it). One beyond twice the lookahead
    is dropped."""
    a = 1.0 / ROBOT.wheel_radius_m
    places = (GoalEstimate((2.0, 0.0, 0.0), START),)
    ahead = remembered(places, Odometry(a / 2, a / 2), DEFAULT, ROBOT)
    ahead = remembered(ahead, Odometry(a, a), DEFAULT, ROBOT)
    assert ahead[0].pose[:2] == pytest.approx((1.0, 0.0))
    quarter = math.pi / 2 * ROBOT.wheel_separation_m / 2 / ROBOT.wheel_radius_m
    side = remembered(ahead, Odometry(a - quarter, a + quarter), DEFAULT, ROBOT)
    assert side[0].pose[:2] == pytest.approx((0.0, -1.0), abs=1e-9)
    far = (GoalEstimate((2.0 * DEFAULT.gap_lookahead_m + 0.1, 0.0, 0.0), START),)
    assert remembered(far, START, DEFAULT, ROBOT) == ()


def test_a_way_given_up_is_backed_out_of_along_the_trail_it_came_by() -> None:
    """0.5 m ahead, a quarter turn left on the spot, 0.8 m on, then the guard holds the base
    for as long as a leg: the back-out's point is where the base drove a metre of the way
    before, behind it and to its left, not straight back."""
    r, half = ROBOT.wheel_radius_m, ROBOT.wheel_separation_m / 2
    wheels = [0.0, 0.0]
    hold = GapHold(GoalEstimate((0.5, 5.0, math.pi / 2), START), "going", 0.0)  # ahead after
    clear = np.zeros((0, 2))
    goal = (0.5, 6.0)

    def drive(forward_m: float, turn_rad: float, t_s: float) -> GapHold:
        wheels[0] += (forward_m - turn_rad * half) / r
        wheels[1] += (forward_m + turn_rad * half) / r
        trail = trailed(hold.trail, Odometry(*wheels), DEFAULT, ROBOT)  # compose's, every tick
        return held(replace(hold, trail=trail), t_s, clear, Odometry(*wheels), goal, DEFAULT, ROBOT)

    for i in range(10):
        hold = drive(0.05, 0.0, 0.1 * i)
    hold = drive(0.0, math.pi / 2, 1.0)
    for i in range(16):
        hold = drive(0.05, 0.0, 1.1 + 0.1 * i)
    assert len(hold.trail) == math.ceil(DEFAULT.gap_retreat_m / DEFAULT.gap_trail_step_m) + 1
    bound = DEFAULT.gap_lookahead_m / DEFAULT.gap_speed_mps
    late = hold.since_s + bound + 0.01
    out_of_it = held(hold, late, clear, Odometry(*wheels), goal, DEFAULT, ROBOT)
    assert out_of_it.giving_up
    x, y, heading = out_of_it.way.pose
    assert math.hypot(x + 0.8, y - 0.2) < 0.15
    assert heading == pytest.approx(math.atan2(y, x))


def test_the_trail_is_kept_before_a_way_is_taken_and_goes_with_it() -> None:
    """The mixer keeps the base's trail every tick, with no way held and in the spiral: a way
    taken 0.2 m after the base last turned backs out a metre, not those 0.2 m (seed 263's
    room_019 backed out 0.23 m, the length of its hold, then lost the tag)."""
    step_rad = 0.11 / ROBOT.wheel_radius_m  # a little over gap_trail_step_m a tick
    state = MixerState()
    for i in range(15):
        tick = replace(inputs(0.1 * i), odometry=Odometry(i * step_rad, i * step_rad))
        state, _ = step(state, tick, GAP, GOAL, ROBOT)
        assert state.gap.way is None
    keep = math.ceil(DEFAULT.gap_retreat_m / DEFAULT.gap_trail_step_m) + 1
    assert len(state.gap.trail) == keep
    assert state.gap.trail[0].pose[0] == pytest.approx(-DEFAULT.gap_retreat_m, abs=0.15)
    spiral_state = replace(state, state=2)
    tick = replace(inputs(1.5), odometry=Odometry(15 * step_rad, 15 * step_rad))
    spiral_state, _ = step(spiral_state, tick, GAP, GOAL, ROBOT)
    assert spiral_state.gap.trail[-1].pose[0] == pytest.approx(0.0, abs=1e-9)
    assert len(spiral_state.gap.trail) == keep
    way = GoalEstimate((1.0, 0.0, 0.0), START)
    hold = taken(way, 1.5, None, START, trail=state.gap.trail)
    assert hold.trail == state.gap.trail
    off, _ = step(MixerState(), tick, DEFAULT, GOAL, ROBOT)
    assert off.gap.trail == ()
