"""The spiral centre on the thesis' scenes (§3.1 Fig. 13, §4.1 Figs. 21–27), the pure steps one
by one, and the edge cases: synthetic scans by exact ray casting (``scans.py``)."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from common.robot import load_robot
from services.laser_processing import LaserParams, SpiralCenter, load_params, spiral_center
from services.laser_processing.processing import (
    GRID_MERGE_CLUSTERS,
    MARKER_NAMES,
    blinded,
    cluster_labels,
    kept_beams,
    merge_clusters,
    nearest_projection,
)

from .scans import (
    Circle,
    Laser,
    Segment,
    box,
    box_corners,
    distance_to_segment,
    polyline,
    scan,
    sphere_section,
    table_legs,
)

LASER = Laser.of()
LASER_Z = load_robot().laser_z_m
MM = 1e-3


# Two cylinders 0.54 m apart at different ranges: two clusters, merged by merge_distance_m.
CLOSE_APART = [Circle((2.0, 0.4), 0.2), Circle((2.5, -0.4), 0.2)]


# The thesis' cases with the thesis' parameters (the default profile merges wider).
THESIS = load_params(profile="thesis")


def centre_of(shapes, params: LaserParams | None = None) -> SpiralCenter:
    return spiral_center(scan(shapes), LASER.angle_min, LASER.angle_increment, params or THESIS)


def spacing(range_m: float) -> float:
    """The distance between neighbouring beams' hits on a surface facing the laser (m)."""
    return range_m * LASER.angle_increment


def norm(point) -> float:
    return math.hypot(*point)


def gap(p, q) -> float:
    return math.dist(p, q)


def test_straight_obstacle_gives_os_ob_oc_together():
    """Fig. 13 (a), Fig. 21: a cube's face squarely ahead; O_s = O_b = O_c on the face, at the
    face's distance, within the beams' spacing there (~3 mm)."""
    c = centre_of([box((1.7, 0.0), (1.0, 1.0))])
    assert c.n_obstacles == 1
    assert gap(c.os, c.oc) < 3 * MM and gap(c.os, c.ob) < 3 * MM and gap(c.ob, c.oc) < 3 * MM
    assert c.distance == pytest.approx(1.2, abs=0.1 * MM)
    assert c.os[0] == pytest.approx(1.2, abs=1e-9)


def test_oblique_wall_centre_is_its_foot():
    """A long wall at 30°: O_s is the foot of the perpendicular from the robot centre."""
    bearing = math.radians(-30.0)
    foot = 1.3 * np.array([math.cos(bearing), math.sin(bearing)])
    along = np.array([-math.sin(bearing), math.cos(bearing)])
    c = centre_of([Segment(tuple(foot - 3 * along), tuple(foot + 3 * along))])
    assert gap(c.os, foot) < 0.01 * MM
    assert gap(c.oc, foot) < 3 * MM


def test_convex_corner_gives_os_oc():
    """Fig. 13 (b), Fig. 22: a cube turned 45°, a corner towards the robot: O_s = O_c at the
    corner, O_b inside the cube."""
    corners = box_corners((2.0, 0.05), (0.8, 0.8), 45.0)
    corner = corners[np.argmin(np.hypot(*corners.T))]
    c = centre_of([box((2.0, 0.05), (0.8, 0.8), 45.0)])
    assert c.n_obstacles == 1
    assert gap(c.os, c.oc) < 0.01 * MM
    assert gap(c.oc, corner) < 2 * spacing(1.3)  # the faces are at 45° to the beams
    assert norm(c.ob) > norm(c.oc) + 0.2


