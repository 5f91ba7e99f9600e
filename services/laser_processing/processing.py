"""Laser processing (thesis §3.1, App. B ``LASER_PROCESSING``; docs/design.md#laser-processing):
the spiral centre O_s on the nearest obstacle of one 2-D scan. Pure numpy functions of the
ranges, no I/O.

Frames: the robot frame has its origin at the base centre, x forward, y left, in metres. The
laser sits ``laser_x_m`` ahead of the centre (``common/robot.toml``), facing forward; beam ``i``
points at ``angle_min + i·angle_increment`` (rad).

Where the seed code (App. B) is ambiguous or wrong, these choices hold, and the oracle in
``tests/laser_processing/seed_port.py`` makes the same ones:

- Clusters split where consecutive *kept* ranges jump (step 2) and, with
  ``split_at_dropouts`` (the default), also where one or more beams were dropped between two
  kept ones. The seed compares each kept beam with the raw beam before it, which may be a
  dropped one: it splits after every inf, too far or negative beam (after a too near one unless
  within the jump), never after a NaN, so its clusters depend on how the driver encodes "no
  return". Splitting at every dropout keeps the seed's split after an inf without that
  dependence; without it, two objects at similar ranges with nothing between them are one
  obstacle whose O_s can lie in the empty gap. Merging (step 4) rejoins the pieces that lie
  nearer than ``merge_distance_m``, as those of one object cut by a dropout do.
- Merging visits every pair of clusters once and is transitive (connected components). The
  seed's loop pairs each cluster with itself (harmless) and is right only when the ids start at
  1, as they do when a dropped beam precedes the first kept one; from 0 its lists are off by
  one (IndexError with 3 clusters or more, no merge with 2). It then relabels pair by pair in
  reverse order, which loses links: after (2, 3) relabels 3 as 2, (1, 3) finds no 3 left.
- The nearest obstacle is every point with its merged label. The seed keeps one run of
  consecutive indices, which after merging non-adjacent clusters holds other obstacles' points.
- Ties as in the seed: the nearest obstacle is the one holding the *last* point at the smallest
  distance (its ``==`` scan), O_c the *first* such point of it (its ``<`` scan), O_p an inside
  projection only if strictly nearer than O_c, O_s the first nearest of O_c, O_b, O_p.
- O_p leaves out only P_i == O_c; the seed leaves out every P_i with O_c's x coordinate.
- O_c is searched from +inf; the seed starts from ``msg.range_max``, which a point up to
  ``laser_x_m`` beyond it (in the robot frame) defeats, and then returns the first point.
- The count is the number of obstacles after merging (step 7); the seed publishes the
  number of range jumps.
- O_s is never inside the robot's footprint: of O_c, O_b and O_p, only those at least
  ``footprint_radius_m`` from the centre compete (O_c, a real return, always does). O_b and O_p
  are built points: between the posts of a merged pair the segments O_c–P_i closing the gap
  (the thesis' virtual closure, Fig. 12) pass through the robot, and so can the barycentre of
  both posts; a centre there made the spiral law divide by d ≈ 0.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated

import numpy as np
import numpy.typing as npt

from common import params
from common.params import (
    Degrees,
    NonNegative,
    NonNegativeInt,
    OneOf,
    ParamError,
    Positive,
    PositiveInt,
)
from common.robot import load_robot

PARAMS_FILE = Path(__file__).with_name("params.toml")
BARYCENTRES = ("local", "all")
MARKER_NAMES = ("oc", "ob", "op", "os")
# Bounding boxes only pre-filter the merge test: widen them so rounding never drops a pair.
_BOX_SLACK = 1e-9
CHUNK_POINTS = 16  # consecutive points under one bounding box in that pre-filter
# Above this many clusters the merge runs on a grid instead (_merge_on_grid): the bounding
# boxes' k × k tests and the point pairs they let through cost more by then (a scan of
# alternating returns makes every beam a cluster).
GRID_MERGE_CLUSTERS = 64
# The cells whose points can be nearer than the merge distance to a cell's, half of them (each
# pair of cells once): within two cells along x and y, cells being half the distance wide.
_NEIGHBOUR_CELLS = tuple(
    (dx, dy) for dx in range(-2, 3) for dy in range(-2, 3) if (dx, dy) > (0, 0)
)

Point = tuple[float, float]


@dataclass(frozen=True)
class LaserParams:
    """See ``params.toml``."""

    range_min_valid_m: NonNegative
    range_max_valid_m: Positive
    cluster_jump_m: Positive
    split_at_dropouts: bool
    merge_distance_m: NonNegative
    barycentre_radius_m: Positive
    barycentre: Annotated[str, OneOf(BARYCENTRES)]
    memory_s: NonNegative
    memory_fov_margin_deg: Degrees
    memory_max_beyond_deg: Degrees
    memory_nearer_than_seen: bool
    side_hold_m: NonNegative
    side_hold_in_place_m: NonNegative
    depth_fusion: bool
    depth_height_margin_m: Positive
    depth_stride_px: PositiveInt
    depth_memory_s: NonNegative
    depth_memory_cell_m: Positive
    depth_memory_max_points: PositiveInt
    leg_tops: bool
    leg_max_width_m: Positive
    leg_dropout_beams: NonNegativeInt
    leg_link_m: Positive
    leg_top_margin_m: NonNegative
    leg_top_step_m: Positive
    leg_top_memory_s: NonNegative
    leg_top_memory_cell_m: Positive
    leg_top_memory_max_points: PositiveInt

    def check(self) -> None:
        if not self.range_min_valid_m < self.range_max_valid_m:
            raise ParamError(
                "parameters 'range_min_valid_m', 'range_max_valid_m': expected min < max, got "
                f"{self.range_min_valid_m!r}, {self.range_max_valid_m!r}"
            )


def load_params(overrides: Iterable[str] = (), profile: str = "default") -> LaserParams:
    return params.load(LaserParams, PARAMS_FILE, overrides, profile)


@functools.cache
def default_params() -> LaserParams:
    """The shipped defaults, read once."""
    return load_params()


@functools.cache
def default_laser_x_m() -> float:
    """``laser_x_m`` of ``robot.toml``, read once."""
    return load_robot().laser_x_m


@functools.cache
def default_footprint_radius_m() -> float:
    """``footprint_radius_m`` of ``robot.toml``, read once."""
    return load_robot().footprint_radius_m


@dataclass(frozen=True, eq=False)
class SpiralCenter:
    """The points of §3.1 in the robot frame, (x, y) in metres, each None with no obstacle:
    O_c the nearest point, O_b the barycentre, O_p the nearest projection, O_s the spiral
    centre. ``obstacle_points`` (N, 2) are the nearest obstacle's, in beam order."""

    oc: Point | None
    ob: Point | None
    op: Point | None
    os: Point | None
    n_obstacles: int
    obstacle_points: np.ndarray = field(repr=False)

    @property
    def distance(self) -> float:
        """d of O_s (m), NaN with no obstacle: ``NS/spiral/center``'s first value."""
        return math.hypot(*self.os) if self.os is not None else math.nan

    @property
    def angle(self) -> float:
        """θ of O_s (rad, anticlockwise from x), NaN with no obstacle: the second value."""
        return math.atan2(self.os[1], self.os[0]) if self.os is not None else math.nan

    @property
    def points(self) -> tuple[Point | None, Point | None, Point | None, Point | None]:
        """O_c, O_b, O_p, O_s, in the order of ``MARKER_NAMES``."""
        return self.oc, self.ob, self.op, self.os

    def markers(self) -> dict[str, Point | np.ndarray]:
        """What ``NS/viz/<name>`` shows (docs/design.md#processes-and-keys): for each of
        ``MARKER_NAMES`` its (x, y), NaN when absent, and under ``"obstacle"`` the obstacle's
        points (N, 2)."""
        out: dict[str, Point | np.ndarray] = {
            name: point if point is not None else (math.nan, math.nan)
            for name, point in zip(MARKER_NAMES, self.points, strict=True)
        }
        out["obstacle"] = self.obstacle_points
        return out


