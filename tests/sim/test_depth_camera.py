"""The head camera's depth as MuJoCo renders it: z-depth in metres, with the controllers'
intrinsics and pose, NaN outside the sensor's range; through the depth scan
(services/laser_processing/depth.py) the catalogue table's top appears at its front edge."""

from __future__ import annotations

import numpy as np
import pytest

from common.messages import Image
from common.robot import load_robot
from services.laser_processing.depth import CameraMount, LaserGeometry, depth_points, virtual_scan
from sim_bridge.params import load_sim_params
from sim_bridge.scenario import load_scenario
from sim_bridge.sim import Simulation

ROBOT = load_robot()
FLOOR_MARGIN_M = 0.05
EDGE_TOLERANCE_M = 0.02


@pytest.fixture(scope="module")
def table_depth() -> Image:
    with Simulation(load_scenario("table"), ROBOT, load_sim_params(), depth=True) as sim:
        tick = sim.sample()
        assert tick.depth is not None and tick.scan is not None  # tick 0 samples every sensor
        return tick.depth


def test_depth_is_32fc1_z_depth_with_the_sensors_range(table_depth):
    assert table_depth.encoding == Image.DEPTH_ENCODING
    depth = table_depth.to_array()
    assert depth.shape == (ROBOT.camera_height_px, ROBOT.camera_width_px)
    assert depth.dtype == np.float32
    valid = depth[np.isfinite(depth)]
    assert valid.min() >= ROBOT.depth_range_min_m and valid.max() <= ROBOT.depth_range_max_m
    # the floor along the bottom row, below the table: z-depth = height / tan(angle below axis)
    bottom = ROBOT.camera_height_px - 1
    expected = ROBOT.camera_z_m * ROBOT.camera_f_px / (bottom - ROBOT.camera_cy_px)
    assert float(np.nanmedian(depth[bottom])) == pytest.approx(expected, abs=0.01)


def test_the_table_top_is_at_its_front_edge(table_depth):
    """`table`: a 1.2 m wide top 0.75 m high, its front edge 2.6 m ahead across y in ±0.6."""
    points = depth_points(
        table_depth.to_array(),
        0.0,
        CameraMount.of(ROBOT),
        FLOOR_MARGIN_M,
        ROBOT.body_height_m,
    )
    laser = LaserGeometry.of(ROBOT)
    ranges = virtual_scan(points, laser, ROBOT.laser_range_max_m)
    beams = np.isfinite(ranges).nonzero()[0]
    theta = laser.angle_min + beams * laser.angle_increment
    x = laser.x_m + ranges[beams] * np.cos(theta)
    y = ranges[beams] * np.sin(theta)
    across = np.abs(y) < 0.55
    assert across.sum() > 50
    assert np.abs(x[across] - 2.6).max() < EDGE_TOLERANCE_M


def test_depth_round_trips_as_a_message(table_depth):
    back = Image.decode(table_depth.encode())
    np.testing.assert_array_equal(back.to_array(), table_depth.to_array())
    assert back.step == ROBOT.camera_width_px * 4