@pytest.mark.parametrize(
    "outline",
    [
        [(1.6, 0.52), (2.6, 0.52), (2.6, -0.48), (1.6, -0.48)],  # a U open to the robot
        [(1.0, 0.6), (2.0, 0.02), (1.0, -0.55)],  # a V
    ],
    ids=["U", "V"],
)
def test_concave_obstacle_gives_os_nearer_than_oc(outline):
    """Fig. 13 (c), Fig. 12, Fig. 23: facing into a concave obstacle, O_c is on one rim and
    O_s is strictly nearer, across the opening."""
    c = centre_of([polyline(outline)])
    assert c.n_obstacles == 1
    assert norm(c.os) < norm(c.oc) - 0.05
    assert norm(c.os) == min(norm(c.ob), norm(c.op))
    rims = np.array([outline[0], outline[-1]])
    assert distance_to_segment(c.os, *rims) < 0.02  # on the opening, between the rims


@pytest.mark.parametrize(
    "shape",
    [Circle((2.0, 0.1), 0.3), sphere_section((2.0, -0.05), 0.4, 0.4, LASER_Z)],
    ids=["cylinder", "sphere"],
)
def test_round_obstacle_gives_os_oc(shape):
    """§4.1, Fig. 24: a sphere (its cross-section at the laser's height) or a cylinder: O_s =
    O_c, on the surface's nearest point; O_b farther."""
    c = centre_of([shape])
    centre = np.array(shape.center)
    nearest = centre * (1 - shape.radius / np.linalg.norm(centre))
    assert c.n_obstacles == 1
    assert gap(c.os, c.oc) < 0.01 * MM
    assert gap(c.oc, nearest) < spacing(2.0)
    assert norm(c.ob) > norm(c.oc)


def test_sphere_section_uses_the_laser_height():
    assert sphere_section((0, 0), 0.5, 0.5, 0.1).radius == pytest.approx(0.3)


def test_two_cylinders_under_15cm_apart_are_one_obstacle_with_os_op_between():
    """§4.1, Fig. 25: two cylinders 14 cm apart are one obstacle; O_s = O_p lies between them."""
    left, right = Circle((2.0, 0.28), 0.2), Circle((2.0, -0.26), 0.2)
    c = centre_of([left, right])
    assert c.n_obstacles == 1
    assert c.os == c.op
    assert norm(c.op) < norm(c.oc) - 0.01
    assert right.center[1] + right.radius < c.op[1] < left.center[1] - left.radius
    assert c.obstacle_points.shape[0] > 40


def test_table_legs_give_os_between_the_two_nearest_legs():
    """§4.1, Fig. 27: a 1.2 × 0.8 m table seen below its top: four legs. The front two (0.75 m
    apart) are one obstacle, the back two another (1.15 m behind: over merge_distance_m);
    O_s = O_p lies on the segment joining the front legs."""
    legs = table_legs((2.4, 0.03), (1.2, 0.8), 0.025)
    front = sorted(legs, key=lambda leg: norm(leg.center))[:2]
    c = centre_of(legs)
    assert c.n_obstacles == 2
    assert c.os == c.op
    assert norm(c.os) < norm(c.oc) - 0.02
    assert distance_to_segment(c.os, front[0].center, front[1].center) <= 0.025 + 1 * MM
    assert min(leg.center[1] for leg in front) < c.os[1] < max(leg.center[1] for leg in front)


def test_default_profile_makes_one_obstacle_of_a_wide_tables_legs():
    """A 1.6 × 0.6 m table broadside on: its legs are 1.5 m apart across. With the seed's
    1.0 m they are two obstacles and the spiral would circle one leg under the top; the default
    profile's merge distance keeps them one, O_s on the segment between the front legs."""
    legs = table_legs((2.2, 0.0), (0.6, 1.6), 0.018)
    front = sorted(legs, key=lambda leg: norm(leg.center))[:2]
    assert centre_of(legs).n_obstacles == 2
    c = centre_of(legs, load_params())
    assert c.n_obstacles == 1
    assert distance_to_segment(c.os, front[0].center, front[1].center) <= 0.018 + 1 * MM


def test_lone_obstacle_counts_one():
    """docs/design.md#laser-processing, step 7: the count after merging. The seed publishes
    the number of range jumps, 0 here, and its mixer then takes this obstacle for none."""
    assert centre_of([Circle((2.0, 0.1), 0.3)]).n_obstacles == 1