def _frozen(array: np.ndarray) -> np.ndarray:
    array.setflags(write=False)
    return array


def no_center() -> SpiralCenter:
    """No valid point: no centre and count 0 (§3.1 step 7)."""
    return SpiralCenter(None, None, None, None, 0, _frozen(np.empty((0, 2))))


def _ranges(ranges: npt.ArrayLike) -> np.ndarray:
    try:
        r = np.asarray(ranges, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"ranges: expected numbers ({exc})") from None
    if r.ndim != 1:
        raise ValueError(f"ranges: expected a 1-D array, got shape {r.shape}")
    return r


def _finite(name: str, value: float) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: expected a number, got {value!r}") from None
    if not math.isfinite(v):
        raise ValueError(f"{name}: expected a finite number, got {value!r}")
    return v


def blinded(ranges: np.ndarray, p: LaserParams) -> bool:
    """Whether every beam returned at or below ``range_min_valid`` (0 from a covered or failed
    laser): not "no obstacle" but no sight at all, which the node refuses rather than let the
    controllers drive on an empty picture."""
    return len(ranges) > 0 and bool(np.all(ranges <= p.range_min_valid_m))


def kept_beams(ranges: np.ndarray, p: LaserParams) -> np.ndarray:
    """Indices of the beams with ``range_min_valid < r < range_max_valid``, finite (step 1)."""
    keep = (ranges > p.range_min_valid_m) & (ranges < p.range_max_valid_m)
    if not (math.isfinite(p.range_min_valid_m) and math.isfinite(p.range_max_valid_m)):
        keep &= np.isfinite(ranges)  # finite bounds already drop NaN and inf
    return keep.nonzero()[0]


