"""Table tops from their legs (leg_tops.py): scans ray-cast exactly against legs, cylinders and
walls give posts only for the legs, the grown outline's returns stand at the top's edge and
never beyond it, and the pieces that cannot be one top are left alone."""

from __future__ import annotations

import math

import numpy as np
import pytest

from common.robot import load_robot
from services.laser_processing.depth import LaserGeometry, virtual_scan
from services.laser_processing.leg_tops import (
    edge_outline,
    isolated_posts,
    leg_top_points,
    post_pairs,
)
from services.laser_processing.processing import load_params

ROBOT = load_robot()
LASER = LaserGeometry.of(ROBOT)
P = load_params()
ANGLES = LASER.angle_min + LASER.angle_increment * np.arange(LASER.beams)
WALL_X_M = 4.0  # a wall across the room behind everything
EDGE_TOLERANCE_M = 0.02


def cast(circles: list[tuple[float, float, float]], wall_x_m: float = WALL_X_M) -> np.ndarray:
    """Exact ranges from the laser of ``circles`` ((x, y, radius), robot frame) and a wall
    x = ``wall_x_m`` (inf where a beam meets neither)."""
    dx, dy = np.cos(ANGLES), np.sin(ANGLES)
    with np.errstate(divide="ignore", invalid="ignore"):
        ranges = np.where(dx > 0, (wall_x_m - LASER.x_m) / dx, np.inf)
    for cx, cy, radius in circles:
        ox, oy = LASER.x_m - cx, -cy
        b = ox * dx + oy * dy
        disc = b * b - (ox * ox + oy * oy - radius * radius)
        with np.errstate(invalid="ignore"):
            t = -b - np.sqrt(disc)
        ranges = np.where((disc >= 0) & (t > 0), np.minimum(ranges, t), ranges)
    return ranges


LEG_RADIUS_M = 0.03  # the rooms' thickest table legs


def table_legs(
    centre: tuple[float, float], sx: float, sy: float, yaw: float = 0.0
) -> tuple[list[tuple[float, float, float]], np.ndarray]:
    """The four legs of a world.py table (radius 3 % of its smaller side, two radii in from the
    corners) and its top's corners (4, 2), robot frame."""
    radius = 0.03 * min(sx, sy)
    ix, iy = sx / 2 - 2 * radius, sy / 2 - 2 * radius
    c, s = math.cos(yaw), math.sin(yaw)

    def place(x: float, y: float) -> tuple[float, float]:
        return centre[0] + c * x - s * y, centre[1] + s * x + c * y

    legs = [(*place(x, y), radius) for x, y in ((ix, iy), (ix, -iy), (-ix, -iy), (-ix, iy))]
    hx, hy = sx / 2, sy / 2
    corners = np.array([place(x, y) for x, y in ((hx, hy), (hx, -hy), (-hx, -hy), (-hx, hy))])
    return legs, corners


def ray_to_polygon(corners: np.ndarray) -> np.ndarray:
    """Range from the laser to the convex polygon ``corners`` per beam (inf: missed)."""
    dx, dy = np.cos(ANGLES), np.sin(ANGLES)
    best = np.full(ANGLES.size, np.inf)
    for a, b in zip(corners, np.roll(corners, -1, axis=0), strict=True):
        ex, ey = b - a
        wx, wy = a[0] - LASER.x_m, a[1]
        den = dx * ey - dy * ex
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (wx * ey - wy * ex) / den
            u = (wx * dy - wy * dx) / den
        hit = (np.abs(den) > 1e-12) & (t > 0) & (u >= 0) & (u <= 1)
        best = np.where(hit, np.minimum(best, t), best)
    return best


@pytest.mark.parametrize("yaw", [0.0, 0.4, math.pi / 2])
def test_the_returns_stand_at_the_tops_edge_and_never_beyond(yaw: float) -> None:
    legs, corners = table_legs((1.6, 0.3), 1.5, 0.9, yaw)
    ranges = cast(legs)
    assert len(isolated_posts(ranges, LASER.angle_min, LASER.angle_increment, LASER.x_m, P)) >= 3
    points = leg_top_points(
        ranges, LASER.angle_min, LASER.angle_increment, LASER.x_m, ROBOT.footprint_radius_m, P
    )
    virtual = virtual_scan(points, LASER, np.inf)
    top = ray_to_polygon(corners)
    seen = np.isfinite(top)
    assert seen.sum() > 50
    # every beam that meets the top meets a return no further than the top's edge ...
    assert np.all(virtual[seen] <= top[seen] + EDGE_TOLERANCE_M)
    # ... and not far short of it: within the margin and a leg's width of the top's outline
    hits = np.column_stack([LASER.x_m + virtual * np.cos(ANGLES), virtual * np.sin(ANGLES)])
    gap = np.array([_distance_to_outline(point, corners) for point in hits[seen]])
    assert np.all(gap <= P.leg_top_margin_m + 2 * LEG_RADIUS_M + EDGE_TOLERANCE_M)


def _distance_to_outline(point: np.ndarray, corners: np.ndarray) -> float:
    best = math.inf
    for a, b in zip(corners, np.roll(corners, -1, axis=0), strict=True):
        t = np.clip(np.dot(point - a, b - a) / np.dot(b - a, b - a), 0, 1)
        best = min(best, float(np.linalg.norm(a + t * (b - a) - point)))
    return best


