"""The depth scan (depth.py): a synthetic depth image of a table top, rendered by exact ray
casting, gives virtual returns at the top's front edge; the floor and what is above the robot
are ignored; the memory carries points through the base's motion and forgets them."""

from __future__ import annotations

import math

import numpy as np
import pytest

from common.odometry import Odometry, move_point
from common.robot import load_robot
from services.laser_processing.depth import (
    CameraMount,
    LaserGeometry,
    PointMemory,
    depth_points,
    fuse,
    recall_points,
    remember,
    virtual_scan,
)

ROBOT = load_robot()
MOUNT = CameraMount.of(ROBOT)
LASER = LaserGeometry.of(ROBOT)
FLOOR_MARGIN_M = 0.05
TOP_Z_M = (0.71, 0.75)  # a table top's underside and top surface
SHELF_Z_M = (1.5, 1.55)  # a shelf above the robot (1.2 m): not an obstacle to it
EDGE_TOLERANCE_M = 0.02


def boxes_for(pan_rad: float, distance_m: float = 1.8):
    """A 1.2 × 0.8 m table top (and a shelf above it) broadside to the head's direction
    ``pan_rad``, its front edge ``distance_m`` from the pan axis: each box as (centre (x, y),
    half extents (along the view, across), yaw, z range)."""
    along = distance_m + 0.4
    cx = MOUNT.delta_m + along * math.cos(pan_rad)
    cy = along * math.sin(pan_rad)
    return [((cx, cy), (0.4, 0.6), pan_rad, TOP_Z_M), ((cx, cy), (0.4, 0.6), pan_rad, SHELF_Z_M)]


def render_depth(pan_rad: float, boxes) -> np.ndarray:
    """z-depth (m) of the floor and ``boxes`` for the level camera panned by ``pan_rad``."""
    v, u = np.mgrid[0 : ROBOT.camera_height_px, 0 : ROBOT.camera_width_px].astype(float)
    forward = np.ones_like(u)  # the ray per unit z-depth, head frame
    left = (MOUNT.cx_px - u) / MOUNT.f_px
    up = (MOUNT.cy_px - v) / MOUNT.f_px
    c, s = math.cos(pan_rad), math.sin(pan_rad)
    dx, dy, dz = forward * c - left * s, forward * s + left * c, up
    ox, oy, oz = MOUNT.delta_m, 0.0, MOUNT.z_m
    with np.errstate(divide="ignore", invalid="ignore"):
        depth = np.where(dz < 0, -oz / dz, np.inf)  # the floor
        for (bx, by), (hx, hy), yaw, (z0, z1) in boxes:
            cb, sb = math.cos(yaw), math.sin(yaw)
            # the ray in the box's frame
            px, py = (ox - bx) * cb + (oy - by) * sb, -(ox - bx) * sb + (oy - by) * cb
            rx, ry = dx * cb + dy * sb, -dx * sb + dy * cb
            lo = np.full_like(u, -np.inf)
            hi = np.full_like(u, np.inf)
            for p, r, a, b in ((px, rx, -hx, hx), (py, ry, -hy, hy), (oz, dz, z0, z1)):
                t0, t1 = (a - p) / r, (b - p) / r
                lo = np.maximum(lo, np.minimum(t0, t1))
                hi = np.minimum(hi, np.maximum(t0, t1))
            hit = (lo <= hi) & (lo > 0)
            depth = np.where(hit & (lo < depth), lo, depth)
    return np.where(np.isfinite(depth), depth, np.nan).astype(np.float32)


def front_edge(pan_rad: float, distance_m: float = 1.8):
    """The top's front edge, the segment facing the camera, in the base frame."""
    c, s = math.cos(pan_rad), math.sin(pan_rad)
    mid = np.array([MOUNT.delta_m + distance_m * c, distance_m * s])
    across = np.array([-s, c]) * 0.6
    return mid - across, mid + across