def cluster_labels(
    beams: np.ndarray, kept_ranges: np.ndarray, jump_m: float, split_at_dropouts: bool
) -> np.ndarray:
    """Cluster 0, 1 ... of each kept beam (``beams`` their indices in the scan, increasing): a
    new one where the range jumps by >= ``jump_m`` from the previous kept beam (step 2) and,
    with ``split_at_dropouts``, where beams were dropped between the two (index gap > 1)."""
    breaks = np.abs(kept_ranges[1:] - kept_ranges[:-1]) >= jump_m
    if split_at_dropouts:
        breaks |= beams[1:] - beams[:-1] > 1
    labels = np.zeros(kept_ranges.size, dtype=np.intp)
    np.cumsum(breaks, out=labels[1:])
    return labels


def segment_starts(labels: np.ndarray) -> np.ndarray:
    """Index of the first point of each run of equal labels."""
    starts = np.empty(labels.size, dtype=bool)
    starts[0] = True
    np.not_equal(labels[1:], labels[:-1], out=starts[1:])
    return starts.nonzero()[0]


def _components(adjacent: np.ndarray) -> np.ndarray:
    """For each node of a symmetric boolean adjacency matrix, the smallest node it connects to:
    a breadth-first search from each node not yet reached, in increasing order, one row
    operation per node (k × k element operations, k Python steps at most)."""
    k = adjacent.shape[0]
    root = np.full(k, -1, dtype=np.intp)
    for node in range(k):
        if root[node] >= 0:
            continue
        root[node] = node
        frontier = np.array([node])
        while frontier.size:
            frontier = (adjacent[frontier].any(axis=0) & (root < 0)).nonzero()[0]
            root[frontier] = node
    return root