def test_cylinders_and_walls_are_no_posts() -> None:
    """The thinnest cylinder of the rooms (0.1 m radius) is too wide; a wall cut into short
    pieces by dropped beams has neighbours at its own range."""
    ranges = cast([(1.5, 0.0, 0.1)])
    dropped = ranges.copy()
    dropped[::4] = np.nan  # pieces of three beams, ~2 cm wide at 4 m
    for scan in (ranges, dropped):
        assert isolated_posts(scan, LASER.angle_min, LASER.angle_increment, LASER.x_m, P) == []
        assert (
            leg_top_points(
                scan,
                LASER.angle_min,
                LASER.angle_increment,
                LASER.x_m,
                ROBOT.footprint_radius_m,
                P,
            ).size
            == 0
        )


def test_posts_far_apart_are_not_one_top() -> None:
    near = [(1.5, 0.6, 0.02), (1.5, -0.6, 0.02)]  # 1.2 m apart: one piece
    far = [(1.5, 1.0, 0.02), (1.5, -1.0, 0.02)]  # 2.0 m apart: two
    for legs, pairs in ((near, 1), (far, 0)):
        posts = isolated_posts(cast(legs), LASER.angle_min, LASER.angle_increment, LASER.x_m, P)
        assert len(posts) == 2
        assert len(post_pairs(posts, P.leg_link_m)) == pairs


def test_a_row_of_pieces_makes_edges_not_one_hull() -> None:
    """Posts 1.2 m apart in a row 4.8 m long: the edges between neighbours, nothing across the
    row (a hull of them all would fill the space beside it)."""
    row = [(2.0, y, 0.02) for y in (-2.4, -1.2, 0.0, 1.2, 2.4)]
    ranges = cast(row, wall_x_m=6.0)
    posts = isolated_posts(ranges, LASER.angle_min, LASER.angle_increment, LASER.x_m, P)
    assert len(post_pairs(posts, P.leg_link_m)) == 4
    points = leg_top_points(
        ranges, LASER.angle_min, LASER.angle_increment, LASER.x_m, ROBOT.footprint_radius_m, P
    )
    assert np.all(np.abs(points[:, 0] - 2.0) <= 2 * 0.02 + P.leg_top_margin_m)


def test_posts_either_side_of_the_robot_are_left_alone() -> None:
    """Two posts 0.9 m apart with the robot between them cannot hold a top over it."""
    legs = [(0.3, 0.45, 0.02), (0.3, -0.45, 0.02)]
    ranges = cast(legs)
    assert len(isolated_posts(ranges, LASER.angle_min, LASER.angle_increment, LASER.x_m, P)) == 2
    points = leg_top_points(
        ranges, LASER.angle_min, LASER.angle_increment, LASER.x_m, ROBOT.footprint_radius_m, P
    )
    assert points.size == 0


@pytest.mark.parametrize("b", [(1.0, 0.0), (0.3, -1.2)])
def test_edge_outline_lies_at_the_radius_all_round(b: tuple[float, float]) -> None:
    a, b_ = np.array([0.2, 0.5]), np.array(b)
    radius, step = 0.12, 0.01
    outline = edge_outline(a, b_, radius, step)
    ab = b_ - a
    t = np.clip(((outline - a) @ ab) / (ab @ ab), 0, 1)
    distance = np.linalg.norm(outline - (a + t[:, None] * ab), axis=1)
    np.testing.assert_allclose(distance, radius, atol=1e-9)
    hops = np.linalg.norm(np.diff(np.vstack([outline, outline[:1]]), axis=0), axis=1)
    assert hops.max() <= step + 1e-9  # in order, closed: no side of it left open


def test_a_leg_with_a_beam_dropped_across_it_is_still_a_post() -> None:
    """A dropped beam (3 % of them with realism) inside a leg does not cut it into two pieces
    that stand at each other's range; a run of no returns beside it is open space."""
    ranges = cast([(1.5, 0.0, 0.03)], wall_x_m=np.inf)  # nothing behind the leg
    hit = np.isfinite(ranges).nonzero()[0]
    assert hit.size >= 5
    ranges[hit[hit.size // 2]] = np.nan
    posts = isolated_posts(ranges, LASER.angle_min, LASER.angle_increment, LASER.x_m, P)
    assert len(posts) == 1
    assert len(posts[0]) == hit.size - 1


@pytest.mark.parametrize("dropped_at_edge", [0, 2])
def test_a_piece_cut_by_the_edge_of_the_field_of_view_is_no_post(dropped_at_edge: int) -> None:
    """An object that the field of view's first or last beams cut (room_074 of seed 1: a box's
    side as the robot turned past it) shows a piece as narrow as a leg with nothing kept beyond
    it, but what lies beyond is unseen, not open: no post there, even with the beams at the
    very edge dropped; the same piece inside the field of view, with no returns round it, is
    one."""
    piece = slice(dropped_at_edge, dropped_at_edge + 10)  # ~4.6 cm at 0.73 m
    first = np.full(LASER.beams, np.inf)
    first[piece] = 0.73
    first[:dropped_at_edge] = np.nan
    last = first[::-1].copy()
    inside = np.roll(first, LASER.beams // 3)
    args = (LASER.angle_min, LASER.angle_increment, LASER.x_m, P)
    assert isolated_posts(first, *args) == []
    assert isolated_posts(last, *args) == []
    assert len(isolated_posts(inside, *args)) == 1
