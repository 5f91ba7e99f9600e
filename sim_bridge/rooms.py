"""Random solvable rooms (``reactive-nav rooms``): scenario files (docs/scenarios.md) for the suite.

Each room: the robot at the origin facing +x, its head straight; the tag 5-8 m away inside the
start camera's view, at camera height, facing the start give or take a little; 1-4 obstacles of
life-size random sizes and yaws. The first, the blocker, stands on the straight line from the
start to the goal base pose (its footprint crosses it), its type cycling with the room's index
through every obstacle type, so any 8 consecutive rooms hold every type; the others, of random
types, stand beside the line. Every obstacle is at most ``max_height_m`` tall and the whole tag
(with a white margin) is in sight from the start's and the goal's camera over all of them (the
height alone does not ensure it: the rays to the tag's lower edge descend, so a 0.95 m obstacle
near the tag hides that edge from afar); none comes within the footprint radius plus
``clear_margin_m`` of the start or the goal base pose, none touches another, and a corridor
``corridor_width_m`` wide leads from start to goal. A candidate obstacle that breaks a
constraint is drawn again, then the whole room (``rooms.toml`` bounds both).

Solvability is checked on a grid of ``cell_m`` cells over the room, the bounding box of the
start, the goal and the tag grown by ``room_margin_m``, whose border counts as a wall. A cell is
occupied when any point of its square lies within the inflation radius of the floor footprint
of a primitive the world builds (every primitive below the robot's top: a table's top included,
though the laser sees only its legs), so a 4-connected path of free cells is a true corridor.
``shortest_path_m``: an 8-connected A* path (diagonal √2 cells, no corner cutting) for the
robot's footprint radius plus ``path_margin_m``, shortened by string pulling (line of sight on
the grid) so that it does not carry the 8-connected grid's up to 8 % excess over straight runs.

Determinism: room k's generator is seeded with (seed, k), so it depends on neither the count
nor the other rooms; floats are rounded to :data:`DECIMALS` before the room is checked, so the
file holds exactly what was checked and the same seed writes the same bytes.
"""

from __future__ import annotations

import argparse
import heapq
import itertools
import json
import logging
import math
import re
import time
import typing
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from common import params
from common.goal import Target
from common.params import (
    Degrees,
    NonNegative,
    NonNegativeInt,
    Positive,
    PositiveInt,
    parse_override,
)
from common.robot import Robot, load_robot
from common.scenario_file import ScenarioError
from sim_bridge.scenario import OBSTACLE_TYPES, Obstacle, Scenario, Wall, parse_scenario
from sim_bridge.world import obstacle_parts

log = logging.getLogger(__name__)

PARAMS_FILE = Path(__file__).with_name("rooms.toml")
# The harder rooms: each file's values replace rooms.toml's ("normal" is rooms.toml alone).
DIFFICULTY_FILES = {"hard": Path(__file__).with_name("rooms_hard.toml")}
DIFFICULTIES = ("normal", *DIFFICULTY_FILES)
INDEX_FILE = "rooms.json"
ROOM_NAME = "room_{:03d}"
ROOM_FILE_PATTERN = re.compile(r"room_\d{3,}\.toml")
DECIMALS = 3  # of every float written
TAG_FACE_SAMPLES = (5, 3)  # rays to the tag's face: points across, rows up
LINE_OF_SIGHT_STEP = 0.25  # of a cell: the spacing of the samples along a line of sight
DIAGONAL = math.sqrt(2.0)


@dataclass(frozen=True)
class RoomParams:
    """See ``rooms.toml``: ranges [low, high] (m, deg), margins (m), the grid (m), the tries."""

    timeout_s: Positive
    tag_distance_m: list[Positive]
    tag_bearing_deg: Degrees
    tag_yaw_jitter_deg: Degrees
    tag_size_m: Positive
    tag_standoff_m: Positive
    tag_id: NonNegativeInt
    tag_view_margin_m: NonNegative
    obstacle_count: list[PositiveInt]
    max_height_m: Positive
    blocker_start_m: NonNegative
    blocker_goal_m: NonNegative
    blocker_offset_m: NonNegative
    scatter_lateral_m: NonNegative
    goal_walls: list[NonNegativeInt]
    goal_wall_distance_m: list[Positive]
    box_side_m: list[Positive]
    box_height_m: list[Positive]
    cylinder_radius_m: list[Positive]
    cylinder_height_m: list[Positive]
    sphere_radius_m: list[Positive]
    wall_length_m: list[Positive]
    wall_thickness_m: list[Positive]
    wall_height_m: list[Positive]
    table_length_m: list[Positive]
    table_width_m: list[Positive]
    table_height_m: list[Positive]
    chair_side_m: list[Positive]
    chair_height_m: list[Positive]
    armchair_depth_m: list[Positive]
    armchair_width_m: list[Positive]
    armchair_height_m: list[Positive]
    l_sofa_length_m: list[Positive]
    l_sofa_width_m: list[Positive]
    l_sofa_height_m: list[Positive]
    clear_margin_m: NonNegative
    corridor_width_m: Positive
    path_margin_m: NonNegative
    cell_m: Positive
    room_margin_m: Positive
    obstacle_tries: PositiveInt
    room_tries: PositiveInt

    def check(self) -> None:
        hints = typing.get_type_hints(RoomParams)
        ranges = [name for name, hint in hints.items() if hint == list[float]]
        for name in ranges:
            low_high = getattr(self, name)
            if len(low_high) != 2 or not 0 < low_high[0] <= low_high[1]:
                raise params.ParamError(
                    f"parameter {name!r}: expected [low, high] with 0 < low <= high"
                )
        low, high = self.obstacle_count
        if len(self.obstacle_count) != 2 or not 1 <= low <= high:
            raise params.ParamError("parameter 'obstacle_count': expected [low, high], 1 <= low")
        low, high = self.goal_walls
        if len(self.goal_walls) != 2 or not low <= high:
            raise params.ParamError("parameter 'goal_walls': expected [low, high], low <= high")
        tops = {name: getattr(self, name)[1] for name in ranges if name.endswith("_height_m")}
        tops["sphere_radius_m"] = 2 * self.sphere_radius_m[1]
        for name, top in tops.items():
            if top > self.max_height_m:
                raise params.ParamError(
                    f"parameter {name!r}: an obstacle up to {top} m tall, above max_height_m"
                )