def _closest_d2(
    x: np.ndarray,
    y: np.ndarray,
    a: np.ndarray,
    a_size: np.ndarray,
    b: np.ndarray,
    b_size: np.ndarray,
) -> np.ndarray:
    """For each pair p of runs of points, ``a[p]`` to ``a[p] + a_size[p]`` and the same for
    ``b``, the smallest squared distance between a point of one and a point of the other: all
    the pairs' point pairs laid end to end in one array, no loop."""
    counts = a_size * b_size
    block = np.cumsum(counts) - counts  # where each pair's point pairs start
    pair = np.repeat(np.arange(counts.size), counts)
    k = np.arange(pair.size) - block[pair]
    width = b_size[pair]
    i = a[pair] + k // width
    j = b[pair] + k % width
    dx = x[i] - x[j]
    dy = y[i] - y[j]
    return np.minimum.reduceat(dx * dx + dy * dy, block)


def _boxes_meet(
    x: np.ndarray, y: np.ndarray, runs: np.ndarray, owner: np.ndarray, reach: float
) -> np.ndarray:
    """Pairs (a, b) of runs of points, ``runs`` their starts, with owner[a] < owner[b] (each
    pair of different clusters once, owners growing with the runs) whose bounding boxes' gaps
    along x and along y are both within ``reach``."""
    x_lo, x_hi = np.minimum.reduceat(x, runs) - reach, np.maximum.reduceat(x, runs)
    y_lo, y_hi = np.minimum.reduceat(y, runs) - reach, np.maximum.reduceat(y, runs)
    meet = (x_lo[:, None] <= x_hi) & (x_lo <= x_hi[:, None])
    meet &= (y_lo[:, None] <= y_hi) & (y_lo <= y_hi[:, None])
    meet &= owner[:, None] < owner
    return meet


def merge_clusters(
    x: np.ndarray, y: np.ndarray, labels: np.ndarray, merge_distance_m: float
) -> tuple[np.ndarray, int]:
    """The obstacle of each point, named by its smallest cluster label, and the number of
    obstacles: clusters (labels 0 ... k-1, each contiguous) whose closest points are nearer than
    ``merge_distance_m`` merge, every pair once, transitively (step 4).

    Bounding boxes prune the work, first the clusters', then those of runs of ``CHUNK_POINTS``
    consecutive points: distances are computed only between runs of different clusters whose
    boxes come within the distance, so the cost is that of the clusters' borders, not of the
    scan (the walls of a room, one cluster around the robot, have a box holding everything)."""
    starts = segment_starts(labels)
    k = starts.size
    if k == 1:
        return labels, 1
    if k > GRID_MERGE_CLUSTERS:
        root = _merge_on_grid(x, y, labels, k, merge_distance_m)
        return root[labels], int(np.count_nonzero(root == np.arange(k)))
    reach = merge_distance_m * (1 + _BOX_SLACK) + _BOX_SLACK
    if not _boxes_meet(x, y, starts, labels[starts], reach).any():  # no two clusters near
        return labels, k
    rank = np.arange(labels.size) - starts[labels]  # the point's index in its cluster
    runs = (rank % CHUNK_POINTS == 0).nonzero()[0]
    owner = labels[runs]
    meet = _boxes_meet(x, y, runs, owner, reach)
    ra, rb = meet.nonzero()
    if ra.size == 0:
        return labels, k
    sizes = np.empty_like(runs)
    sizes[:-1] = runs[1:] - runs[:-1]
    sizes[-1] = labels.size - runs[-1]
    d2 = _closest_d2(x, y, runs[ra], sizes[ra], runs[rb], sizes[rb])
    # sqrt, as the seed compares the distance itself: the same verdict at the boundary
    close = np.sqrt(d2) < merge_distance_m
    if not close.any():
        return labels, k
    adjacent = np.zeros((k, k), dtype=bool)
    adjacent[owner[ra[close]], owner[rb[close]]] = True
    root = _components(adjacent | adjacent.T)
    return root[labels], int(np.count_nonzero(root == np.arange(k)))


