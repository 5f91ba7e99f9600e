"""The gap behaviour (``take_the_gap``, docs/design.md#taking-a-gap): an IBVS state due to go
round an obstacle in the way to the goal drives through a gap instead, where the scan shows
one the footprint fits through on a way of two straight legs to the goal. Pure, no I/O.

The thesis' spiral circles the nearest obstacle at d* (0.75 m), so it never takes a gap
narrower than 2·d*, and the laser processing merges obstacles nearer than its
``merge_distance_m`` (1.7 m) into one: a doorway, or the gap between two pieces of furniture,
is a wall to it (in a closed doorway both robots went round and lost their tags). This is the
gap seeking of Minguez and Montano's Nearness Diagram navigation (2004), cut down to what the
mixer needs. Candidate waypoints are the middles of pairs of returns ``2·h`` to
``gap_max_width_m`` apart with no return nearer than ``h`` to the middle, where ``h`` is the
footprint's radius and ``gap_margin_m``. A waypoint is taken when both legs, base to waypoint
and waypoint towards the goal pose for ``gap_beyond_m``, are clear of every return by ``h``;
of those, the one of the shortest way. The base drives to it by the pose approach's posture
law (arriving headed along the second leg), the head on the tag's estimate, until it has come
level with it. The legs are checked at every tick; when a return comes onto them and the scan
shows no other way, the base stands and waits (another robot coming through) for
``gap_wait_s``, then gives the gap up, and the spiral's entry goes ahead. The guard stays the
last resort.

Frames: the robot's (x forward, y left), as the scan's points.
"""

from __future__ import annotations

import hashlib
import math
from dataclasses import replace

import numpy as np

from common.odometry import Odometry, base_motion
from common.robot import Robot
from services.mixer.approach import GoalEstimate, at_goal, carry_pose, posture_command
from services.mixer.guard import scan_points
from services.mixer.model import GapHold, LaserSight, MixerParams


def patience_of(name: str) -> float:
    """A robot's ``gap_patience`` drawn from its name, in [0, 1): the same at every run
    (lockstep runs repeat), different for two robots, so that two that meet in a gap do not
    yield at the same tick and meet again (``reactive-nav robots`` sets it for each)."""
    digest = hashlib.sha256(name.encode()).digest()
    return int.from_bytes(digest[:8], "big") / 2**64


def patience_s(hold: GapHold, params: MixerParams) -> float:
    """How long the base waits on a blocked way before it yields: ``gap_patience`` of
    ``gap_wait_s``, and after each back-off a fraction drawn again from it and their count:
    two robots whose patience came out close and who yielded together then differ."""
    if hold.yields == 0:
        return params.gap_patience * params.gap_wait_s
    return patience_of(f"{params.gap_patience!r}/{hold.yields}") * params.gap_wait_s


def nearest_m(points: np.ndarray) -> float:
    """The distance from the base to the nearest of ``points`` (inf for none)."""
    return float(np.min(np.hypot(points[:, 0], points[:, 1]))) if len(points) else math.inf


def half_width_m(params: MixerParams, robot: Robot) -> float:
    """The clearance a leg keeps from every return: the footprint's radius and the margin."""
    return robot.footprint_radius_m + params.gap_margin_m


def thinned(points: np.ndarray, cell_m: float) -> np.ndarray:
    """One return per ``cell_m`` square (the first in scan order): the pair search is
    quadratic, and neighbouring beams add nothing to a gap's width."""
    if len(points) == 0:
        return points
    cells = np.floor(points / cell_m).astype(np.int64)
    keys = cells[:, 0] * (1 << 32) + cells[:, 1]  # one integer per cell: a 1-D unique is quick
    _, first = np.unique(keys, return_index=True)
    return points[np.sort(first)]


