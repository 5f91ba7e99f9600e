"""Table tops from their legs: what the laser, 0.10 m above the floor, shows of a table or a
chair is its legs, thin posts standing clear of what lies behind them; the top (or the seat)
spans them. So between each two posts near enough to hold up one top, that top's edge (the
pair's hull grown by the overhang) is added to the scan as returns, as the depth scan's are
(depth.py), and the spiral centre, the guard and the way checks treat the top as solid. It
answers a table the camera never saw (the head looks at the tag; the depth's minimum range is
0.8 m). A remedy of the default profile; pure numpy, no I/O.

Frames: the robot frame (x forward, y left, m) with the laser ``laser_x_m`` ahead of the centre,
as processing.py.
"""

from __future__ import annotations

import math

import numpy as np

from common.odometry import Odometry
from common.robot import Robot
from services.laser_processing.depth import PointMemory, recall_points, remember
from services.laser_processing.processing import (
    LaserParams,
    kept_beams,
    segment_starts,
)


def isolated_posts(
    ranges: np.ndarray,
    angle_min: float,
    angle_increment: float,
    laser_x_m: float,
    p: LaserParams,
) -> list[np.ndarray]:
    """The points (each (n, 2), robot frame) of every post of the scan: a cluster no wider than
    ``leg_max_width_m`` (the diagonal of its points' bounding box) whose neighbouring kept beams,
    on both sides, lie at least ``cluster_jump_m`` further away (or none is kept there). Here a
    cluster ends where the range jumps or where more than ``leg_dropout_beams`` beams in a row
    were dropped: a leg with a beam dropped across it stays one post, a neighbour across such a
    short dropout is still its neighbour, and one across a longer run of no returns (open space
    behind the leg) counts as far. A wall is no post whatever its dropouts (its pieces' neighbours
    lie at its own range); a piece of an object peeking out beside a nearer one has a nearer
    neighbour."""
    r = np.asarray(ranges, dtype=np.float64)
    beams = kept_beams(r, p)
    if beams.size == 0:
        return []
    kept = r[beams]
    jump = p.cluster_jump_m
    adjacent = beams[1:] - beams[:-1] <= p.leg_dropout_beams + 1
    breaks = (np.abs(kept[1:] - kept[:-1]) >= jump) | ~adjacent
    labels = np.zeros(kept.size, dtype=np.intp)
    np.cumsum(breaks, out=labels[1:])
    theta = beams * angle_increment + angle_min
    x = kept * np.cos(theta) + laser_x_m
    y = kept * np.sin(theta)
    starts = segment_starts(labels)
    ends = np.append(starts[1:], labels.size) - 1
    width = np.hypot(
        np.maximum.reduceat(x, starts) - np.minimum.reduceat(x, starts),
        np.maximum.reduceat(y, starts) - np.minimum.reduceat(y, starts),
    )
    # the kept beam before each cluster and after it, where it is a neighbour (else: far)
    before = np.full(starts.size, np.inf)
    near_before = adjacent[starts[1:] - 1]
    before[1:][near_before] = kept[starts[1:] - 1][near_before]
    after = np.full(starts.size, np.inf)
    near_after = adjacent[ends[:-1]]
    after[:-1][near_after] = kept[ends[:-1] + 1][near_after]
    post = (
        (width <= p.leg_max_width_m)
        & (before - kept[starts] >= jump)
        & (after - kept[ends] >= jump)
    )
    return [
        np.column_stack([x[s : e + 1], y[s : e + 1]])
        for s, e in zip(starts[post], ends[post], strict=True)
    ]


def post_pairs(posts: list[np.ndarray], link_m: float) -> list[np.ndarray]:
    """The points of each pair of posts whose centres lie within ``link_m``: the legs along
    one edge of a top (or of pieces that stand too close to pass between). Pairs, not groups:
    a room's furniture chains into one group across metres, and one hull of it would fill
    the room."""
    if len(posts) < 2:
        return []
    centres = np.array([points.mean(axis=0) for points in posts])
    gap = np.hypot(*(centres[:, None, :] - centres[None, :, :]).transpose(2, 0, 1))
    near_i, near_j = np.triu(gap <= link_m, k=1).nonzero()
    return [np.concatenate([posts[i], posts[j]]) for i, j in zip(near_i, near_j, strict=True)]


def convex_hull(points: np.ndarray) -> np.ndarray:
    """The vertices (k, 2) of the convex hull of ``points`` (n, 2), anticlockwise, collinear
    points left out (Andrew's monotone chain); two vertices for points on one line."""
    unique = np.unique(points, axis=0)  # sorted by x, then y
    if len(unique) < 3:
        return unique

    def cross(o: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
        return float((a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0]))

    def chain(ordered: np.ndarray) -> list[np.ndarray]:
        kept: list[np.ndarray] = []
        for point in ordered:
            while len(kept) >= 2 and cross(kept[-2], kept[-1], point) <= 0:
                kept.pop()
            kept.append(point)
        return kept

    lower, upper = chain(unique), chain(unique[::-1])
    return np.array(lower[:-1] + upper[:-1])