def distance_to_edge(points: np.ndarray, edge) -> np.ndarray:
    a, b = edge
    e = b - a
    t = np.clip(((points - a) @ e) / (e @ e), 0.0, 1.0)
    return np.hypot(*(points - (a + t[:, None] * e)).T)


@pytest.mark.parametrize("pan_deg", [-60.0, 0.0, 60.0])
def test_a_table_top_gives_virtual_returns_at_its_front_edge(pan_deg):
    pan = math.radians(pan_deg)
    depth = render_depth(pan, boxes_for(pan))
    points = depth_points(depth, pan, MOUNT, FLOOR_MARGIN_M, ROBOT.body_height_m)
    assert len(points) > 100
    ranges = virtual_scan(points, LASER, ROBOT.laser_range_max_m)
    beams = np.isfinite(ranges).nonzero()[0]
    assert beams.size > 20  # the edge spans many beams
    theta = LASER.angle_min + beams * LASER.angle_increment
    returns = np.column_stack(
        [LASER.x_m + ranges[beams] * np.cos(theta), ranges[beams] * np.sin(theta)]
    )
    assert distance_to_edge(returns, front_edge(pan)).max() < EDGE_TOLERANCE_M
    bearing = np.degrees(np.arctan2(returns[:, 1], returns[:, 0] - MOUNT.delta_m))
    assert abs(np.median(bearing) - pan_deg) < 3.0


def test_the_floor_and_what_is_above_the_robot_are_ignored():
    only_floor_and_shelf = [boxes_for(0.0)[1]]
    depth = render_depth(0.0, only_floor_and_shelf)
    assert np.isfinite(depth).sum() > 1000  # the floor and the shelf are in view
    assert len(depth_points(depth, 0.0, MOUNT, FLOOR_MARGIN_M, ROBOT.body_height_m)) == 0
    low_margin = depth_points(depth, 0.0, MOUNT, -1.0, ROBOT.body_height_m)
    assert len(low_margin) > 1000  # with no margin, the floor would be an obstacle


def test_no_return_pixels_are_skipped():
    depth = np.full((ROBOT.camera_height_px, ROBOT.camera_width_px), np.nan, np.float32)
    depth[::2] = 0.0
    assert depth_points(depth, 0.3, MOUNT, FLOOR_MARGIN_M, ROBOT.body_height_m).shape == (0, 2)
    assert np.isinf(virtual_scan(np.empty((0, 2)), LASER, 10.0)).all()


def distance_to_outline(points: np.ndarray, pan_rad: float, distance_m: float = 1.8):
    """Distance (m) of ``points`` to the table top's outline (its four sides)."""
    c, s = math.cos(pan_rad), math.sin(pan_rad)
    along, across = np.array([c, s]), np.array([-s, c])
    near = np.array([MOUNT.delta_m, 0.0]) + distance_m * along
    corners = [near - 0.6 * across, near + 0.6 * across]
    corners += [corners[1] + 0.8 * along, corners[0] + 0.8 * along]
    sides = [(corners[i - 1], corners[i]) for i in range(4)]
    return np.min([distance_to_edge(points, side) for side in sides], axis=0)


@pytest.mark.parametrize("stride", [2])
def test_a_strided_image_keeps_returns_on_the_top(stride):
    """Every stride-th pixel: the returns still lie on the top's outline (at its corners a beam
    may see along a side rather than the front edge), most of them on the front edge."""
    depth = render_depth(0.0, boxes_for(0.0))
    points = depth_points(depth, 0.0, MOUNT, FLOOR_MARGIN_M, ROBOT.body_height_m, stride)
    ranges = virtual_scan(points, LASER, ROBOT.laser_range_max_m)
    beams = np.isfinite(ranges).nonzero()[0]
    theta = LASER.angle_min + beams * LASER.angle_increment
    returns = np.column_stack(
        [LASER.x_m + ranges[beams] * np.cos(theta), ranges[beams] * np.sin(theta)]
    )
    assert distance_to_outline(returns, 0.0).max() < EDGE_TOLERANCE_M
    on_front = distance_to_edge(returns, front_edge(0.0)) < EDGE_TOLERANCE_M
    assert on_front.mean() > 0.9