def gap_middles(
    points: np.ndarray, half_width: float, max_width_m: float, lookahead_m: float
) -> np.ndarray:
    """(K, 2): the middles of pairs of returns within ``lookahead_m`` of the base, between
    ``2·half_width`` and ``max_width_m`` apart, with no return nearer than ``half_width`` to
    the middle (the gap between them is free, not the inside of one obstacle's corner)."""
    near = points[np.hypot(points[:, 0], points[:, 1]) < lookahead_m]
    if len(near) < 2:
        return np.zeros((0, 2))
    span = near[:, None, :] - near[None, :, :]
    width2 = span[..., 0] ** 2 + span[..., 1] ** 2
    i, j = np.nonzero(np.triu((width2 >= (2.0 * half_width) ** 2) & (width2 <= max_width_m**2), 1))
    middles = 0.5 * (near[i] + near[j])
    if len(middles) == 0:
        return middles
    middles = thinned(middles, 0.5 * half_width)
    off = middles[:, None, :] - points[None, :, :]
    nearest2 = np.min(off[..., 0] ** 2 + off[..., 1] ** 2, axis=1)
    return middles[nearest2 >= half_width**2]


def on_legs(
    points: np.ndarray,
    waypoints: np.ndarray,
    goal: tuple[float, float],
    half_width: float,
    beyond_m: float,
) -> np.ndarray:
    """(K, N) bool: for each waypoint, which returns lie within ``half_width`` of the leg from
    the base to it, or of the leg from it towards ``goal`` for ``beyond_m`` (each between its
    ends)."""

    def on(start: np.ndarray, direction: np.ndarray, length: np.ndarray) -> np.ndarray:
        rel = points[None, :, :] - start[:, None, :]
        along = rel[..., 0] * direction[:, None, 0] + rel[..., 1] * direction[:, None, 1]
        beside = rel[..., 1] * direction[:, None, 0] - rel[..., 0] * direction[:, None, 1]
        return (along > 0) & (along < length[:, None]) & (np.abs(beside) < half_width)

    if len(waypoints) == 0 or len(points) == 0:
        return np.zeros((len(waypoints), len(points)), bool)
    to_way = np.hypot(waypoints[:, 0], waypoints[:, 1])
    onward = np.asarray(goal, float)[None, :] - waypoints
    to_goal = np.hypot(onward[:, 0], onward[:, 1])
    first = on(np.zeros_like(waypoints), waypoints / np.maximum(to_way, 1e-9)[:, None], to_way)
    second = on(
        waypoints, onward / np.maximum(to_goal, 1e-9)[:, None], np.minimum(to_goal, beyond_m)
    )
    return first | second


def legs_clear(
    points: np.ndarray,
    waypoints: np.ndarray,
    goal: tuple[float, float],
    half_width: float,
    beyond_m: float,
) -> np.ndarray:
    """(K,) bool: for each waypoint, whether no return lies on its legs (:func:`on_legs`)."""
    return ~np.any(on_legs(points, waypoints, goal, half_width, beyond_m), axis=1)


def segment_distance(points: np.ndarray, start: np.ndarray, end: np.ndarray) -> np.ndarray:
    """(K, N): the distance from each of ``points`` (N, 2) to each segment ``start`` →
    ``end`` (K, 2 each), its ends included."""
    span = end - start
    rel = points[None, :, :] - start[:, None, :]
    length2 = np.maximum(span[:, 0] ** 2 + span[:, 1] ** 2, 1e-12)[:, None]
    along = np.clip(
        (rel[..., 0] * span[:, None, 0] + rel[..., 1] * span[:, None, 1]) / length2, 0.0, 1.0
    )
    off_x = rel[..., 0] - along * span[:, None, 0]
    off_y = rel[..., 1] - along * span[:, None, 1]
    return np.hypot(off_x, off_y)


def legs_distance(
    places: np.ndarray, waypoints: np.ndarray, goal: tuple[float, float], beyond_m: float
) -> np.ndarray:
    """(K,): for each waypoint, the distance from the nearest of ``places`` to its legs (base
    to it, then towards ``goal`` for ``beyond_m``), their ends included."""
    onward = np.asarray(goal, float)[None, :] - waypoints
    to_goal = np.maximum(np.hypot(onward[:, 0], onward[:, 1]), 1e-9)[:, None]
    beyond = waypoints + onward / to_goal * np.minimum(to_goal, beyond_m)
    first = segment_distance(places, np.zeros_like(waypoints), waypoints)
    second = segment_distance(places, waypoints, beyond)
    return np.min(np.minimum(first, second), axis=1)


