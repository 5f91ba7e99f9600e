"""The vectorised laser processing against the oracle, a literal port of the seed's loops
(``seed_port.py``): the same points within 1e-9 m and the same count, on the thesis' scenes and
on random ones with dropouts, for each barycentre and each setting of ``split_at_dropouts``."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from common.params import replace
from common.robot import load_robot
from services.laser_processing import SpiralCenter, load_params, spiral_center

from .scans import Circle, Laser, Segment, box, polyline, scan, table_legs
from .seed_port import seed_spiral_center

LASER = Laser.of()
TOLERANCE_M = 1e-9
FOOTPRINT_M = load_robot().footprint_radius_m
DROPOUTS = [math.nan, math.inf, -math.inf, 0.0, -1.0, 0.1, 30.0]


def assert_same(ours: SpiralCenter, seed: dict) -> None:
    assert ours.n_obstacles == seed["n_obstacles"]
    for name in ("oc", "ob", "op", "os"):
        a, b = getattr(ours, name), seed[name]
        assert (a is None) == (b is None), name
        if a is not None:
            assert math.dist(a, b) < TOLERANCE_M, (name, a, b)
    expected = np.array(seed["obstacle_points"], dtype=float).reshape(-1, 2)
    assert ours.obstacle_points.shape == expected.shape
    np.testing.assert_allclose(ours.obstacle_points, expected, rtol=0, atol=TOLERANCE_M)


def compare(ranges: np.ndarray, barycentre: str, split_at_dropouts: bool = True) -> SpiralCenter:
    params = replace(
        load_params(profile="thesis"), barycentre=barycentre, split_at_dropouts=split_at_dropouts
    )
    ours = spiral_center(ranges, LASER.angle_min, LASER.angle_increment, params)
    seed = seed_spiral_center(
        ranges,
        LASER.angle_min,
        LASER.angle_increment,
        LASER.range_max,
        barycentre=barycentre,
        barycentre_radius=params.barycentre_radius_m,
        split_at_dropouts=split_at_dropouts,
        footprint_radius=FOOTPRINT_M,
    )
    assert_same(ours, seed)
    return ours


SCENES = {
    "cube": [box((1.7, 0.0), (1.0, 1.0))],
    "cube_45": [box((2.0, 0.05), (0.8, 0.8), 45.0)],
    "concave": [polyline([(1.6, 0.52), (2.6, 0.52), (2.6, -0.48), (1.6, -0.48)])],
    "cylinder": [Circle((2.0, 0.1), 0.3)],
    "two_cylinders": [Circle((2.0, 0.28), 0.2), Circle((2.0, -0.26), 0.2)],
    "table": table_legs((2.4, 0.03), (1.2, 0.8), 0.025),
    "box_before_wall": [box((2.0, 0.0), (0.6, 0.6)), Segment((2.5, -3.0), (2.5, 3.0))],
    "room_with_furniture": [
        box((2.0, 0.0), (9.0, 7.0)),
        table_legs((2.4, 0.03), (1.2, 0.8), 0.025),
        box((1.5, 1.2), (0.5, 0.5), 20.0),
        box((3.4, -1.2), (0.5, 0.5), -10.0),
    ],
    "grazing_wall": [Segment((0.5, -5.0), (0.5, 5.0))],  # many one-beam clusters at its ends
    "cylinders_3m_apart": [Circle((2.0, 1.5), 0.2), Circle((2.1, -1.5), 0.2)],  # inf between
    "empty": [],
}


@pytest.mark.parametrize("split_at_dropouts", [True, False], ids=["split", "nosplit"])
@pytest.mark.parametrize("barycentre", ["local", "all"])
@pytest.mark.parametrize("scene", SCENES.values(), ids=SCENES.keys())
def test_scenes_match_the_seed(scene, barycentre, split_at_dropouts):
    compare(scan(scene), barycentre, split_at_dropouts)


def test_non_adjacent_merge_matches_the_seed():
    """Clusters 0 and 2 merge around a far cluster 1 (the seed's contiguous-run defect)."""
    ranges = np.full(LASER.beams, np.inf)
    ranges[320:325] = 1.0
    ranges[330:335] = 6.0
    ranges[340:345] = 1.0
    compare(ranges, "local", split_at_dropouts=False)
    compare(ranges, "local", split_at_dropouts=True)


def _point(draw, near: float, far: float) -> tuple[float, float]:
    distance = draw(st.floats(near, far))
    bearing = draw(st.floats(-math.pi, math.pi))
    return distance * math.cos(bearing), distance * math.sin(bearing)


@st.composite
def shapes(draw):
    kind = draw(st.sampled_from(["circle", "segment", "box", "legs"]))
    centre = _point(draw, 0.4, 9.0)
    if kind == "circle":
        return [Circle(centre, draw(st.floats(0.02, 1.0)))]
    if kind == "legs":  # small circles near one another: clusters to merge
        offsets = draw(st.lists(st.tuples(st.floats(-0.8, 0.8), st.floats(-0.8, 0.8)), max_size=4))
        radius = draw(st.floats(0.02, 0.1))
        return [Circle((centre[0] + dx, centre[1] + dy), radius) for dx, dy in offsets]
    if kind == "segment":
        length = draw(st.floats(0.05, 6.0))
        heading = draw(st.floats(-math.pi, math.pi))
        end = (centre[0] + length * math.cos(heading), centre[1] + length * math.sin(heading))
        return [Segment(centre, end)]
    size = (draw(st.floats(0.1, 2.0)), draw(st.floats(0.1, 2.0)))
    return box(centre, size, draw(st.floats(-180.0, 180.0)))


@st.composite
def scans(draw) -> np.ndarray:
    scene = draw(st.lists(shapes(), max_size=8))
    ranges = scan([s for shape in scene for s in shape])
    for index, value in draw(
        st.lists(st.tuples(st.integers(0, LASER.beams - 1), st.sampled_from(DROPOUTS)), max_size=40)
    ):
        ranges[index] = value
    return ranges.astype(draw(st.sampled_from([np.float32, np.float64])))


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    ranges=scans(),
    barycentre=st.sampled_from(["local", "all"]),
    split_at_dropouts=st.booleans(),
)
def test_random_scans_match_the_seed(ranges, barycentre, split_at_dropouts):
    ours = compare(ranges, barycentre, split_at_dropouts)
    event(f"split_at_dropouts: {split_at_dropouts}")
    event(f"obstacles: {min(ours.n_obstacles, 3)}{'+' if ours.n_obstacles >= 3 else ''}")
    if ours.os is not None:
        event("O_s: " + next(n for n in ("oc", "ob", "op") if getattr(ours, n) == ours.os))