def grown_outline(hull: np.ndarray, margin_m: float, step_m: float) -> np.ndarray:
    """Points (n, 2) at most ``step_m`` apart, in order round the outline of the anticlockwise
    ``hull`` grown by ``margin_m`` (its Minkowski sum with a disc): at each vertex an arc
    between its edges' normals, then the edge leaving it moved out along its normal. Two
    vertices give a stadium."""
    if len(hull) < 2:
        return np.empty((0, 2))
    edges = np.roll(hull, -1, axis=0) - hull
    lengths = np.hypot(edges[:, 0], edges[:, 1])
    normals = np.column_stack([edges[:, 1], -edges[:, 0]]) / lengths[:, None]  # outward
    headings = np.arctan2(normals[:, 1], normals[:, 0])
    pieces = []
    for i, vertex in enumerate(hull):
        arriving, leaving = headings[i - 1], headings[i]
        turn = (leaving - arriving) % (2 * math.pi)
        angles = arriving + np.linspace(0.0, turn, math.ceil(turn * margin_m / step_m) + 1)
        pieces.append(vertex + margin_m * np.column_stack([np.cos(angles), np.sin(angles)]))
        t = np.arange(0.0, lengths[i], step_m)[:, None] / lengths[i]
        pieces.append(vertex + t * edges[i] + margin_m * normals[i])
    return np.concatenate(pieces)


def leg_top_points(
    ranges: np.ndarray,
    angle_min: float,
    angle_increment: float,
    laser_x_m: float,
    footprint_radius_m: float,
    p: LaserParams,
) -> np.ndarray:
    """The returns (n, 2, robot frame) of the tops' edges over the scan's pairs of posts: each
    pair's hull grown by ``leg_top_margin_m``, sampled every ``leg_top_step_m`` or finer, so
    that no beam passes between two returns (half a beam's spacing at the outline's nearest).
    The four legs of a table seen make its outline; the top's inside is behind it. An edge
    that reaches into the robot's footprint is left out: the robot cannot stand under a top
    as high as it is tall, so such posts are of different pieces, with the robot between."""
    posts = isolated_posts(ranges, angle_min, angle_increment, laser_x_m, p)
    outlines = []
    for points in post_pairs(posts, p.leg_link_m):
        hull = convex_hull(points)
        if _reaches(hull, footprint_radius_m + p.leg_top_margin_m):
            continue
        nearest = np.hypot(points[:, 0] - laser_x_m, points[:, 1]).min() - p.leg_top_margin_m
        step = min(p.leg_top_step_m, max(nearest, footprint_radius_m) * angle_increment / 2)
        outlines.append(grown_outline(hull, p.leg_top_margin_m, step))
    return np.concatenate(outlines) if outlines else np.empty((0, 2))


def _reaches(hull: np.ndarray, distance_m: float) -> bool:
    """Whether the convex polygon (or segment) ``hull`` comes within ``distance_m`` of the
    origin, the robot's centre: inside it, or near one of its edges."""
    if len(hull) >= 3:
        edges = np.roll(hull, -1, axis=0) - hull
        inside = edges[:, 0] * -hull[:, 1] - edges[:, 1] * -hull[:, 0] >= 0  # left of each edge
        if bool(inside.all()):
            return True
    a, b = hull, np.roll(hull, -1, axis=0)
    ab = b - a
    t = np.clip(-(a * ab).sum(axis=1) / np.maximum((ab * ab).sum(axis=1), 1e-12), 0.0, 1.0)
    nearest = a + t[:, None] * ab
    return bool(np.hypot(nearest[:, 0], nearest[:, 1]).min() < distance_m)


def fold_leg_tops(
    memory: PointMemory,
    ranges: np.ndarray,
    angle_min: float,
    angle_increment: float,
    t_s: float,
    odometry: Odometry | None,
    robot: Robot,
    p: LaserParams,
) -> tuple[PointMemory, np.ndarray, np.ndarray]:
    """One scan's step of the leg tops: the tops' edges over this scan's pairs of posts, and
    ``memory`` of earlier ones carried to ``odometry`` with these added at ``t_s``: a table
    beside the robot has a leg behind the laser's field of view, and the edge to it must not
    vanish as the robot turns along it. Gives the memory, this scan's edges (n, 2) and the
    remembered ones in use (m, 2; one per ``leg_top_memory_cell_m`` square)."""
    now = leg_top_points(
        ranges, angle_min, angle_increment, robot.laser_x_m, robot.footprint_radius_m, p
    )
    memory = remember(
        memory,
        now,
        t_s,
        odometry,
        robot,
        p.leg_top_memory_s,
        p.leg_top_memory_cell_m,
        p.leg_top_memory_max_points,
    )
    return memory, now, recall_points(memory, t_s, p.leg_top_memory_s)
