"""Synthetic laser scans by exact ray–shape intersection, in the laser's plane (2-D, world frame,
x forward, y left, metres), for the laser of ``common/robot.toml``.

Shapes are segments (walls, polylines, boxes as 4 segments) and circles (cylinders, a sphere's
cross-section at the laser's height). A beam's range is its nearest hit; beyond the laser's
``range_max`` (or with no hit) it is inf, as the sim reports it.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np

from common.robot import Robot, load_robot

XY = tuple[float, float]


@dataclass(frozen=True)
class Segment:
    a: XY
    b: XY


@dataclass(frozen=True)
class Circle:
    center: XY
    radius: float


Shape = Segment | Circle


@dataclass(frozen=True)
class Laser:
    """Where the laser sits on the robot (``x_m`` ahead of the base centre) and its beams."""

    x_m: float
    angle_min: float
    angle_increment: float
    beams: int
    range_max: float

    @classmethod
    def of(cls, robot: Robot | None = None) -> Laser:
        robot = robot or load_robot()
        return cls(
            robot.laser_x_m,
            robot.laser_angle_min_rad,
            robot.laser_angle_increment_rad,
            robot.laser_beams,
            robot.laser_range_max_m,
        )

    @property
    def angles(self) -> np.ndarray:
        """Beam angles (rad) in the laser frame, computed as the seed does."""
        return np.arange(self.beams) * self.angle_increment + self.angle_min


def polyline(points: Sequence[XY], closed: bool = False) -> list[Segment]:
    ends = [*points, points[0]] if closed else list(points)
    return [Segment(tuple(a), tuple(b)) for a, b in itertools.pairwise(ends)]


def box(center: XY, size: XY, yaw_deg: float = 0.0) -> list[Segment]:
    """The outline of a box of full extents ``size`` (x, y before the yaw) at ``center``."""
    c, s = math.cos(math.radians(yaw_deg)), math.sin(math.radians(yaw_deg))
    hx, hy = size[0] / 2, size[1] / 2
    corners = [
        (center[0] + c * dx - s * dy, center[1] + s * dx + c * dy)
        for dx, dy in ((hx, hy), (-hx, hy), (-hx, -hy), (hx, -hy))
    ]
    return polyline(corners, closed=True)


def box_corners(center: XY, size: XY, yaw_deg: float = 0.0) -> np.ndarray:
    return np.array([seg.a for seg in box(center, size, yaw_deg)])


def sphere_section(center: XY, radius: float, z_center: float, z_plane: float) -> Circle:
    """The circle a sphere cuts in the horizontal plane at ``z_plane`` (the laser's height)."""
    half_chord = radius**2 - (z_plane - z_center) ** 2
    if half_chord <= 0:
        raise ValueError("the sphere does not reach the laser's plane")
    return Circle(center, math.sqrt(half_chord))


def table_legs(center: XY, size: XY, leg_radius: float) -> list[Circle]:
    """The legs a laser below the top sees: 4 circles at the corners of ``size`` (x, y)."""
    hx, hy = size[0] / 2, size[1] / 2
    return [
        Circle((center[0] + dx, center[1] + dy), leg_radius) for dx in (-hx, hx) for dy in (-hy, hy)
    ]


def _cross(ax: np.ndarray, ay: np.ndarray, bx: np.ndarray, by: np.ndarray) -> np.ndarray:
    return ax * by - ay * bx


def ray_hits(origin: np.ndarray, ux: np.ndarray, uy: np.ndarray, shape: Shape) -> np.ndarray:
    """Distance along each unit ray (ux, uy) from ``origin`` to ``shape``; inf where it misses."""
    ox, oy = origin
    if isinstance(shape, Segment):
        ex, ey = shape.b[0] - shape.a[0], shape.b[1] - shape.a[1]
        wx, wy = shape.a[0] - ox, shape.a[1] - oy
        den = _cross(ux, uy, ex, ey)
        with np.errstate(divide="ignore", invalid="ignore"):
            t = _cross(wx, wy, ex, ey) / den
            s = _cross(wx, wy, ux, uy) / den
        hit = (den != 0) & (t > 0) & (s >= 0) & (s <= 1)
        return np.where(hit, t, np.inf)
    wx, wy = ox - shape.center[0], oy - shape.center[1]
    b = wx * ux + wy * uy
    disc = b * b - (wx * wx + wy * wy - shape.radius**2)
    root = np.sqrt(np.maximum(disc, 0.0))
    near, far = -b - root, -b + root
    t = np.where(near > 0, near, np.where(far > 0, far, np.inf))
    return np.where(disc >= 0, t, np.inf)


def flatten(shapes: Iterable[Shape | Iterable[Shape]]) -> list[Shape]:
    out: list[Shape] = []
    for item in shapes:
        out.extend([item] if isinstance(item, Segment | Circle) else item)
    return out


def scan(
    shapes: Iterable[Shape | Iterable[Shape]],
    pose: tuple[float, float, float] = (0.0, 0.0, 0.0),
    laser: Laser | None = None,
) -> np.ndarray:
    """Ranges (m, float64) of the robot's laser at ``pose`` = (x, y, yaw rad) of the base
    centre; inf beyond ``range_max`` or with no hit."""
    laser = laser or Laser.of()
    x, y, yaw = pose
    origin = np.array([x + laser.x_m * math.cos(yaw), y + laser.x_m * math.sin(yaw)])
    heading = laser.angles + yaw
    ux, uy = np.cos(heading), np.sin(heading)
    ranges = np.full(laser.beams, np.inf)
    for shape in flatten(shapes):
        ranges = np.minimum(ranges, ray_hits(origin, ux, uy, shape))
    ranges[ranges > laser.range_max] = np.inf
    return ranges


def nearest_on_segment(point: XY, seg: Segment) -> np.ndarray:
    """The point of ``seg`` nearest ``point``."""
    a, b, p = np.asarray(seg.a, float), np.asarray(seg.b, float), np.asarray(point, float)
    e = b - a
    t = np.clip(np.dot(p - a, e) / np.dot(e, e), 0.0, 1.0)
    return a + t * e


def distance_to_segment(point: XY, a: XY, b: XY) -> float:
    return float(np.linalg.norm(nearest_on_segment(point, Segment(a, b)) - np.asarray(point)))