def load_room_params(
    overrides: Iterable[str] | Mapping[str, Any] = (), difficulty: str = "normal"
) -> RoomParams:
    """``rooms.toml``, then the difficulty's file (:data:`DIFFICULTY_FILES`) over it, then
    ``overrides``."""
    given = overrides.items() if isinstance(overrides, Mapping) else map(parse_override, overrides)
    harder = params.read_toml(DIFFICULTY_FILES[difficulty]) if difficulty != "normal" else {}
    room_params = params.load(RoomParams, PARAMS_FILE, {**harder, **dict(given)})
    room_params.check()
    return room_params


class RoomError(RuntimeError):
    """No room met every constraint within the tries ``rooms.toml`` allows."""


# Geometry: the floor footprints of what the world builds, in the world frame.


@dataclass(frozen=True)
class Footprint:
    """One primitive's shadow on the floor (m, rad): a box of half sides ``half`` turned by
    ``yaw`` about ``centre``, or a circle of radius ``half[0]``; it spans ``bottom``..``top``."""

    shape: str  # "box" | "circle"
    centre: tuple[float, float]
    yaw: float
    half: tuple[float, float]
    bottom: float
    top: float

    @property
    def reach(self) -> float:
        """The farthest any of its points lies from its centre (m)."""
        return math.hypot(*self.half) if self.shape == "box" else self.half[0]


def footprints(obstacle: Obstacle) -> list[Footprint]:
    """The floor footprints of an obstacle's primitives (``world.obstacle_parts``)."""
    (px, py), yaw, parts = obstacle_parts(obstacle)
    c, s = math.cos(yaw), math.sin(yaw)
    out = []
    for part in parts:
        lx, ly, lz = part.centre
        centre = (px + c * lx - s * ly, py + s * lx + c * ly)
        if part.shape == "box":
            hx, hy, hz = part.size
            out.append(Footprint("box", centre, yaw, (hx, hy), lz - hz, lz + hz))
        else:
            r = part.size[0]
            hz = part.size[1] if part.shape == "cylinder" else r
            out.append(Footprint("circle", centre, yaw, (r, r), lz - hz, lz + hz))
    return out


def obstacle_top_m(obstacle: Obstacle) -> float:
    return max(fp.top for fp in footprints(obstacle))


def _local(fp: Footprint, x: Any, y: Any) -> tuple[Any, Any]:
    """Points (m, world) in the footprint's frame."""
    dx, dy = x - fp.centre[0], y - fp.centre[1]
    c, s = math.cos(fp.yaw), math.sin(fp.yaw)
    return c * dx + s * dy, -s * dx + c * dy


def footprint_distance(fp: Footprint, x: Any, y: Any) -> Any:
    """Distance (m) from points x, y (numbers or arrays, world) to the footprint; 0 inside."""
    u, v = _local(fp, x, y)
    if fp.shape == "circle":
        return np.maximum(np.hypot(u, v) - fp.half[0], 0.0)
    return np.hypot(
        np.maximum(np.abs(u) - fp.half[0], 0.0), np.maximum(np.abs(v) - fp.half[1], 0.0)
    )


def segment_interval(
    fp: Footprint, a: Sequence[float], b: Sequence[float]
) -> tuple[float, float] | None:
    """The part [t0, t1] of the segment a + t (b - a), 0 <= t <= 1, inside the footprint."""
    ax, ay = _local(fp, a[0], a[1])
    bx, by = _local(fp, b[0], b[1])
    dx, dy = bx - ax, by - ay
    if fp.shape == "circle":
        r = fp.half[0]
        dd, ad, aa = dx * dx + dy * dy, ax * dx + ay * dy, ax * ax + ay * ay - r * r
        if dd == 0.0:
            return (0.0, 1.0) if aa <= 0 else None
        disc = ad * ad - dd * aa
        if disc < 0:
            return None
        root = math.sqrt(disc)
        t0, t1 = max((-ad - root) / dd, 0.0), min((-ad + root) / dd, 1.0)
        return (t0, t1) if t0 <= t1 else None
    t0, t1 = 0.0, 1.0
    for p, d, h in ((ax, dx, fp.half[0]), (ay, dy, fp.half[1])):
        if d == 0.0:
            if abs(p) > h:
                return None
            continue
        lo, hi = sorted(((-h - p) / d, (h - p) / d))
        t0, t1 = max(t0, lo), min(t1, hi)
        if t0 > t1:
            return None
    return t0, t1


def crosses(obstacle: Obstacle, a: Sequence[float], b: Sequence[float]) -> bool:
    """Whether the obstacle's footprint meets the segment a-b (m, world)."""
    return any(segment_interval(fp, a, b) is not None for fp in footprints(obstacle))


def clearance_m(obstacle: Obstacle, point: Sequence[float]) -> float:
    """The distance (m) from a point on the floor to the obstacle's footprint."""
    return min(float(footprint_distance(fp, point[0], point[1])) for fp in footprints(obstacle))


def _named(i: int, obstacle: Obstacle) -> str:
    x, y = obstacle.position if not isinstance(obstacle, Wall) else obstacle.start
    return f"obstacles[{i}] ({obstacle.type} at ({x:g}, {y:g}))"