def _merge_on_grid(
    x: np.ndarray, y: np.ndarray, labels: np.ndarray, k: int, merge_distance_m: float
) -> np.ndarray:
    """For each of the ``k`` clusters, the smallest cluster it merges with, by a grid of cells
    ``merge_distance_m / 2`` wide: the points of one cell are nearer than the distance (the
    cell's diagonal is 0.71 of it), so the clusters in a cell merge outright, and each cell then
    holds one obstacle; points two cells or more apart along x or y are not nearer, so only
    neighbouring cells (5 × 5) of different obstacles compare their points. Union–find over the
    clusters; the cost grows with the occupied cells, not with the clusters squared."""
    cell = merge_distance_m / 2
    ij = np.floor(np.column_stack([x, y]) / cell).astype(np.int64)
    cells, cell_of = np.unique(ij, axis=0, return_inverse=True)
    cell_of = cell_of.ravel()
    parent = list(range(k))

    def find(a: int) -> int:
        while parent[a] != a:
            parent[a] = parent[parent[a]]
            a = parent[a]
        return a

    def union(a: int, b: int) -> None:
        ra, rb = find(a), find(b)
        if ra != rb:
            parent[max(ra, rb)] = min(ra, rb)  # the root stays the smallest label

    member: dict[int, int] = {}  # a cluster in each cell
    for c, label in np.unique(np.column_stack([cell_of, labels]), axis=0).tolist():
        if c in member:
            union(member[c], label)
        else:
            member[c] = label
    order = np.argsort(cell_of, kind="stable")
    bounds = np.searchsorted(cell_of[order], np.arange(cells.shape[0] + 1))
    index = {(cx, cy): c for c, (cx, cy) in enumerate(cells.tolist())}
    for c, (cx, cy) in enumerate(cells.tolist()):
        pa = order[bounds[c] : bounds[c + 1]]
        for dx, dy in _NEIGHBOUR_CELLS:
            other = index.get((cx + dx, cy + dy))
            if other is None or find(member[c]) == find(member[other]):
                continue
            pb = order[bounds[other] : bounds[other + 1]]
            d2 = (x[pa, None] - x[pb]) ** 2 + (y[pa, None] - y[pb]) ** 2
            if math.sqrt(d2.min()) < merge_distance_m:  # sqrt: the seed's verdict
                union(member[c], member[other])
    return np.array([find(a) for a in range(k)], dtype=np.intp)


def barycentre(
    x: np.ndarray, y: np.ndarray, oc: Point, radius_m: float | None
) -> tuple[float, float]:
    """O_b: the mean of the points within ``radius_m`` of O_c (Leca et al. 2019, Fig. 13), or
    of all the points when ``radius_m`` is None (the seed code) (step 6)."""
    if radius_m is not None:
        dx, dy = x - oc[0], y - oc[1]
        within = np.sqrt(dx * dx + dy * dy) <= radius_m  # holds O_c itself
        x, y = x[within], y[within]
    return float(x.sum() / x.size), float(y.sum() / y.size)


def nearest_projection(x: np.ndarray, y: np.ndarray, oc: Point, oc_distance: float) -> Point:
    """O_p: the robot centre projected on each segment O_c–P_i; of the projections strictly
    inside their segment, the nearest if nearer than O_c, else O_c (step 6, Fig. 12)."""
    xo, yo = oc
    vx, vy = x - xo, y - yo
    den = vx * vx + vy * vy
    num = -xo * vx - yo * vy
    # t = num / den in (0, 1), without dividing: den = 0 (P_i == O_c) has num = 0, left out
    inside = ((num > 0) & (num < den)).nonzero()[0]
    if inside.size == 0:
        return oc
    t = num[inside] / den[inside]
    px = xo + vx[inside] * t
    py = yo + vy[inside] * t
    dist = np.sqrt(px * px + py * py)
    best = int(dist.argmin())
    return (float(px[best]), float(py[best])) if dist[best] < oc_distance else oc


