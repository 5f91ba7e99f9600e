"""What the laser cannot see, from the head camera's depth image: table tops and other overhangs
as returns of a virtual scan in the laser's frame, in the manner of ROS' depthimage_to_laserscan
and pointcloud_to_laserscan, and an odometry-carried memory of them (the head looks at the tag,
not always where the base goes). A remedy of the default profile; pure numpy, no I/O.

Frames: the robot (base) frame has its origin on the floor below the base centre, x forward,
y left, z up (m). The camera is level (tilt fixed at 0) on the pan axis, ``head_delta_m`` ahead
of the centre and ``camera_z_m`` above the floor (``common/robot.toml``); panned by θ_p (rad,
anticlockwise). A depth image holds z-depth (m, along the optical axis, as REP 118 and MuJoCo's
depth buffer), NaN or 0 where there is no return; pixels in OpenCV's convention.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from common.odometry import Odometry, advance_pose, base_motion
from common.robot import Robot
from services.laser_processing.processing import LaserParams

CELL_KEY_BITS = 32  # a cell's x index in the key's high bits, its y in the low ones


@dataclass(frozen=True)
class CameraMount:
    """Where the depth camera looks from, and its pinhole intrinsics (px)."""

    f_px: float
    cx_px: float
    cy_px: float
    delta_m: float  # the pan axis ahead of the base centre
    z_m: float  # the optical centre above the floor

    @classmethod
    def of(cls, robot: Robot) -> CameraMount:
        return cls(
            robot.camera_f_px,
            robot.camera_cx_px,
            robot.camera_cy_px,
            robot.head_delta_m,
            robot.camera_z_m,
        )


@dataclass(frozen=True)
class LaserGeometry:
    """The laser whose beams the virtual scan fills: ``x_m`` ahead of the base centre."""

    x_m: float
    angle_min: float
    angle_increment: float
    beams: int

    @classmethod
    def of(cls, robot: Robot) -> LaserGeometry:
        return cls(
            robot.laser_x_m,
            robot.laser_angle_min_rad,
            robot.laser_angle_increment_rad,
            robot.laser_beams,
        )


def depth_points(
    depth_m: np.ndarray,
    pan_rad: float,
    mount: CameraMount,
    min_z_m: float,
    max_z_m: float,
    stride_px: int = 1,
) -> np.ndarray:
    """The (N, 2) points (x, y in the base frame, m) of the returns of ``depth_m`` (H, W) whose
    height lies within (``min_z_m``, ``max_z_m``): above the floor margin and below the robot's
    top, what the robot's body would hit. Every ``stride_px``-th row and column."""
    depth = np.asarray(depth_m, dtype=np.float32)[::stride_px, ::stride_px]
    rows = np.arange(0, depth_m.shape[0], stride_px, dtype=np.float32)
    cols = np.arange(0, depth_m.shape[1], stride_px, dtype=np.float32)
    valid = np.isfinite(depth) & (depth > 0)
    # height of each return: the camera's, less the pixel row's drop below the optical axis
    up = (mount.cy_px - rows)[:, None] / mount.f_px * depth
    height = mount.z_m + up
    keep = valid & (height > min_z_m) & (height < max_z_m)
    r, c = keep.nonzero()
    forward = depth[r, c]
    left = (mount.cx_px - cols[c]) / mount.f_px * forward
    cos_p, sin_p = math.cos(pan_rad), math.sin(pan_rad)
    x = mount.delta_m + forward * cos_p - left * sin_p
    y = forward * sin_p + left * cos_p
    return np.column_stack([x, y]).astype(np.float64)


def virtual_scan(points: np.ndarray, laser: LaserGeometry, range_max_m: float) -> np.ndarray:
    """Ranges (m, float64, one per beam of ``laser``) of ``points`` (N, 2, base frame) seen from
    the laser: the nearest point per beam, inf where none (or beyond ``range_max_m``). Points
    outside the beams' angles are left out."""
    ranges = np.full(laser.beams, np.inf)
    if len(points) == 0:
        return ranges
    dx = points[:, 0] - laser.x_m
    dy = points[:, 1]
    r = np.hypot(dx, dy)
    beam = np.rint((np.arctan2(dy, dx) - laser.angle_min) / laser.angle_increment).astype(np.intp)
    inside = (beam >= 0) & (beam < laser.beams) & (r < range_max_m)
    np.minimum.at(ranges, beam[inside], r[inside])
    return ranges


def fuse(laser_ranges: np.ndarray, depth_ranges: np.ndarray) -> np.ndarray:
    """The nearer return per beam of the laser and the depth scan (float32, as a LaserScan)."""
    return np.fmin(np.asarray(laser_ranges, np.float32), depth_ranges.astype(np.float32))


@dataclass(frozen=True)
class PointMemory:
    """Returns kept as the base moves (the depth's, and the leg tops' of leg_tops.py), in the
    manner of a costmap in the odometry frame: ``points`` (N, 2, m) fixed in the frame of the
    base where the memory began, ``pose`` the base's (x, y, yaw) in it as the wheels' odometry
    integrates it, each point with the time it was seen (``seen_s``), up to a bound. Thinned in
    that fixed frame, a point stays in its cell however the base moves: thinning the points in
    the moving robot frame lumps neighbours into one cell at each step, and a memory kept so
    wore away what it had seen within a second or two."""

    points: np.ndarray = field(default_factory=lambda: np.empty((0, 2)))
    seen_s: np.ndarray = field(default_factory=lambda: np.empty(0))
    odometry: Odometry | None = None
    pose: tuple[float, float, float] = (0.0, 0.0, 0.0)