def placement_problems(scenario: Scenario, robot: Robot) -> list[str]:
    """What overlaps what, each named: an obstacle on a robot's start footprint or on its goal
    pose's (parts that reach below the robot's top only: a high shelf is no obstacle), or
    through a tag plate; and, with several robots, two robots' start footprints. Any scenario,
    hand-written or generated."""
    r = robot.footprint_radius_m
    problems = []
    for entry in scenario.robots:
        start, goal = (
            ("the robot's", "the goal pose's")
            if not entry.name
            else (
                f"robot {entry.name!r}'s",
                f"robot {entry.name!r}'s goal pose's",
            )
        )
        goal_x, goal_y, _ = entry.target.goal_base_pose(robot)
        places = (
            (f"{start} start footprint", entry.start.pose[:2]),
            (f"{goal} footprint", (goal_x, goal_y)),
        )
        problems += _overlaps(scenario, entry.target, places, robot)
    starts = [(e.name, e.start.pose[:2]) for e in scenario.robots]
    for i, (name, (x, y)) in enumerate(starts):
        for other, (ox, oy) in starts[:i]:
            if math.hypot(x - ox, y - oy) < 2 * r:
                problems.append(f"robots {other!r} and {name!r} overlap at their starts")
    return problems


def _overlaps(
    scenario: Scenario,
    target: Target,
    places: Sequence[tuple[str, Sequence[float]]],
    robot: Robot,
) -> list[str]:
    """The obstacles on one robot's ``places`` (name, (x, y)) or through its tag's plate."""
    r = robot.footprint_radius_m
    yaw = target.yaw_rad
    half = target.size / 2
    face = (
        (target.position[0] - half * math.sin(yaw), target.position[1] + half * math.cos(yaw)),
        (target.position[0] + half * math.sin(yaw), target.position[1] - half * math.cos(yaw)),
    )
    tag_z = (target.position[2] - half, target.position[2] + half)
    problems = []
    for i, obstacle in enumerate(scenario.obstacles):
        parts = footprints(obstacle)
        low = [fp for fp in parts if fp.bottom < robot.body_height_m]
        for name, (x, y) in places:
            if any(float(footprint_distance(fp, x, y)) < r for fp in low):
                problems.append(
                    f"{_named(i, obstacle)} overlaps {name} (radius {r:g} m at ({x:.2f}, {y:.2f}))"
                )
        level = [fp for fp in parts if fp.bottom < tag_z[1] and fp.top > tag_z[0]]
        if any(segment_interval(fp, *face) is not None for fp in level):
            problems.append(f"{_named(i, obstacle)} overlaps the tag (id {target.id})")
    return problems


def check_placement(scenario: Scenario, robot: Robot) -> None:
    """Raise :class:`ScenarioError` naming the file and every overlap."""
    problems = placement_problems(scenario, robot)
    if problems:
        raise ScenarioError(scenario.source, "obstacles", "; ".join(problems))


# The room and its grid.


def start_xy(scenario: Scenario) -> tuple[float, float]:
    return scenario.robot.pose[0], scenario.robot.pose[1]


def goal_xy(scenario: Scenario, robot: Robot) -> tuple[float, float]:
    x, y, _ = scenario.target.goal_base_pose(robot)
    return x, y


def camera_xy(x: float, y: float, yaw: float, robot: Robot) -> tuple[float, float]:
    """The camera's position (m) for the base at x, y, yaw (rad): on the pan axis, so the
    head's pan does not move it."""
    return x + robot.head_delta_m * math.cos(yaw), y + robot.head_delta_m * math.sin(yaw)


@dataclass(frozen=True, eq=False)
class Grid:
    """Square cells of ``cell_m`` (m): ``occupied[row, col]`` for the cell centred at x = x0 +
    col·cell_m, y = y0 + row·cell_m (m, world). Outside the grid counts as occupied."""

    x0: float
    y0: float
    cell_m: float
    occupied: np.ndarray

    def cell(self, point: Sequence[float]) -> tuple[int, int] | None:
        """The cell holding a point, or None outside the grid."""
        col = round((point[0] - self.x0) / self.cell_m)
        row = round((point[1] - self.y0) / self.cell_m)
        rows, cols = self.occupied.shape
        return (row, col) if 0 <= row < rows and 0 <= col < cols else None

    def centre(self, cell: tuple[int, int]) -> tuple[float, float]:
        return self.x0 + cell[1] * self.cell_m, self.y0 + cell[0] * self.cell_m

    def is_free(self, point: Sequence[float]) -> bool:
        cell = self.cell(point)
        return cell is not None and not self.occupied[cell]


def room_grid(scenario: Scenario, robot: Robot, cell_m: float, margin_m: float) -> Grid:
    """A free grid over the bounding box of the start, the goal base pose and the tag, grown
    by ``margin_m`` (m)."""
    tag = scenario.target.position
    points = np.array([start_xy(scenario), goal_xy(scenario, robot), tag[:2]])
    low, high = points.min(axis=0) - margin_m, points.max(axis=0) + margin_m
    cols, rows = (np.ceil((high - low) / cell_m).astype(int) + 1).tolist()
    return Grid(float(low[0]), float(low[1]), cell_m, np.zeros((rows, cols), dtype=bool))