def test_count_is_of_obstacles_after_merging():
    far_apart = [Circle((2.0, 1.5), 0.2), Circle((2.0, -1.5), 0.2), Circle((5.0, 0.0), 0.3)]
    assert centre_of(far_apart).n_obstacles == 3
    assert centre_of(CLOSE_APART).n_obstacles == 1


def test_objects_with_only_dropped_beams_between_them_are_apart():
    """Two cylinders 3 m apart at similar ranges with nothing behind them (inf between): with
    ``split_at_dropouts`` (the default) they are 2 obstacles and O_s is on the nearer one's
    surface. Without it no kept range jumps between them (step 2 as written): one
    obstacle, and O_s lies in the empty gap."""
    near, far = Circle((2.0, 1.5), 0.2), Circle((2.1, -1.5), 0.2)
    c = centre_of([near, far])
    assert c.n_obstacles == 2
    assert abs(gap(c.os, near.center) - near.radius) < 1e-9
    assert np.all(np.hypot(*(c.obstacle_points - near.center).T) < near.radius + 1e-9)
    joined = centre_of([near, far], load_params(["split_at_dropouts=false"]))
    assert joined.n_obstacles == 1
    assert gap(joined.os, near.center) > near.radius + 0.5
    assert gap(joined.os, far.center) > far.radius + 0.5


def test_nearest_obstacle_is_the_one_holding_the_nearest_point():
    near, far = Circle((1.5, 1.6), 0.2), Circle((3.0, -1.0), 0.5)
    c = centre_of([near, far])
    assert c.n_obstacles == 2
    assert np.all(np.hypot(*(c.obstacle_points - near.center).T) < near.radius + 1e-9)


NO_RETURN = [
    np.full(666, np.nan),
    np.full(666, np.inf),
    np.full(666, -np.inf),
    np.zeros(666),
    np.full(666, -1.0),
    np.full(666, 0.15),  # the validity window is open
    np.full(666, 25.0),
    np.full(666, 40.0),
    np.array([]),
    np.tile([np.nan, np.inf, 0.0, -2.0, 0.1], 100),
]


@pytest.mark.parametrize("ranges", NO_RETURN, ids=lambda r: f"{r[:1]}x{r.size}")
def test_no_valid_point_gives_no_centre(ranges):
    c = spiral_center(ranges, LASER.angle_min, LASER.angle_increment)
    assert (c.oc, c.ob, c.op, c.os) == (None, None, None, None)
    assert c.n_obstacles == 0
    assert c.obstacle_points.shape == (0, 2)
    assert math.isnan(c.distance) and math.isnan(c.angle)
    assert all(math.isnan(v) for name in MARKER_NAMES for v in c.markers()[name])


def test_dropouts_inside_an_obstacle_change_little():
    ranges = scan([box((1.7, 0.0), (1.0, 1.0))])
    holes = ranges.copy()
    holes[300:366:3] = [np.nan, np.inf, 0.0] * 7 + [np.nan]
    a = spiral_center(ranges, LASER.angle_min, LASER.angle_increment)
    b = spiral_center(holes, LASER.angle_min, LASER.angle_increment)
    assert b.n_obstacles == 1
    assert gap(a.os, b.os) < 3 * MM


def test_float32_ranges_as_the_message_carries_them():
    ranges = scan([Circle((2.0, 0.1), 0.3)])
    c64 = spiral_center(ranges, LASER.angle_min, LASER.angle_increment)
    c32 = spiral_center(ranges.astype(np.float32), LASER.angle_min, LASER.angle_increment)
    assert gap(c64.os, c32.os) < 1e-5


def test_distance_and_angle_are_polar_os():
    c = centre_of([Circle((2.0, 1.0), 0.3)])
    assert c.distance == pytest.approx(norm(c.os))
    assert c.angle == pytest.approx(math.atan2(c.os[1], c.os[0]))
    assert 0.3 < c.angle < 0.6