def to_memory_frame(points: np.ndarray, pose: tuple[float, float, float]) -> np.ndarray:
    """Robot-frame ``points`` (N, 2) in the memory's fixed frame, the base at ``pose``."""
    x, y, yaw = pose
    c, s = math.cos(yaw), math.sin(yaw)
    return np.column_stack(
        [x + c * points[:, 0] - s * points[:, 1], y + s * points[:, 0] + c * points[:, 1]]
    )


def to_robot_frame(points: np.ndarray, pose: tuple[float, float, float]) -> np.ndarray:
    """The memory's fixed-frame ``points`` (N, 2) in the robot frame, the base at ``pose``."""
    x, y, yaw = pose
    c, s = math.cos(yaw), math.sin(yaw)
    dx, dy = points[:, 0] - x, points[:, 1] - y
    return np.column_stack([c * dx + s * dy, -s * dx + c * dy])


def thin(points: np.ndarray, seen_s: np.ndarray, cell_m: float) -> tuple[np.ndarray, np.ndarray]:
    """One point per ``cell_m`` square, the first of each (the memory keeps its points newest
    first, so the newest), the order kept: the memory's bound over space, whatever the camera's
    rate. One sort of 1-D cell keys."""
    if len(points) == 0:
        return points, seen_s
    cells = np.floor(points / cell_m).astype(np.int64)
    keys = (cells[:, 0] << CELL_KEY_BITS) + cells[:, 1]
    _, first = np.unique(keys, return_index=True)
    keep = np.sort(first)
    return points[keep], seen_s[keep]


def move_memory(memory: PointMemory, odometry: Odometry | None, robot: Robot) -> PointMemory:
    """``memory`` with the base moved to the wheel angles ``odometry`` (unchanged without a
    reading): its pose advances, its points stay where they are."""
    if odometry is None or memory.odometry is None:
        return replace(memory, odometry=odometry or memory.odometry)
    forward, turn = base_motion(memory.odometry, odometry, robot)
    return replace(memory, odometry=odometry, pose=advance_pose(memory.pose, forward, turn))


def remember(
    memory: PointMemory,
    seen: np.ndarray,
    t_s: float,
    odometry: Odometry | None,
    robot: Robot,
    memory_s: float,
    cell_m: float,
    max_points: int,
) -> PointMemory:
    """``memory`` moved to ``odometry``, with ``seen`` (N, 2, the current robot frame) added at
    ``t_s`` (s), points older than ``memory_s`` forgotten, one per ``cell_m`` (of the fixed
    frame) kept, and at most ``max_points`` (the newest). The points stay newest first (``t_s``
    is the latest time)."""
    moved = move_memory(memory, odometry, robot)
    seen_fixed = to_memory_frame(np.asarray(seen, float).reshape(-1, 2), moved.pose)
    points = np.concatenate([seen_fixed, moved.points])
    seen_s = np.concatenate([np.full(len(seen_fixed), t_s), moved.seen_s])
    fresh = seen_s > t_s - memory_s
    points, seen_s = thin(points[fresh], seen_s[fresh], cell_m)
    return replace(moved, points=points[:max_points], seen_s=seen_s[:max_points])


def recall_points(memory: PointMemory, t_s: float, memory_s: float) -> np.ndarray:
    """The remembered points (N, 2, the robot frame) not older than ``memory_s`` at ``t_s``."""
    return to_robot_frame(memory.points[memory.seen_s > t_s - memory_s], memory.pose)


def fold_depth(
    memory: PointMemory,
    depth_m: np.ndarray | None,
    pan_rad: float,
    t_s: float,
    odometry: Odometry | None,
    robot: Robot,
    p: LaserParams,
) -> tuple[PointMemory, np.ndarray]:
    """One scan's step of the depth fusion: ``memory`` carried to ``odometry`` with the returns
    of ``depth_m`` (None: no new image) added at ``t_s``, and the returns (N, 2) in use now."""
    seen = np.empty((0, 2))
    if depth_m is not None:
        band = (p.depth_height_margin_m, robot.body_height_m + p.depth_height_margin_m)
        seen = depth_points(depth_m, pan_rad, CameraMount.of(robot), *band, p.depth_stride_px)
    memory = remember(
        memory,
        seen,
        t_s,
        odometry,
        robot,
        p.depth_memory_s,
        p.depth_memory_cell_m,
        p.depth_memory_max_points,
    )
    return memory, recall_points(memory, t_s, p.depth_memory_s)


def fused_ranges(
    laser_ranges: np.ndarray, points: np.ndarray, robot: Robot, range_max_m: float
) -> np.ndarray:
    """The scan's ranges with the depth returns ``points`` fused in (as they are without)."""
    if len(points) == 0:
        return laser_ranges
    return fuse(laser_ranges, virtual_scan(points, LaserGeometry.of(robot), range_max_m))