def obstacle_mask(grid: Grid, obstacle: Obstacle, inflate_m: float, body_height_m: float) -> Any:
    """The cells any point of which lies within ``inflate_m`` (m) of the footprint of one of
    the obstacle's primitives below ``body_height_m`` (m)."""
    mask = np.zeros_like(grid.occupied)
    rows, cols = mask.shape
    reach = inflate_m + grid.cell_m * DIAGONAL / 2  # from a cell's centre to its corners
    for fp in footprints(obstacle):
        if fp.bottom >= body_height_m or fp.top <= 0:
            continue
        extent = fp.reach + reach
        (cx, cy), cell = fp.centre, grid.cell_m
        c_lo = max(math.floor((cx - extent - grid.x0) / cell), 0)
        c_hi = min(math.ceil((cx + extent - grid.x0) / cell) + 1, cols)
        r_lo = max(math.floor((cy - extent - grid.y0) / cell), 0)
        r_hi = min(math.ceil((cy + extent - grid.y0) / cell) + 1, rows)
        if c_lo >= c_hi or r_lo >= r_hi:
            continue
        xs = grid.x0 + np.arange(c_lo, c_hi) * cell
        ys = grid.y0 + np.arange(r_lo, r_hi) * cell
        mask[r_lo:r_hi, c_lo:c_hi] |= footprint_distance(fp, xs[None, :], ys[:, None]) <= reach
    return mask


def occupancy_grid(
    scenario: Scenario, robot: Robot, inflate_m: float, cell_m: float, margin_m: float
) -> Grid:
    """The room's grid (:func:`room_grid`) with every obstacle inflated by ``inflate_m`` (m)."""
    grid = room_grid(scenario, robot, cell_m, margin_m)
    for obstacle in scenario.obstacles:
        grid.occupied[...] |= obstacle_mask(grid, obstacle, inflate_m, robot.body_height_m)
    return grid


def grid_path(
    free: np.ndarray, start: tuple[int, int], goal: tuple[int, int], diagonal: bool
) -> list[tuple[int, int]] | None:
    """The shortest path of free cells from ``start`` to ``goal`` (A*; 4-connected, or
    8-connected with diagonal steps of √2 that cut no occupied corner), or None."""
    rows, cols = free.shape
    open_cells = free.ravel().tolist()
    if not (open_cells[start[0] * cols + start[1]] and open_cells[goal[0] * cols + goal[1]]):
        return None
    steps = [(0, 1, 1.0), (1, 0, 1.0), (0, -1, 1.0), (-1, 0, 1.0)]
    if diagonal:
        steps += [(dr, dc, DIAGONAL) for dr in (1, -1) for dc in (1, -1)]
    gr, gc = goal

    def heuristic(r: int, c: int) -> float:
        dr, dc = abs(r - gr), abs(c - gc)
        return dr + dc + (DIAGONAL - 2) * min(dr, dc) if diagonal else float(dr + dc)

    source, target = start[0] * cols + start[1], gr * cols + gc
    cost = {source: 0.0}
    parent: dict[int, int] = {}
    closed = bytearray(rows * cols)
    queue = [(heuristic(*start), 0.0, source)]  # f, -g (deeper first on ties), cell
    while queue:
        _, neg_g, i = heapq.heappop(queue)
        g = -neg_g
        if closed[i]:
            continue
        closed[i] = 1
        if i == target:
            path = [i]
            while path[-1] != source:
                path.append(parent[path[-1]])
            return [divmod(j, cols) for j in reversed(path)]
        r, c = divmod(i, cols)
        for dr, dc, step in steps:
            rr, cc = r + dr, c + dc
            j = rr * cols + cc
            if not (0 <= rr < rows and 0 <= cc < cols) or closed[j] or not open_cells[j]:
                continue
            if dr and dc and not (open_cells[r * cols + cc] and open_cells[rr * cols + c]):
                continue
            g_next = g + step
            if g_next < cost.get(j, math.inf):
                cost[j], parent[j] = g_next, i
                heapq.heappush(queue, (g_next + heuristic(rr, cc), -g_next, j))
    return None


def in_sight(grid: Grid, a: Sequence[float], b: Sequence[float]) -> bool:
    """Whether the segment a-b (m, world) crosses free cells only (sampled a quarter cell
    apart)."""
    samples = math.ceil(math.dist(a, b) / (LINE_OF_SIGHT_STEP * grid.cell_m)) + 1
    t = np.linspace(0.0, 1.0, samples)
    cols = np.rint((a[0] + t * (b[0] - a[0]) - grid.x0) / grid.cell_m).astype(int)
    rows = np.rint((a[1] + t * (b[1] - a[1]) - grid.y0) / grid.cell_m).astype(int)
    n_rows, n_cols = grid.occupied.shape
    inside = (rows >= 0) & (rows < n_rows) & (cols >= 0) & (cols < n_cols)
    return bool(inside.all() and not grid.occupied[rows, cols].any())


def pull_string(grid: Grid, points: list[tuple[float, float]]) -> list[tuple[float, float]]:
    """The corners of a path (points, m) once each run of points in sight of its first point
    is one straight segment (greedy: the path's length can only shrink)."""
    kept, anchor = [points[0]], 0
    for i in range(2, len(points)):
        if not in_sight(grid, points[anchor], points[i]):
            kept.append(points[i - 1])
            anchor = i - 1
    if len(points) > 1:
        kept.append(points[-1])
    return kept


def polyline_length(points: Sequence[Sequence[float]]) -> float:
    return sum(math.dist(a, b) for a, b in itertools.pairwise(points))


def corridor_exists(
    scenario: Scenario, robot: Robot, width_m: float, cell_m: float, margin_m: float
) -> bool:
    """Whether a free corridor ``width_m`` (m) wide leads from the start to the goal base pose
    inside the room (a 4-connected path of cells farther than width_m / 2 from every
    obstacle)."""
    grid = occupancy_grid(scenario, robot, width_m / 2, cell_m, margin_m)
    start, goal = grid.cell(start_xy(scenario)), grid.cell(goal_xy(scenario, robot))
    if start is None or goal is None:
        return False
    return grid_path(~grid.occupied, start, goal, diagonal=False) is not None