def find_gap_way(
    points: np.ndarray,
    goal: tuple[float, float],
    odometry: Odometry,
    params: MixerParams,
    robot: Robot,
    avoid: tuple[GoalEstimate, ...] = (),
) -> GoalEstimate | None:
    """The waypoint of the shortest way of two clear legs through a gap's middle at least
    ``gap_ahead_m`` ahead of the base and nearer than the goal (its pose headed along the
    second leg, at these wheel angles), none whose legs pass within ``gap_tabu_m`` of a
    place in ``avoid`` (where ways were given up), or None."""
    h = half_width_m(params, robot)
    points = thinned(points, params.gap_cell_m)
    middles = gap_middles(points, h, params.gap_max_width_m, params.gap_lookahead_m)
    gx, gy = goal
    if len(middles):
        ahead = (middles[:, 0] >= params.gap_ahead_m) & (
            np.hypot(middles[:, 0], middles[:, 1]) < math.hypot(gx, gy)
        )
        middles = middles[ahead]
    if avoid and len(middles):
        places = np.array([carried(a, odometry, robot).pose[:2] for a in avoid])
        middles = middles[
            legs_distance(places, middles, goal, params.gap_beyond_m) >= params.gap_tabu_m
        ]
    middles = middles[legs_clear(points, middles, goal, h, params.gap_beyond_m)]
    if len(middles) == 0:
        return None
    length = np.hypot(middles[:, 0], middles[:, 1]) + np.hypot(
        gx - middles[:, 0], gy - middles[:, 1]
    )
    x, y = (float(c) for c in middles[int(np.argmin(length))])
    return GoalEstimate((x, y, math.atan2(gy - y, gx - x)), odometry)


def carried(way: GoalEstimate, odometry: Odometry, robot: Robot) -> GoalEstimate:
    """The held waypoint in the robot frame after the base's motion since."""
    return GoalEstimate(carry_pose(way.pose, *base_motion(way.odometry, odometry, robot)), odometry)


def on_way(
    way: GoalEstimate,
    points: np.ndarray,
    goal: tuple[float, float],
    params: MixerParams,
    robot: Robot,
    leg: int = 1,
    widen_m: float = 0.0,
) -> np.ndarray:
    """The returns on the held way, by the footprint and the guard's margin (and ``widen_m``):
    less than a way is found with, since a goal pose placed from a tag 5 m off wanders by
    decimetres from one detection to the next, and would end a way found on its edge at every
    other tick. On leg 1 both legs, on the others what is left of the way."""
    x, y, _ = way.pose
    h = robot.footprint_radius_m + min(params.guard_margin_m, params.gap_margin_m) + widen_m
    beyond = params.gap_beyond_m if leg == 1 else 0.0
    return points[on_legs(points, np.array([[x, y]]), goal, h, beyond)[0]]


def beams_of(
    points: np.ndarray, scan: LaserSight, laser_x_m: float
) -> tuple[np.ndarray, np.ndarray]:
    """Each point's beam in ``scan`` (-1 outside its field) and its range from the laser,
    ``laser_x_m`` ahead of the base centre."""
    dx, dy = points[:, 0] - laser_x_m, points[:, 1]
    beam = np.rint((np.arctan2(dy, dx) - scan.angle_min) / scan.angle_increment).astype(int)
    beam[(beam < 0) | (beam >= len(scan.ranges))] = -1
    return beam, np.hypot(dx, dy)