def test_markers_hold_the_four_points_and_the_obstacle():
    c = centre_of([Circle((2.0, 0.1), 0.3)])
    markers = c.markers()
    assert [markers[name] for name in MARKER_NAMES] == [c.oc, c.ob, c.op, c.os]
    assert markers["obstacle"] is c.obstacle_points
    assert not c.obstacle_points.flags.writeable


# --- the steps one by one ---------------------------------------------------------------------


def test_kept_beams_window_is_open_and_drops_non_finite():
    p = THESIS
    r = np.array([0.15, 0.1500001, np.nan, 24.9999, 25.0, np.inf, -1.0, 3.0])
    assert kept_beams(r, p).tolist() == [1, 3, 7]


@pytest.mark.parametrize(
    ("split_at_dropouts", "expected"),
    [(True, [0, 0, 1, 2, 3, 3, 4]), (False, [0, 0, 0, 0, 1, 1, 1])],
    ids=["split", "nosplit"],
)
def test_clusters_split_on_jumps_between_kept_ranges(split_at_dropouts, expected):
    """Step 2: a jump between kept ranges splits; so, with ``split_at_dropouts``, does any run
    of dropped beams (inf, NaN, too near) between two kept ones. Without it dropped beams split
    nothing by themselves."""
    p = THESIS
    r = np.array([2.0, 2.1, np.inf, 2.2, np.nan, 2.3, 2.5, 2.6, 0.0, 2.7])
    beams = kept_beams(r, p)
    labels = cluster_labels(beams, r[beams], p.cluster_jump_m, split_at_dropouts)
    assert labels.tolist() == expected


def test_clusters_split_exactly_at_the_threshold():
    labels = cluster_labels(np.arange(3), np.array([1.0, 1.25, 1.5]), 0.25, True)
    assert labels.tolist() == [0, 1, 2]


def test_a_lone_kept_beam_is_one_cluster():
    assert cluster_labels(np.array([7]), np.array([2.0]), 0.15, True).tolist() == [0]


def test_a_cluster_beside_another_behind_splits_and_merges_back():
    """A box in front of a wall: range jumps cut the wall in two on either side of the box's
    shadow; each part is 0.82 m from the box's front corners, and all three merge back."""
    c = centre_of([box((2.0, 0.0), (0.6, 0.6)), Segment((2.5, -3.0), (2.5, 3.0))])
    assert c.n_obstacles == 1
    assert c.obstacle_points.shape[0] > 300


def test_merge_is_transitive():
    """Clusters 0 and 2 are far apart but both near 1: one obstacle. The seed's pairwise
    relabelling loses such a link when the common neighbour comes last: 0–2, 1–2 here."""
    x = np.array([0.0, 0.1, 5.0, 5.1, 1.0, 4.2])
    labels = np.array([0, 0, 1, 1, 2, 2])
    obstacle, n = merge_clusters(x, np.zeros(6), labels, 1.0)
    assert n == 1 and obstacle.tolist() == [0] * 6


def test_merge_joins_non_adjacent_clusters():
    """Clusters 0 and 2 close, 1 between them in the scan but far: the obstacle 0 + 2 is not
    contiguous in beam order (the seed's nearestObstacle would take cluster 1's points)."""
    x = np.array([1.0, 1.0, 4.0, 4.0, 1.2, 1.2])
    y = np.array([0.5, 0.4, 0.0, -0.1, -0.3, -0.4])
    obstacle, n = merge_clusters(x, y, np.array([0, 0, 1, 1, 2, 2]), 1.0)
    assert n == 2
    assert obstacle.tolist() == [0, 0, 1, 1, 0, 0]
    c = spiral_center(
        np.array([1.0, 1.0, 5.0, 5.0, 1.0, 1.0]), -0.2, 0.08, laser_x_m=0.0
    )  # the same pattern through the whole pipeline
    assert c.n_obstacles == 2
    assert c.obstacle_points.shape == (4, 2)