def shortest_path_m(
    scenario: Scenario, robot: Robot, inflate_m: float, cell_m: float, margin_m: float
) -> float:
    """The length (m) of the shortest collision-free path from the start to the goal base pose
    for a disc of radius ``inflate_m`` (m), or math.inf where there is none: the 8-connected
    grid path, string-pulled, from the exact start to the exact goal."""
    grid = occupancy_grid(scenario, robot, inflate_m, cell_m, margin_m)
    start, goal = start_xy(scenario), goal_xy(scenario, robot)
    start_cell, goal_cell = grid.cell(start), grid.cell(goal)
    if start_cell is None or goal_cell is None:
        return math.inf
    cells = grid_path(~grid.occupied, start_cell, goal_cell, diagonal=True)
    if cells is None:
        return math.inf
    points = [start, *(grid.centre(c) for c in cells[1:-1]), goal]
    return polyline_length(pull_string(grid, points))


def tag_face_points(scenario: Scenario, margin_m: float) -> np.ndarray:
    """Points (x, y, z; m, world) over the tag's face grown by ``margin_m`` (m)."""
    target = scenario.target
    half = target.size / 2 + margin_m
    across, up = TAG_FACE_SAMPLES
    side = np.array([-math.sin(target.yaw_rad), math.cos(target.yaw_rad), 0.0])
    centre = np.array(target.position)
    return np.array(
        [
            centre + a * side + np.array([0.0, 0.0, h])
            for h in np.linspace(-half, half, up)
            for a in np.linspace(-half, half, across)
        ]
    )


def hides_tag(
    obstacle: Obstacle, camera: Sequence[float], face: np.ndarray, camera_z_m: float
) -> bool:
    """Whether the obstacle cuts a ray from the camera at ``camera`` (x, y; m) and height
    ``camera_z_m`` (m) to one of the points ``face`` (x, y, z; m)."""
    for fp in footprints(obstacle):
        for point in face:
            span = segment_interval(fp, camera, point[:2])
            if span is None:
                continue
            z_in, z_out = (camera_z_m + t * (point[2] - camera_z_m) for t in span)
            if min(z_in, z_out) <= fp.top and max(z_in, z_out) >= fp.bottom:
                return True
    return False


# The constraints; each returns what it finds wrong (empty: all is well).


def _tag_problems(scenario: Scenario, robot: Robot, p: RoomParams) -> list[str]:
    x, y, yaw = scenario.robot.pose
    camera = camera_xy(x, y, math.radians(yaw), robot)
    tx, ty, _ = scenario.target.position
    distance = math.dist((x, y), (tx, ty))
    problems = []
    if not p.tag_distance_m[0] <= distance <= p.tag_distance_m[1]:
        problems.append(f"the tag is {distance:.2f} m from the start, not {p.tag_distance_m}")
    half_fov = math.atan(robot.camera_width_px / 2 / robot.camera_f_px)
    for corner in tag_face_points(scenario, p.tag_view_margin_m)[[0, TAG_FACE_SAMPLES[0] - 1]]:
        bearing = math.atan2(corner[1] - camera[1], corner[0] - camera[0]) - math.radians(yaw)
        if abs(math.remainder(bearing, math.tau)) > half_fov:
            problems.append("the tag is not wholly in the camera's view at the start")
            break
    back = math.degrees(math.atan2(y - ty, x - tx))
    if abs(_wrap_deg(scenario.target.yaw_deg - back)) > p.tag_yaw_jitter_deg + 10**-DECIMALS:
        problems.append(f"the tag faces {scenario.target.yaw_deg:.1f}°, not the start")
    return problems


def _count_problems(scenario: Scenario, _: Robot, p: RoomParams) -> list[str]:
    low, high = p.obstacle_count[0] + p.goal_walls[0], p.obstacle_count[1] + p.goal_walls[1]
    n = len(scenario.obstacles)
    return [] if low <= n <= high else [f"{n} obstacles, not {low}-{high}"]


def _height_problems(scenario: Scenario, _: Robot, p: RoomParams) -> list[str]:
    return [
        f"obstacles[{i}] ({o.type}) is {obstacle_top_m(o):.3f} m tall, above {p.max_height_m}"
        for i, o in enumerate(scenario.obstacles)
        if obstacle_top_m(o) > p.max_height_m
    ]


def on_the_line(scenario: Scenario, robot: Robot, p: RoomParams) -> list[int]:
    """The obstacles whose footprint crosses the straight line from the start to the goal
    base pose with their position along it at least blocker_start_m from the start and
    blocker_goal_m before the goal."""
    start, goal = np.array(start_xy(scenario)), np.array(goal_xy(scenario, robot))
    length = float(np.linalg.norm(goal - start))
    direction = (goal - start) / length
    found = []
    for i, obstacle in enumerate(scenario.obstacles):
        (px, py), _, _ = obstacle_parts(obstacle)
        along = float(np.dot(np.array([px, py]) - start, direction))
        inside = p.blocker_start_m <= along <= length - p.blocker_goal_m
        if inside and crosses(obstacle, start, goal):
            found.append(i)
    return found


def _line_problems(scenario: Scenario, robot: Robot, p: RoomParams) -> list[str]:
    if on_the_line(scenario, robot, p):
        return []
    return ["no obstacle on the straight line from the start to the goal"]


def _clear_problems(scenario: Scenario, robot: Robot, p: RoomParams) -> list[str]:
    need = robot.footprint_radius_m + p.clear_margin_m
    problems = []
    for where, point in (("start", start_xy(scenario)), ("goal", goal_xy(scenario, robot))):
        for i, obstacle in enumerate(scenario.obstacles):
            gap = clearance_m(obstacle, point)
            if gap < need:
                problems.append(f"obstacles[{i}] is {gap:.2f} m from the {where}, under {need}")
    return problems