def seen_past(
    points: np.ndarray, scan: LaserSight, laser_x_m: float, margin_m: float, spread: int
) -> np.ndarray:
    """(N,) bool: which points lay where ``scan`` saw free: within its field and range, and
    every beam within ``spread`` of their bearing ended more than ``margin_m`` beyond them (or
    had no return)."""
    beam, rng = beams_of(points, scan, laser_x_m)
    # no return: free to its range; nearer than range_min (-inf) or NaN: no sight past
    ranges = np.nan_to_num(scan.ranges, nan=0.0, posinf=scan.range_max, neginf=0.0)
    past = (beam >= 0) & (rng + margin_m < scan.range_max)
    for off in range(-spread, spread + 1):
        at = np.clip(beam + off, 0, len(ranges) - 1)
        past &= ranges[at] > rng + margin_m
    return past


def moved_in(
    blocking: np.ndarray,
    hold: GapHold,
    laser: LaserSight | None,
    params: MixerParams,
    robot: Robot,
) -> bool:
    """Whether something moved onto the way: a return of the laser now within the footprint's
    radius of one of ``blocking`` lies where the laser saw free when the hold began
    (``hold.seen``, from ``hold.seen_from``): another robot (whose upper body only the depth
    may see, over its base). Not what stood there unseen (hidden behind another, outside the
    field, a table's top over its legs), nor what the laser returns nothing of (what only the
    depth sees, or remembers of a robot gone on), nor anything without both scans."""
    if laser is None or hold.seen is None or hold.seen_from is None or len(blocking) == 0:
        return False
    # the raw scan marks a return nearer than its range_min -inf: every finite one counts
    now = scan_points(
        laser.ranges, laser.angle_min, laser.angle_increment, 0.0, laser.range_max, robot.laser_x_m
    )
    if len(now) == 0:
        return False
    off = now[:, None, :] - blocking[None, :, :]
    now = now[np.min(off[..., 0] ** 2 + off[..., 1] ** 2, axis=1) < robot.footprint_radius_m**2]
    x, y, heading = hold.seen_from.pose  # the base then, in the robot frame now
    rel = now - np.array([x, y])
    c, s = math.cos(heading), math.sin(heading)
    then = np.column_stack([c * rel[:, 0] + s * rel[:, 1], c * rel[:, 1] - s * rel[:, 0]])
    spread = round(math.radians(params.gap_seen_spread_deg) / hold.seen.angle_increment)
    return bool(np.any(seen_past(then, hold.seen, robot.laser_x_m, params.gap_moved_m, spread)))


def in_the_way(
    hold: GapHold,
    way: GoalEstimate,
    points: np.ndarray,
    goal: tuple[float, float],
    laser: LaserSight | None,
    params: MixerParams,
    robot: Robot,
    leg: int,
) -> np.ndarray:
    """The returns that block ``way`` (:func:`on_way`); past the gap (leg 3) also what moved
    there (:func:`moved_in`) within ``gap_beside_m`` more of it: the other robot beside the
    gap's far side, which the spiral's entry would take this one round, its tag lost."""
    blocking = on_way(way, points, goal, params, robot, leg)
    if leg < 3 or len(blocking) or params.gap_beside_m <= 0.0:
        return blocking
    beside = on_way(way, points, goal, params, robot, leg, params.gap_beside_m)
    return beside if moved_in(beside, hold, laser, params, robot) else blocking


def taken(
    way: GoalEstimate | None,
    t_s: float,
    laser: LaserSight | None,
    odometry: Odometry,
    given_up_at: tuple[GoalEstimate, ...] = (),
    trail: tuple[GoalEstimate, ...] = (),
) -> GapHold:
    """A hold begun at this tick on ``way`` (None: no hold), with the laser's scan of this
    tick, by which it judges what comes onto its ways after (:func:`moved_in`), the gaps
    given up before and the base's trail so far."""
    if way is None:
        return GapHold(given_up_at=given_up_at, trail=trail)
    return GapHold(
        way,
        "going",
        t_s,
        seen=laser,
        seen_from=GoalEstimate((0.0, 0.0, 0.0), odometry),
        given_up_at=given_up_at,
        trail=trail,
    )