def brute_force_merge(x, y, labels, distance):
    """Connected components of the clusters by every point pair: the definition, O(N²)."""
    k = labels.max() + 1
    d = np.hypot(x[:, None] - x, y[:, None] - y)
    linked = np.zeros((k, k), dtype=bool)
    for a in range(k):
        for b in range(k):
            linked[a, b] = a == b or bool((d[labels == a][:, labels == b] < distance).any())
    group = list(range(k))
    for _ in range(k):
        for a in range(k):
            for b in range(k):
                if linked[a, b]:
                    group[a] = group[b] = min(group[a], group[b])
    return np.array(group)[labels], len(set(group))


@settings(max_examples=200, deadline=None)
@given(
    sizes=st.lists(st.integers(1, 40), min_size=1, max_size=12),
    seed=st.integers(0, 2**32 - 1),
    spread=st.floats(0.5, 10.0),
)
def test_merge_matches_the_definition(sizes, seed, spread):
    """Clusters of random sizes (over CHUNK_POINTS too) as random walks: the pruned merge
    equals every pair of points compared."""
    rng = np.random.default_rng(seed)
    labels = np.repeat(np.arange(len(sizes)), sizes)
    start = rng.uniform(-spread, spread, (len(sizes), 2))[labels]
    steps = rng.normal(0.0, 0.05, (labels.size, 2))
    walk = np.cumsum(steps, axis=0)
    walk -= walk[np.r_[0, np.cumsum(sizes)[:-1]]][labels]
    x, y = (start + walk).T
    obstacle, n = merge_clusters(x, y, labels, 1.0)
    expected, n_expected = brute_force_merge(x, y, labels, 1.0)
    assert n == n_expected
    assert obstacle.tolist() == expected.tolist()


@settings(max_examples=20, deadline=None)
@given(n_clusters=st.integers(GRID_MERGE_CLUSTERS + 1, 300), seed=st.integers(0, 2**32 - 1))
def test_merge_of_many_clusters_matches_the_definition(n_clusters, seed):
    """Past GRID_MERGE_CLUSTERS the merge runs on a grid: still the definition."""
    rng = np.random.default_rng(seed)
    sizes = rng.integers(1, 4, n_clusters)
    labels = np.repeat(np.arange(n_clusters), sizes)
    x, y = rng.uniform(-6.0, 6.0, (2, labels.size))
    obstacle, n = merge_clusters(x, y, labels, 1.0)
    expected, n_expected = brute_force_merge(x, y, labels, 1.0)
    assert n == n_expected
    assert obstacle.tolist() == expected.tolist()


@pytest.mark.parametrize("far_m", [1.5, 3.0], ids=["merging", "apart"])
def test_worst_case_scan_merges_as_defined(far_m):
    """Alternating returns make every beam a cluster (666 of them): the merge used a k × k
    closure by matrix squaring, 0.09-0.15 s a scan against the 67 ms between scans; it runs on
    the grid now. Its cost is a benchmark figure (`reactive-nav bench`: laser_worst_case_ms,
    a few ms), not a timed test: on a loaded or slow machine a wall-clock bound fails for
    reasons of the machine."""
    ranges = np.where(np.arange(LASER.beams) % 2 == 0, 1.0, far_m)
    c = spiral_center(ranges, LASER.angle_min, LASER.angle_increment)
    assert c.n_obstacles == (1 if far_m < load_params().merge_distance_m else 2)


def test_merge_threshold_is_strict():
    labels = np.array([0, 1])
    assert merge_clusters(np.array([0.0, 1.0]), np.zeros(2), labels, 1.0)[1] == 2
    assert merge_clusters(np.array([0.0, 0.999999]), np.zeros(2), labels, 1.0)[1] == 1


def test_projection_handles_the_nearest_point_itself_and_outside_projections():
    """O_p: P_i == O_c is left out; projections outside their segment are not candidates."""
    oc = (1.0, 0.0)
    x, y = np.array([1.0, 2.0, 3.0]), np.array([0.0, 0.5, -0.2])
    assert nearest_projection(x, y, oc, 1.0) == oc
    x, y = np.array([1.0, 1.0]), np.array([0.0, 0.0])  # all points at O_c
    assert nearest_projection(x, y, oc, 1.0) == oc
    oc = (1.0, 0.5)
    x, y = np.array([1.0, 1.0, 1.0]), np.array([0.5, 0.0, -0.6])
    assert nearest_projection(x, y, oc, math.hypot(*oc)) == pytest.approx((1.0, 0.0))