def _overlap_problems(scenario: Scenario, robot: Robot, p: RoomParams) -> list[str]:
    grid = room_grid(scenario, robot, p.cell_m, p.room_margin_m)
    masks = [obstacle_mask(grid, o, 0.0, robot.body_height_m) for o in scenario.obstacles]
    return [
        f"obstacles[{i}] and obstacles[{j}] touch"
        for j in range(len(masks))
        for i in range(j)
        if (masks[i] & masks[j]).any()
    ]


def _sight_problems(scenario: Scenario, robot: Robot, p: RoomParams) -> list[str]:
    face = tag_face_points(scenario, p.tag_view_margin_m)
    x, y, yaw = scenario.robot.pose
    gx, gy, heading = scenario.target.goal_base_pose(robot)
    cameras = {
        "start": camera_xy(x, y, math.radians(yaw), robot),
        "goal": camera_xy(gx, gy, heading, robot),
    }
    return [
        f"obstacles[{i}] hides the tag from the {where}"
        for where, camera in cameras.items()
        for i, o in enumerate(scenario.obstacles)
        if hides_tag(o, camera, face, robot.camera_z_m)
    ]


def _corridor_problems(scenario: Scenario, robot: Robot, p: RoomParams) -> list[str]:
    if corridor_exists(scenario, robot, p.corridor_width_m, p.cell_m, p.room_margin_m):
        return []
    return [f"no corridor {p.corridor_width_m} m wide from the start to the goal"]


Check = Callable[[Scenario, Robot, RoomParams], list[str]]
# Those that adding an obstacle can only break: checked on each candidate obstacle.
PLACEMENT_CHECKS: tuple[Check, ...] = (
    _height_problems,
    _clear_problems,
    _overlap_problems,
    _sight_problems,
    _corridor_problems,
)
ROOM_CHECKS: tuple[Check, ...] = (_tag_problems, _count_problems, _line_problems, *PLACEMENT_CHECKS)


def room_problems(scenario: Scenario, robot: Robot, p: RoomParams) -> list[str]:
    """Every constraint of a room that the scenario breaks (empty: it is a valid room)."""
    return [problem for check in ROOM_CHECKS for problem in check(scenario, robot, p)]


def room_path_m(scenario: Scenario, robot: Robot, p: RoomParams) -> float:
    """The room's ``shortest_path_m``: for the footprint radius plus path_margin_m."""
    inflate = robot.footprint_radius_m + p.path_margin_m
    return shortest_path_m(scenario, robot, inflate, p.cell_m, p.room_margin_m)


# Drawing a room.


def _r(value: float) -> float:
    """A float as written: rounded to DECIMALS, never -0.0."""
    return round(float(value), DECIMALS) + 0.0


def _wrap_deg(angle: float) -> float:
    return (angle + 180.0) % 360.0 - 180.0


def _uniform(rng: np.random.Generator, low_high: Sequence[float]) -> float:
    return _r(rng.uniform(low_high[0], low_high[1]))


def _prop_size(rng: np.random.Generator, kind: str, p: RoomParams) -> list[float]:
    """[sx, sy, sz] (m) of a prop: x along its depth (furniture faces +x), y across."""
    side = {
        "box": (p.box_side_m, p.box_side_m, p.box_height_m),
        "table": (p.table_length_m, p.table_width_m, p.table_height_m),
        "chair": (p.chair_side_m, p.chair_side_m, p.chair_height_m),
        "armchair": (p.armchair_depth_m, p.armchair_width_m, p.armchair_height_m),
        "l_sofa": (p.l_sofa_length_m, p.l_sofa_width_m, p.l_sofa_height_m),
    }[kind]
    return [_uniform(rng, bounds) for bounds in side]


def draw_obstacle(
    rng: np.random.Generator, kind: str, centre: Sequence[float], p: RoomParams
) -> dict[str, Any]:
    """The TOML table of an obstacle of type ``kind`` centred at ``centre`` (x, y; m) with
    random size and yaw."""
    yaw = _r(rng.uniform(-180.0, 180.0))
    position = [_r(centre[0]), _r(centre[1])]
    if kind == "cylinder":
        radius, height = _uniform(rng, p.cylinder_radius_m), _uniform(rng, p.cylinder_height_m)
        return {"type": kind, "position": position, "radius": radius, "height": height}
    if kind == "sphere":
        return {"type": kind, "position": position, "radius": _uniform(rng, p.sphere_radius_m)}
    if kind == "wall":
        half = _uniform(rng, p.wall_length_m) / 2
        dx, dy = half * math.cos(math.radians(yaw)), half * math.sin(math.radians(yaw))
        return {
            "type": kind,
            "from": [_r(centre[0] - dx), _r(centre[1] - dy)],
            "to": [_r(centre[0] + dx), _r(centre[1] + dy)],
            "thickness": _uniform(rng, p.wall_thickness_m),
            "height": _uniform(rng, p.wall_height_m),
        }
    return {"type": kind, "position": position, "yaw_deg": yaw, "size": _prop_size(rng, kind, p)}


def draw_target(rng: np.random.Generator, robot: Robot, p: RoomParams) -> dict[str, Any]:
    """The ``[target]`` table: the tag at a random distance and bearing from the start (at the
    origin facing +x), at camera height, facing the start give or take the jitter."""
    distance = rng.uniform(*p.tag_distance_m)
    bearing = math.radians(rng.uniform(-p.tag_bearing_deg, p.tag_bearing_deg))
    jitter = rng.uniform(-p.tag_yaw_jitter_deg, p.tag_yaw_jitter_deg)
    return {
        "position": [
            _r(distance * math.cos(bearing)),
            _r(distance * math.sin(bearing)),
            _r(robot.camera_z_m),
        ],
        "yaw_deg": _r(_wrap_deg(math.degrees(bearing) + 180.0 + jitter)),
        "size": _r(p.tag_size_m),
        "id": p.tag_id,
        "standoff": _r(p.tag_standoff_m),
    }