def test_fusion_keeps_the_nearer_return():
    laser = np.array([1.0, np.inf, 3.0, np.nan], np.float32)
    depth = np.array([2.0, 1.5, np.inf, 0.8])
    assert fuse(laser, depth).tolist() == [1.0, 1.5, 3.0, pytest.approx(0.8)]


def wheels_after_turn(turn_rad: float) -> Odometry:
    """Wheel angles after an in-place turn by ``turn_rad`` (anticlockwise) from (0, 0)."""
    wheel = turn_rad * ROBOT.wheel_separation_m / 2 / ROBOT.wheel_radius_m
    return Odometry(-wheel, wheel)


def test_memory_carries_a_point_through_a_turn_and_forgets_it():
    memory = remember(
        PointMemory(), np.array([[2.0, 0.0]]), 0.0, Odometry(0, 0), ROBOT, 3.0, 0.05, 100
    )
    turned = remember(
        memory, np.empty((0, 2)), 1.0, wheels_after_turn(math.pi / 2), ROBOT, 3.0, 0.05, 100
    )
    ((x, y),) = recall_points(turned, 1.0, 3.0)
    assert (x, y) == (pytest.approx(0.0, abs=1e-9), pytest.approx(-2.0))
    later = remember(
        turned, np.empty((0, 2)), 3.5, wheels_after_turn(math.pi / 2), ROBOT, 3.0, 0.05, 100
    )
    assert len(later.points) == 0


def wheels_after(forward_m: float, turn_rad: float) -> Odometry:
    """Wheel angles after the base drove ``forward_m`` turning by ``turn_rad``, from (0, 0)."""
    half_turn = turn_rad * ROBOT.wheel_separation_m / 2
    return Odometry(
        (forward_m - half_turn) / ROBOT.wheel_radius_m,
        (forward_m + half_turn) / ROBOT.wheel_radius_m,
    )


def test_memory_keeps_every_point_it_saw_as_the_base_moves():
    """A wall of returns seen once, then 200 small steps along an arc with nothing new seen:
    every point is still remembered, where the wheels say it is. (Thinned in the moving robot
    frame, as the memory first was, each step lumped neighbours into one cell, and what the
    camera had seen wore away: a sphere's side seen from afar was gone by the time the robot
    reached it, room 6 of seed 83, fixed criterion.)"""
    cell = 0.05
    ys = np.arange(-0.5, 0.5, cell) + cell / 2
    wall = np.column_stack([np.full(ys.size, 1.5), ys])
    memory = remember(PointMemory(), wall, 0.0, Odometry(0, 0), ROBOT, 5.0, cell, 4000)
    expected = [tuple(p) for p in wall]
    step_m, step_rad = 0.004, 0.006
    for i in range(1, 201):
        wheels = wheels_after(step_m * i, step_rad * i)
        memory = remember(memory, np.empty((0, 2)), 0.01 * i, wheels, ROBOT, 5.0, cell, 4000)
        expected = [move_point(p, step_m, step_rad) for p in expected]
    recalled = recall_points(memory, 2.0, 5.0)
    assert len(recalled) == len(wall)
    assert recalled == pytest.approx(np.array(expected), abs=1e-9)


def test_memory_is_bounded_and_thinned():
    rng = np.random.default_rng(0)
    memory = PointMemory()
    for i in range(20):
        seen = rng.uniform(-3.0, 3.0, (5000, 2))
        memory = remember(memory, seen, 0.1 * i, Odometry(0, 0), ROBOT, 3.0, 0.05, 4000)
        assert len(memory.points) <= 4000
    cells = np.floor(memory.points / 0.05).astype(int)
    assert len(np.unique(cells, axis=0)) == len(cells)  # one point a cell
    assert memory.seen_s.min() >= 0.1 * 19 - 1e-9 or len(memory.points) == 4000