def backing_off(
    hold: GapHold, t_s: float, odometry: Odometry, params: MixerParams, giving_up: bool = False
) -> GapHold:
    """The base yields: ``gap_retreat_m`` back the way it came, facing away first; or, when
    ``giving_up`` the gap for what stood on its way, backs out of where the way ended to
    where it drove ``gap_retreat_m`` before (its trail: the way it came, curved as it was; a
    straight line to where the hold began cut a sphere's bulge in seed 263's room_022)."""
    back = GoalEstimate((-params.gap_retreat_m, 0.0, math.pi), odometry)
    if giving_up and hold.trail:
        x, y, _ = hold.trail[0].pose
        if math.hypot(x, y) >= params.pose_handoff_m:
            back = GoalEstimate((x, y, math.atan2(y, x)), odometry)
    return replace(
        hold,
        way=back,
        phase="backing",
        since_s=t_s,
        leg=1,
        waited_s=0.0,
        giving_up=giving_up,
        yields=hold.yields + 1,
        nearest_m=None,
    )


def held(
    hold: GapHold,
    t_s: float,
    points: np.ndarray,
    odometry: Odometry,
    goal: tuple[float, float],
    params: MixerParams,
    robot: Robot,
    laser: LaserSight | None = None,
) -> GapHold:
    """The way held at this tick (:func:`phase_of`), with the places where ways were given up
    so far (``hold.given_up_at``, carried to this tick by the caller: :func:`remembered`) and
    this one if it is given up now: no way is taken through one again (``gap_tabu_m``; seed
    137's room_011 came back round the tables to the same pocket); and the base's trail
    (``hold.trail``, brought to this tick by the caller: :func:`trailed`)."""
    new = phase_of(hold, t_s, points, odometry, goal, params, robot, laser)
    memory = hold.given_up_at
    if new.giving_up and not hold.giving_up:
        memory = (*memory, GoalEstimate((0.0, 0.0, 0.0), odometry))
    return replace(new, given_up_at=memory, trail=hold.trail)


def trailed(
    trail: tuple[GoalEstimate, ...], odometry: Odometry, params: MixerParams, robot: Robot
) -> tuple[GoalEstimate, ...]:
    """Where the base has driven, carried to this tick: a point every ``gap_trail_step_m``,
    the last ``gap_retreat_m`` of the way, the oldest first. Kept every tick, in the spiral
    too, not only on a hold: a way given up 0.2 m after it was taken backed out only those
    0.2 m (seed 263's room_019, then lost the tag)."""
    here = GoalEstimate((0.0, 0.0, 0.0), odometry)
    trail = tuple(carried(p, odometry, robot) for p in trail)
    if not trail or math.hypot(*trail[-1].pose[:2]) >= params.gap_trail_step_m:
        trail = (*trail, here)
    keep = math.ceil(params.gap_retreat_m / params.gap_trail_step_m) + 1
    return trail[-keep:]


def remembered(
    places: tuple[GoalEstimate, ...], odometry: Odometry, params: MixerParams, robot: Robot
) -> tuple[GoalEstimate, ...]:
    """The places where ways were given up, carried along the base's motion since the last
    tick (every tick: the odometry's motion between two readings is an arc, so a place carried
    once over a long drive would land anywhere), those within twice ``gap_lookahead_m``."""
    near = 2.0 * params.gap_lookahead_m
    moved = (carried(p, odometry, robot) for p in places)
    return tuple(p for p in moved if math.hypot(p.pose[0], p.pose[1]) < near)