def room_data(
    name: str,
    description: str,
    target: dict[str, Any],
    obstacles: list[dict[str, Any]],
    p: RoomParams,
) -> dict[str, Any]:
    """A scenario file's tables (docs/scenarios.md) with the robot at the origin facing +x."""
    return {
        "name": name,
        "description": description,
        "timeout_s": _r(p.timeout_s),
        "robot": {"pose": [0.0, 0.0, 0.0], "head_deg": 0.0},
        "target": target,
        "obstacles": obstacles,
    }


def _line_point(scenario: Scenario, robot: Robot, along: float, beside: float) -> np.ndarray:
    """The point ``along`` (m) the line from the start to the goal and ``beside`` (m) left of
    it."""
    start, goal = np.array(start_xy(scenario)), np.array(goal_xy(scenario, robot))
    direction = (goal - start) / np.linalg.norm(goal - start)
    return start + along * direction + beside * np.array([-direction[1], direction[0]])


def _candidate_centre(
    rng: np.random.Generator,
    scenario: Scenario,
    robot: Robot,
    blocker: bool,
    p: RoomParams,
    near_goal: bool = False,
) -> np.ndarray | None:
    """Where to try an obstacle: the blocker on the line between blocker_start_m and
    blocker_goal_m; a goal wall goal_wall_distance_m from the goal base pose, any way round;
    the others anywhere beside the line up to the goal. None: too short."""
    if near_goal:
        distance = rng.uniform(*p.goal_wall_distance_m)
        angle = rng.uniform(-math.pi, math.pi)
        return np.array(goal_xy(scenario, robot)) + distance * np.array(
            [math.cos(angle), math.sin(angle)]
        )
    length = math.dist(start_xy(scenario), goal_xy(scenario, robot))
    if blocker:
        if length - p.blocker_goal_m < p.blocker_start_m:
            return None
        along = rng.uniform(p.blocker_start_m, length - p.blocker_goal_m)
        beside = rng.uniform(-p.blocker_offset_m, p.blocker_offset_m)
    else:
        along = rng.uniform(0.0, length)
        beside = rng.uniform(-p.scatter_lateral_m, p.scatter_lateral_m)
    return _line_point(scenario, robot, along, beside)


@dataclass(frozen=True)
class Room:
    """A generated room: its file's tables and facts for ``rooms.json``."""

    data: dict[str, Any]
    shortest_path_m: float
    straight_m: float
    tag_distance_m: float


def _place(
    rng: np.random.Generator,
    name: str,
    target: dict[str, Any],
    placed: list[dict[str, Any]],
    kind: str,
    robot: Robot,
    p: RoomParams,
    near_goal: bool = False,
) -> dict[str, Any] | None:
    """An obstacle of type ``kind`` added to ``placed`` breaking no constraint, or None."""
    blocker = not placed
    for _ in range(p.obstacle_tries):
        scenario = parse_scenario(room_data(name, "", target, placed, p), name)
        centre = _candidate_centre(rng, scenario, robot, blocker, p, near_goal)
        if centre is None:
            return None
        candidate = draw_obstacle(rng, kind, centre, p)
        scenario = parse_scenario(room_data(name, "", target, [*placed, candidate], p), name)
        if blocker and not on_the_line(scenario, robot, p):
            continue
        if not any(check(scenario, robot, p) for check in PLACEMENT_CHECKS):
            return candidate
    return None


def _describe(index: int, seed: int, scenario: Scenario, path_m: float) -> str:
    """What the room holds, for the file's ``description``."""
    tx, ty, _ = scenario.target.position
    kinds = [o.type for o in scenario.obstacles]
    others = f"; beside it: {', '.join(kinds[1:])}" if len(kinds) > 1 else ""
    return (
        f"Random room {index} of seed {seed}: the tag {math.hypot(tx, ty):.2f} m away at "
        f"{math.degrees(math.atan2(ty, tx)):+.1f} deg; on the straight line: {kinds[0]}"
        f"{others}; shortest path {path_m:.2f} m"
    )


def _attempt(
    rng: np.random.Generator, seed: int, index: int, robot: Robot, p: RoomParams
) -> tuple[Room | None, str]:
    """One try at room ``index``: the room, or None and why not."""
    name = ROOM_NAME.format(index)
    target = draw_target(rng, robot, p)
    count = int(rng.integers(p.obstacle_count[0], p.obstacle_count[1] + 1))
    placed: list[dict[str, Any]] = []
    for k in range(count):
        kind = OBSTACLE_TYPES[index % len(OBSTACLE_TYPES)] if k == 0 else rng.choice(OBSTACLE_TYPES)
        obstacle = _place(rng, name, target, placed, str(kind), robot, p)
        if obstacle is None:
            return None, f"no place for obstacle {k} ({kind})"
        placed.append(obstacle)
    # drawn only when asked: the normal rooms' random stream stays as it was before
    walls = int(rng.integers(p.goal_walls[0], p.goal_walls[1] + 1)) if p.goal_walls[1] else 0
    for k in range(walls):
        wall = _place(rng, name, target, placed, "wall", robot, p, near_goal=True)
        if wall is None:
            return None, f"no place for goal wall {k}"
        placed.append(wall)
    scenario = parse_scenario(room_data(name, "", target, placed, p), name)
    problems = room_problems(scenario, robot, p)
    if problems:
        return None, problems[0]
    path_m = room_path_m(scenario, robot, p)
    if not math.isfinite(path_m):
        return None, "no collision-free path for the robot"
    data = room_data(name, _describe(index, seed, scenario, path_m), target, placed, p)
    straight = math.dist(start_xy(scenario), goal_xy(scenario, robot))
    tag_distance = math.hypot(*scenario.target.position[:2])
    return Room(data, path_m, straight, tag_distance), ""


