"""The benchmark helper runs and reports its figures (their values are measured by
``reactive-nav bench``, not asserted here: the machine is shared)."""

from __future__ import annotations

import math

import pytest

from common.robot import load_robot
from services.laser_processing import spiral_center
from services.laser_processing.bench import SEED_PORT, bench, bench_scan

from .scans import Laser, Segment, box, scan


def test_bench_reports_median_p99_and_the_seed_ratio():
    figures = bench(n_calls=20)
    ms = figures["laser_processing_ms"]
    assert 0 < ms["median"] <= ms["p99"]
    assert SEED_PORT.is_file()
    assert figures["laser_seed_ratio"] > 1


def test_bench_scene_is_the_box_before_the_wall():
    """bench.py casts its own rays (it must not import the tests): the same ranges as the
    test helper's, to float32."""
    laser = Laser.of()
    expected = scan([box((2.4, 0.1), (0.8, 0.8)), Segment((4.5, -4.0), (4.5, 4.0))])
    ranges = bench_scan(load_robot())
    assert ranges.shape == (laser.beams,)
    finite = ranges < math.inf
    assert (finite == (expected < math.inf)).all()
    assert abs(ranges[finite] - expected[finite]).max() < 1e-6
    c = spiral_center(ranges, laser.angle_min, laser.angle_increment)
    assert c.n_obstacles == 3
    assert c.distance == pytest.approx(2.0, abs=1e-3)