def test_barycentre_local_or_all():
    """A long wall: "all" averages the whole wall, "local" the 1.5 m around O_c."""
    shapes = [Segment((1.0, -0.5), (1.0, 6.0))]
    local = centre_of(shapes)
    every = centre_of(shapes, load_params(["barycentre=all"]))
    points = local.obstacle_points
    within = points[np.hypot(*(points - local.oc).T) <= 1.5]
    assert 0 < len(within) < len(points)
    assert local.ob == pytest.approx(tuple(within.mean(axis=0)), abs=1e-12)
    assert every.ob == pytest.approx(tuple(points.mean(axis=0)), abs=1e-12)
    assert local.oc == every.oc and local.op == every.op


def test_ties_prefer_oc_then_ob():
    """A single point: O_c = O_b = O_p, and O_s is O_c (the seed's strict < over oc, ob, op)."""
    ranges = np.full(666, np.inf)
    ranges[333] = 2.0
    c = spiral_center(ranges, LASER.angle_min, LASER.angle_increment)
    assert c.oc == c.ob == c.op == c.os
    assert c.os is c.oc


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"angle_increment": 0.0}, "angle_increment"),
        ({"angle_increment": -0.01}, "angle_increment"),
        ({"angle_increment": math.nan}, "angle_increment"),
        ({"angle_increment": math.inf}, "angle_increment"),
        ({"angle_increment": "a"}, "angle_increment"),
        ({"angle_min": math.nan}, "angle_min"),
        ({"angle_min": None}, "angle_min"),
        ({"ranges": np.ones((2, 3))}, "ranges"),
        ({"ranges": 2.0}, "ranges"),
        ({"ranges": ["a", "b"]}, "ranges"),
        ({"laser_x_m": math.inf}, "laser_x_m"),
    ],
)
def test_bad_arguments_raise_naming_them(kwargs, name):
    args = {"ranges": np.ones(10), "angle_min": -0.5, "angle_increment": 0.1} | kwargs
    with pytest.raises(ValueError, match=name):
        spiral_center(**args)


def test_given_parameters_are_used_as_given():
    p = load_params(["merge_distance_m=0.1"])
    close = CLOSE_APART
    assert centre_of(close, p).n_obstacles == 2
    assert centre_of(close).n_obstacles == 1
    shifted = spiral_center(scan(close), LASER.angle_min, LASER.angle_increment, laser_x_m=0.0)
    expected = centre_of(close).obstacle_points - (LASER.x_m, 0.0)
    np.testing.assert_allclose(shifted.obstacle_points, expected, atol=1e-12)


# Two posts (r = 0.15 m) 1.3 m apart between their surfaces, as far apart as the default merge
# joins (1.7 m): one obstacle, whose O_s is the thesis' virtual closure of the gap (Fig. 12).
POST_RADIUS_M = 0.15
FOOTPRINT_M = load_robot().footprint_radius_m


def posts(dx: float, dy: float) -> list[Circle]:
    """The two posts of the review's case, moved by (dx, dy) in the robot frame."""
    return [
        Circle((0.0 + dx, 0.75 + dy), POST_RADIUS_M),
        Circle((0.1 + dx, -0.85 + dy), POST_RADIUS_M),
    ]


def test_os_between_a_merged_pair_is_a_real_point_outside_the_footprint():
    """The robot between the posts: the segment closing the gap passes through the robot, so the
    projection of its centre on it lies on the robot (d ≈ 0.9 mm on the old code, and the
    barycentre of both posts 0.15 m from the centre). O_s is the nearest real return, never a
    point inside the footprint."""
    c = centre_of(posts(0.0, 0.0), load_params())
    assert c.n_obstacles == 1
    assert c.distance >= FOOTPRINT_M
    assert c.os == c.oc
    assert c.distance == pytest.approx(0.75 - POST_RADIUS_M, abs=0.01)