def generate_room(seed: int, index: int, robot: Robot, p: RoomParams) -> Room:
    """Room ``index`` of ``seed``; its generator is seeded with (seed, index) alone."""
    rng = np.random.default_rng([seed, index])
    reasons: dict[str, int] = {}
    for _ in range(p.room_tries):
        room, reason = _attempt(rng, seed, index, robot, p)
        if room is not None:
            log.debug(
                "%s: %d redraws (%s)", ROOM_NAME.format(index), sum(reasons.values()), reasons
            )
            return room
        reasons[reason] = reasons.get(reason, 0) + 1
    common = max(reasons, key=reasons.__getitem__)
    raise RoomError(
        f"{ROOM_NAME.format(index)} of seed {seed}: no valid room in {p.room_tries} tries "
        f"(most often: {common}); loosen {PARAMS_FILE.name}"
    )


# Writing.


def _toml_value(value: Any) -> str:
    if isinstance(value, str):
        return json.dumps(value, ensure_ascii=False)
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        return repr(_r(value))
    if isinstance(value, list):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    raise TypeError(f"no TOML for {value!r}")


def room_toml(data: dict[str, Any]) -> str:
    """The text of a scenario file: scalars, then tables, then arrays of tables, in order."""
    tables = {k: v for k, v in data.items() if isinstance(v, dict)}
    arrays = {k: v for k, v in data.items() if isinstance(v, list) and v and isinstance(v[0], dict)}
    lines = [f"{k} = {_toml_value(v)}" for k, v in data.items() if k not in tables | arrays]
    for key, table in tables.items():
        lines += ["", f"[{key}]", *(f"{k} = {_toml_value(v)}" for k, v in table.items())]
    for key, items in arrays.items():
        for item in items:
            subtables = {k: v for k, v in item.items() if isinstance(v, dict)}
            lines += ["", f"[[{key}]]"]
            lines += [f"{k} = {_toml_value(v)}" for k, v in item.items() if k not in subtables]
            for sub, table in subtables.items():  # [[robots]]' [robots.target]
                lines += [f"[{key}.{sub}]", *(f"{k} = {_toml_value(v)}" for k, v in table.items())]
    return "\n".join(lines) + "\n"


def write_rooms(
    count: int, seed: int, out: Path, robot: Robot, p: RoomParams, difficulty: str = "normal"
) -> dict[str, Any]:
    """Write ``count`` rooms and :data:`INDEX_FILE` into ``out``; return the index. Room files
    of an earlier run beyond ``count`` are removed, so the folder holds this set only."""
    out.mkdir(parents=True, exist_ok=True)
    rooms: dict[str, Any] = {}
    for index in range(count):
        room = generate_room(seed, index, robot, p)
        file = f"{ROOM_NAME.format(index)}.toml"
        (out / file).write_text(room_toml(room.data), encoding="utf-8")
        rooms[file] = {
            "shortest_path_m": _r(room.shortest_path_m),
            "straight_m": _r(room.straight_m),
            "tag_distance_m": _r(room.tag_distance_m),
            "obstacles": [o["type"] for o in room.data["obstacles"]],
        }
        log.debug("%s: %s", file, room.data["description"])
    for stale in sorted(out.glob("room_*.toml")):
        if ROOM_FILE_PATTERN.fullmatch(stale.name) and stale.name not in rooms:
            stale.unlink()
            log.info("removed %s of an earlier run", stale)
    index = {"seed": seed, "difficulty": difficulty, "rooms": rooms}
    (out / INDEX_FILE).write_text(json.dumps(index, indent=2) + "\n", encoding="utf-8")
    return index


def _count(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number >= 1, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected a whole number >= 1, got {value}")
    return value


def main(argv: Sequence[str], command: str = "rooms") -> int:
    parser = argparse.ArgumentParser(
        prog=f"reactive-nav {command}",
        description="Write random solvable rooms as scenario files (room_000.toml ...) and "
        f"{INDEX_FILE} (the seed, each room's shortest path). Tunables: {PARAMS_FILE}.",
    )
    parser.add_argument("--count", type=_count, default=20, help="rooms to write (default 20)")
    parser.add_argument("--seed", type=int, default=0, help="the random seed (default 0)")
    parser.add_argument("--out", type=Path, default=Path("out/rooms"), help="default out/rooms")
    parser.add_argument(
        "--difficulty",
        choices=DIFFICULTIES,
        default="normal",
        help="normal: rooms.toml; hard: rooms_hard.toml over it (4-8 obstacles, clutter near "
        "the way, 0.8 m gaps, the tag turned up to 60 deg, walls near the goal)",
    )
    args = parser.parse_args(list(argv))
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    began = time.monotonic()
    try:
        room_params = load_room_params(difficulty=args.difficulty)
        index = write_rooms(
            args.count, args.seed, args.out, load_robot(), room_params, args.difficulty
        )
    except (RoomError, params.ParamError, ScenarioError) as exc:
        log.error("reactive-nav %s: %s", command, exc)
        return 1
    lengths = [room["shortest_path_m"] for room in index["rooms"].values()]
    log.info(
        "wrote %d %s rooms (seed %d) and %s to %s in %.1f s; shortest paths %.2f-%.2f m",
        args.count,
        args.difficulty,
        args.seed,
        INDEX_FILE,
        args.out,
        time.monotonic() - began,
        min(lengths),
        max(lengths),
    )
    return 0