def phase_of(
    hold: GapHold,
    t_s: float,
    points: np.ndarray,
    odometry: Odometry,
    goal: tuple[float, float],
    params: MixerParams,
    robot: Robot,
    laser: LaserSight | None = None,
) -> GapHold:
    """The way held at this tick, its waypoint carried along the base's motion. Phases:

    - ``going``: to the waypoint; once the base has come level with it (or within
      ``pose_handoff_m``), on to the next leg (:func:`next_leg`). When a return comes onto
      the way, another way if the scan shows one, else ``waiting``. A leg that lasts longer
      than ``gap_lookahead_m`` at ``gap_speed_mps`` is given up (the guard holds the base:
      ``given_up``, below);
    - ``waiting``: standing (another robot coming through the gap), going on as soon as the
      way is clear. After ``gap_patience`` of ``gap_wait_s``, for what did not move there
      (:func:`moved_in`: furniture unseen, a table's top) before or past the gap, the gap is
      given up (``given_up``, below), and the spiral's entry, if due, goes ahead; for what
      moved there, past the gap (leg 3) the way ends, and before it the base yields (in the
      gap, on leg 2, always: the spiral has no room there):
    - ``backing``: it turns away and drives ``gap_retreat_m`` back the way it came, out of
      the other's way, then ``turning``: it turns in place to face the gap again (each of
      the two given up after as long as a leg, the guard holding the base);
    - ``yielded``: standing, it takes the first way the scan shows; after ``gap_wait_s`` it
      gives the gap up (the spiral's entry, if due, goes ahead);
    - ``given_up``: no way held, and none sought until the spiral has been entered: a way
      given up for what did not move there is first backed out of
      (``backing``, ``turning``), since where it ended, short of a face the depth or the
      laser showed late, the spiral had no room (seed 137's room_011: wedged at a table's
      corner, 0.07 m off, for 130 s).

    What moved is judged by the laser's scan of the tick the hold began, kept through its
    ways, back-offs and yields: by a later one, the other robot, standing or a few
    centimetres on, would have stood there.

    Two robots that meet in a gap stand on each other's way: the one of less patience backs
    off and the other's way clears (:func:`patience_of`); if both back off at once, the first
    to have turned round finds its way clear, and the other, yielded, waits for it."""
    if hold.way is None:
        return hold if hold.phase == "given_up" else GapHold()
    way = carried(hold.way, odometry, robot)
    seen_from = None if hold.seen_from is None else carried(hold.seen_from, odometry, robot)
    hold = replace(hold, way=way, seen_from=seen_from)
    since = t_s if hold.since_s is None else hold.since_s
    if hold.phase in ("backing", "turning"):
        there = at_goal(way.pose, params.pose_handoff_m, math.radians(params.pose_handoff_deg))
        if not there and t_s - since <= params.gap_lookahead_m / params.gap_speed_mps:
            return replace(hold, since_s=since)
        if hold.phase == "backing" and there:
            turned = GoalEstimate((0.0, 0.0, math.pi), odometry)
            return replace(hold, way=turned, phase="turning", since_s=t_s)
        if hold.giving_up:
            return GapHold(phase="given_up")
        return replace(
            hold, way=GoalEstimate((0.0, 0.0, 0.0), odometry), phase="yielded", since_s=t_s
        )
    if hold.phase == "yielded":
        other = find_gap_way(points, goal, odometry, params, robot, hold.given_up_at)
        if other is not None:
            return replace(hold, way=other, phase="going", since_s=t_s)
        return replace(hold, since_s=since) if t_s - since < params.gap_wait_s else GapHold()
    if way.pose[0] <= 0.0 or math.hypot(way.pose[0], way.pose[1]) < params.pose_handoff_m:
        return next_leg(hold, t_s, points, odometry, goal, params, robot, laser)
    if hold.phase == "going" and t_s - since > params.gap_lookahead_m / params.gap_speed_mps:
        # longer than the slowest leg takes: the guard holds the base short of a face
        return backing_off(hold, t_s, odometry, params, giving_up=True)
    waited = hold.waited_s + (t_s - since if hold.phase == "waiting" else 0.0)
    blocking = in_the_way(hold, way, points, goal, laser, params, robot, hold.leg)
    if len(blocking) == 0:
        if hold.phase == "going":
            return replace(hold, since_s=since)
        return replace(hold, phase="going", since_s=t_s, waited_s=waited, nearest_m=None)
    now_m = nearest_m(blocking)
    if hold.phase == "going":
        other = find_gap_way(points, goal, odometry, params, robot, hold.given_up_at)
        if other is not None:
            return replace(hold, way=other, since_s=t_s, leg=1, waited_s=0.0)
        return replace(hold, phase="waiting", since_s=t_s, nearest_m=now_m)
    came_m = now_m if hold.nearest_m is None else min(hold.nearest_m, now_m)
    if waited < patience_s(hold, params):
        return replace(hold, since_s=since, nearest_m=came_m)
    if now_m > came_m + params.gap_recede_m and waited < params.gap_wait_s:
        return replace(hold, since_s=since, nearest_m=came_m)  # it yields: wait on
    moved = hold.leg != 2 and moved_in(blocking, hold, laser, params, robot)
    if hold.leg == 2 or (hold.leg == 1 and moved):
        return backing_off(hold, t_s, odometry, params)
    if not moved:  # what did not move there: out of where the way ended, then the spiral
        return backing_off(hold, t_s, odometry, params, giving_up=True)
    return GapHold()  # past the gap, the other robot: IBVS, or the spiral's entry