def spiral_center(
    ranges: npt.ArrayLike,
    angle_min: float,
    angle_increment: float,
    params: LaserParams | None = None,
    laser_x_m: float | None = None,
    footprint_radius_m: float | None = None,
    prefer_side: int = 0,
) -> SpiralCenter:
    """O_c, O_b, O_p and O_s on the nearest obstacle of one scan (§3.1 steps 1–7).

    ``ranges`` (m) one per beam, NaN or inf where there is no return; ``angle_min`` and
    ``angle_increment`` (rad) as in a LaserScan. ``params`` None takes ``params.toml``'s
    defaults, ``laser_x_m`` and ``footprint_radius_m`` None robot.toml's. Bad arguments raise
    ValueError naming them; any ranges, NaN, inf, zero or negative, give a result (no centre
    when nothing is kept).
    """
    r = _ranges(ranges)
    angle_min = _finite("angle_min", angle_min)
    if not _finite("angle_increment", angle_increment) > 0:
        raise ValueError(f"angle_increment: expected > 0, got {angle_increment!r}")
    p = default_params() if params is None else params
    laser_x = default_laser_x_m() if laser_x_m is None else _finite("laser_x_m", laser_x_m)
    footprint = (
        default_footprint_radius_m()
        if footprint_radius_m is None
        else _finite("footprint_radius_m", footprint_radius_m)
    )

    beams = kept_beams(r, p)
    if beams.size == 0:
        return no_center()
    kept = r[beams]
    labels = cluster_labels(beams, kept, p.cluster_jump_m, p.split_at_dropouts)
    theta = beams * angle_increment + angle_min  # the seed's increment·i + angle_min
    x = kept * np.cos(theta) + laser_x  # step 3
    y = kept * np.sin(theta)
    obstacle, n_obstacles = merge_clusters(x, y, labels, p.merge_distance_m)

    dist = np.sqrt(x * x + y * y)
    last_nearest = dist.size - 1 - int(dist[::-1].argmin())  # step 5
    members = (obstacle == obstacle[last_nearest]).nonzero()[0]
    ox, oy, od = x[members], y[members], dist[members]

    i = held_side(oy, od, int(od.argmin()), prefer_side, p.side_hold_m)  # step 6
    oc = (float(ox[i]), float(oy[i]))
    radius = p.barycentre_radius_m if p.barycentre == "local" else None
    ob = barycentre(ox, oy, oc, radius)
    op = nearest_projection(ox, oy, oc, float(od[i]))
    os_ = spiral_centre_of(oc, ob, op, footprint)
    points = np.empty((members.size, 2))
    points[:, 0], points[:, 1] = ox, oy
    return SpiralCenter(oc, ob, op, os_, n_obstacles, _frozen(points))


def held_side(oy: np.ndarray, od: np.ndarray, nearest: int, side: int, hold_m: float) -> int:
    """O_c's index: the nearest point, or with ``side`` (+1 left, -1 right, 0 none) the
    nearest on that side while it is within ``hold_m`` of the nearest. Turning in place at an
    obstacle's corner, the nearest point swaps sides at every few degrees, the spiral's turn
    with it, and the base rocks on the spot (seed 7's room_067)."""
    if side == 0 or hold_m <= 0 or (oy[nearest] > 0) == (side > 0):
        return nearest
    on_side = ((oy > 0) == (side > 0)).nonzero()[0]
    if on_side.size == 0:
        return nearest
    best = int(on_side[od[on_side].argmin()])
    return best if od[best] <= od[nearest] + hold_m else nearest


def spiral_centre_of(oc: Point, ob: Point, op: Point, footprint_radius_m: float) -> Point:
    """O_s: the nearest of O_c, O_b, O_p, the first of equals as the seed's strict < (step 6),
    leaving out a built point (O_b, O_p) inside the robot's footprint (see the module's notes)."""
    outside = [oc, *(p for p in (ob, op) if _norm(p) >= footprint_radius_m)]
    return min(outside, key=_norm)


def _norm(point: Point) -> float:
    """Distance (m) from the robot centre, computed as the seed does."""
    return math.sqrt(point[0] ** 2 + point[1] ** 2)