def test_os_before_a_merged_pair_closes_the_gap():
    """The robot 1.5 m before the gap: O_s is the projection on the closure between the posts,
    nearer than either post, between them."""
    c = centre_of(posts(1.5, 0.0), load_params())
    assert c.n_obstacles == 1
    assert c.os == c.op
    assert norm(c.os) < norm(c.oc) - 0.05
    assert -0.85 + POST_RADIUS_M < c.os[1] < 0.75 - POST_RADIUS_M
    assert c.os[0] == pytest.approx(1.5, abs=0.15)


def test_os_beside_a_merged_pair_is_the_near_post():
    """The pair along the robot's left side: the closure lies beyond the near post, so O_s is
    that post's nearest point."""
    c = centre_of([Circle((0.0, 1.0), POST_RADIUS_M), Circle((0.1, 2.6), POST_RADIUS_M)])
    assert c.os == c.oc
    assert c.distance == pytest.approx(1.0 - POST_RADIUS_M, abs=0.01)
    assert c.distance >= FOOTPRINT_M


def test_a_scan_of_zeros_is_blinded_but_open_space_is_not() -> None:
    """Every beam at 0 (a covered laser) is no sight at all, refused by the node; every beam
    inf (open space) or a few beams below the minimum (the robot's own body) are a picture."""
    p = load_params()
    assert blinded(np.zeros(666, np.float32), p)
    assert blinded(np.full(666, p.range_min_valid_m, np.float32), p)
    assert not blinded(np.full(666, np.inf, np.float32), p)
    some = np.zeros(666, np.float32)
    some[300] = 2.0
    assert not blinded(some, p)
    assert not blinded(np.full(666, np.nan, np.float32), p)


# The robot inside a U: side walls 0.31 m to its left and 0.33 m to its right, a wall ahead.
U_SHAPE = polyline([(-0.1, 0.31), (0.5, 0.31), (0.5, -0.33), (-0.1, -0.33)])


def test_side_hold_keeps_oc_on_the_last_side_while_it_is_nearly_as_near():
    """Turning in place in a corner, O_c stays on the side O_s was on while a point there is
    within side_hold_m of the nearest; beyond that, the nearest."""
    ranges = scan(U_SHAPE)

    def oc(hold_m: float, side: int = 0):
        params = replace(load_params(), side_hold_m=hold_m)
        return spiral_center(
            ranges, LASER.angle_min, LASER.angle_increment, params, LASER.x_m, prefer_side=side
        ).oc

    nearest, right = oc(0.05), oc(1.0, side=-1)
    assert nearest[1] > 0 and right[1] < 0  # the left wall is the nearer
    margin = norm(right) - norm(nearest)
    assert 0.005 < margin < 0.05
    assert oc(0.05, side=-1) == right
    assert oc(margin / 2, side=-1) == nearest
    assert oc(0.05, side=1) == nearest


def test_side_hold_off_or_with_no_point_on_that_side_is_the_nearest():
    params = replace(load_params(), side_hold_m=0.05)
    ranges = scan([Circle((0.9, 0.4), 0.2)])  # a cylinder ahead on the left, nothing right
    free = spiral_center(ranges, LASER.angle_min, LASER.angle_increment, params, LASER.x_m)
    held = spiral_center(
        ranges, LASER.angle_min, LASER.angle_increment, params, LASER.x_m, prefer_side=-1
    )
    assert held.oc == free.oc
    off = replace(params, side_hold_m=0.0)
    u = scan(U_SHAPE)
    assert (
        spiral_center(u, LASER.angle_min, LASER.angle_increment, off, LASER.x_m, prefer_side=-1).oc
        == spiral_center(u, LASER.angle_min, LASER.angle_increment, off, LASER.x_m).oc
    )