def next_leg(
    hold: GapHold,
    t_s: float,
    points: np.ndarray,
    odometry: Odometry,
    goal: tuple[float, float],
    params: MixerParams,
    robot: Robot,
    laser: LaserSight | None = None,
) -> GapHold:
    """At the end of the hold's leg: from the gap's middle on along the second leg, ``gap_beyond_m``
    (clear when the way was found: the far side of the gap, where the tag may still be hidden
    by what stood in it), waiting at once if a return has come onto it since. Past the gap, a
    step of ``gap_beyond_m`` straight towards the goal: clear, the way ends and IBVS drives on;
    else it is waited on (the other robot, backing off: the spiral would take this one round
    the wall), for the patience at most. No other gap is sought from there: one found beside
    the other robot led along a cabinet's face into the guard's stop."""
    x, y, heading = hold.way.pose
    if hold.leg > 1:
        x, y, heading = 0.0, 0.0, math.atan2(goal[1], goal[0])
    end = (x + params.gap_beyond_m * math.cos(heading), y + params.gap_beyond_m * math.sin(heading))
    step = GoalEstimate((*end, heading), odometry)
    leg = hold.leg + 1 if hold.leg < 3 else 3
    blocking = in_the_way(hold, step, points, goal, laser, params, robot, leg)
    clear = len(blocking) == 0
    if hold.leg == 1:
        return replace(hold, way=step, phase="going" if clear else "waiting", since_s=t_s, leg=2)
    if clear:
        return GapHold()
    return replace(
        hold, way=step, phase="waiting", since_s=t_s, leg=3, nearest_m=nearest_m(blocking)
    )


def gap_command(hold: GapHold, params: MixerParams) -> tuple[float, float]:
    """(v, ω) to the waypoint by the posture law, forward only (:func:`posture_command`),
    turning in place to its heading on its position; on a way and backing, no slower than
    ``gap_speed_mps`` (with cos α); backing, turning on the spot until the retreat's point
    lies within ``gap_back_turn_deg`` ahead; standing while ``waiting`` or ``yielded``."""
    if hold.way is None or hold.standing:
        return 0.0, 0.0
    v, omega = posture_command(hold.way.pose, params.posture_gains, params.pose_handoff_m)
    alpha = math.atan2(hold.way.pose[1], hold.way.pose[0])
    if hold.phase in ("going", "backing"):  # the law's k_ρ·ρ would creep the last decimetres
        v = max(v, params.gap_speed_mps * math.cos(alpha))
    if hold.phase == "backing" and abs(alpha) > math.radians(params.gap_back_turn_deg):
        v = 0.0  # round on the spot first: an arc would swing the body into the gap's side
        stepped_m = params.gap_retreat_m - math.hypot(hold.way.pose[0], hold.way.pose[1])
        if math.cos(alpha) < 0 and stepped_m < params.gap_step_back_m:
            v = -params.gap_speed_mps  # straight back first, so the other robot sees it yield
    return v, omega
