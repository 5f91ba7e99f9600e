"""Table tops from their legs: what the laser, 0.10 m above the floor, shows of a table or a
chair is its legs, thin posts standing clear of what lies behind them; the top (or the seat)
spans them. So between each two posts near enough to hold up one top, that top's edge (what
lies within the overhang of the segment between them) is added to the scan as returns, as the
depth scan's are (depth.py), and the spiral centre, the guard and the way checks treat the top
as solid. It answers a table the camera never saw (the head looks at the tag; the depth's
minimum range is 0.8 m). A remedy of the default profile; pure numpy, no I/O.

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
    neighbour; nor is a cluster within ``leg_dropout_beams`` of the scan's first or last beam:
    what lies beyond the field of view is unseen, not open (a box's side cut by it looks like a
    leg, and a top from it to a real leg 1.3 m away walls off the way between them)."""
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
    # within a dropout of the scan's first or last beam: cut by the field of view's edge
    cut = (beams[starts] <= p.leg_dropout_beams) | (beams[ends] >= r.size - 1 - p.leg_dropout_beams)
    post = (
        (width <= p.leg_max_width_m)
        & (before - kept[starts] >= jump)
        & (after - kept[ends] >= jump)
        & ~cut
    )
    return [
        np.column_stack([x[s : e + 1], y[s : e + 1]])
        for s, e in zip(starts[post], ends[post], strict=True)
    ]


def post_pairs(
    posts: list[np.ndarray], link_m: float
) -> list[tuple[np.ndarray, np.ndarray, float]]:
    """Each pair of posts whose centres (their points' mean) lie within ``link_m``, as the two
    centres (2,) and the larger half-width: the legs along one edge of a top (or of pieces
    that stand too close to pass between). Pairs, not groups: a room's furniture chains into
    one group across metres, and one hull of it would fill the room."""
    if len(posts) < 2:
        return []
    centres = np.array([points.mean(axis=0) for points in posts])
    half = np.array([np.ptp(points, axis=0).max() / 2 for points in posts])
    gap = np.hypot(*(centres[:, None, :] - centres[None, :, :]).transpose(2, 0, 1))
    near_i, near_j = np.triu(gap <= link_m, k=1).nonzero()
    return [
        (centres[i], centres[j], float(max(half[i], half[j])))
        for i, j in zip(near_i, near_j, strict=True)
    ]


def edge_outline(a: np.ndarray, b: np.ndarray, radius_m: float, step_m: float) -> np.ndarray:
    """Points (n, 2) at most ``step_m`` apart, in order round the stadium of ``radius_m`` about
    the segment a–b (the set of points within ``radius_m`` of it): one side, the arc round b,
    the other side back, the arc round a."""
    d = b - a
    length = float(np.hypot(*d))
    u = d / length
    normal = np.array([u[1], -u[0]])  # u turned a quarter clockwise
    t = np.arange(0.0, length, step_m)[:, None]
    arc = np.linspace(0.0, math.pi, math.ceil(math.pi * radius_m / step_m) + 1)[:, None]
    base = math.atan2(normal[1], normal[0])
    round_b = b + radius_m * np.hstack([np.cos(base + arc), np.sin(base + arc)])
    round_a = a + radius_m * np.hstack([np.cos(base + math.pi + arc), np.sin(base + math.pi + arc)])
    return np.vstack(
        [a + t * u + radius_m * normal, round_b, b - t * u - radius_m * normal, round_a]
    )


def leg_top_points(
    ranges: np.ndarray,
    angle_min: float,
    angle_increment: float,
    laser_x_m: float,
    footprint_radius_m: float,
    p: LaserParams,
) -> np.ndarray:
    """The returns (n, 2, robot frame) of the tops' edges over the scan's pairs of posts: the
    stadium about each pair's centres whose radius is the posts' half-width plus
    ``leg_top_margin_m``, sampled every ``leg_top_step_m`` or finer, so that no beam passes
    between two returns (half a beam's spacing at the outline's nearest). The four legs of a
    table seen make its outline; the top's inside is behind it. An edge that reaches into the
    robot's footprint is left out: the robot cannot stand under a top as high as it is tall,
    so such posts are of different pieces, with the robot between."""
    posts = isolated_posts(ranges, angle_min, angle_increment, laser_x_m, p)
    centre, laser = np.zeros(2), np.array([laser_x_m, 0.0])
    outlines = []
    for a, b, half in post_pairs(posts, p.leg_link_m):
        radius = half + p.leg_top_margin_m
        if _distance_to_segment(centre, a, b) < footprint_radius_m + radius:
            continue
        nearest = _distance_to_segment(laser, a, b) - radius
        step = min(p.leg_top_step_m, max(nearest, footprint_radius_m) * angle_increment / 2)
        outlines.append(edge_outline(a, b, radius, step))
    return np.concatenate(outlines) if outlines else np.empty((0, 2))


def _distance_to_segment(point: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    """Distance (m) from ``point`` to the segment a–b."""
    d = b - a
    t = min(max(float(np.dot(point - a, d) / np.dot(d, d)), 0.0), 1.0)
    return float(np.hypot(*(a + t * d - point)))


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
