"""The laser: exact ray casting against known geometry, ROS conventions, seeded noise."""

from __future__ import annotations

import math

import numpy as np
import pytest

from common import params
from common.messages import LaserScan
from sim_bridge.scenario import load_scenario

BOX = {"type": "box", "position": [2.0, 0.5], "yaw_deg": 30.0, "size": [0.8, 0.5, 0.6]}
FAR_BOX = {"type": "box", "position": [11.5, -2.0], "size": [1.0, 1.0, 1.0]}  # > 10 m away


def beams(sim) -> tuple[np.ndarray, np.ndarray]:
    """The laser's origin (3,) and the world directions (N, 3) of its beams."""
    site = sim.model.site("base_laser_link").id
    r = sim.robot
    angles = r.laser_angle_min_rad + r.laser_angle_increment_rad * np.arange(r.laser_beams)
    local = np.stack([np.cos(angles), np.sin(angles), np.zeros_like(angles)], axis=1)
    return sim.data.site_xpos[site].copy(), local @ sim.data.site_xmat[site].reshape(3, 3).T


def ray_box(origin: np.ndarray, directions: np.ndarray, box: dict) -> np.ndarray:
    """Distance along each ray to a yawed box standing on the floor (slab method; inf: none)."""
    yaw = math.radians(box.get("yaw_deg", 0.0))
    c, s = math.cos(yaw), math.sin(yaw)
    to_box = np.array([[c, s, 0], [-s, c, 0], [0, 0, 1]])
    sx, sy, sz = box["size"]
    centre = np.array([*box["position"], sz / 2])
    o = to_box @ (origin - centre)
    d = directions @ to_box.T
    half = np.array([sx, sy, sz]) / 2
    with np.errstate(divide="ignore", invalid="ignore"):
        t1, t2 = (-half - o) / d, (half - o) / d
    t_near = np.nanmax(np.minimum(t1, t2), axis=1)
    t_far = np.nanmin(np.maximum(t1, t2), axis=1)
    return np.where((t_near <= t_far) & (t_near > 0), t_near, np.inf)


def test_scan_matches_exact_ray_box_geometry(make_sim, scenario_of) -> None:
    sim = make_sim(scenario_of([BOX, FAR_BOX], pose=(0.3, -0.2, 10.0)))
    origin, directions = beams(sim)
    exact = np.minimum(ray_box(origin, directions, BOX), ray_box(origin, directions, FAR_BOX))
    expected = np.where(exact <= sim.robot.laser_range_max_m, exact, np.inf)
    scan = sim.cast_scan()
    ranges = scan.ranges.astype(float)
    hits = np.isfinite(expected)
    assert hits.sum() > 50
    assert np.all(np.abs(ranges[hits] - expected[hits]) < 0.01)
    assert np.all(np.isposinf(ranges[~hits]))
    beyond = np.isfinite(exact) & (exact > sim.robot.laser_range_max_m)
    assert beyond.sum() > 5 and np.all(np.isposinf(ranges[beyond]))


def test_scan_message_follows_ros(make_sim, robot, scenario_of) -> None:
    scan = make_sim(scenario_of([BOX])).cast_scan()
    assert scan.ranges.size == robot.laser_beams == scan.beam_count
    assert scan.angle_min == robot.laser_angle_min_rad
    assert scan.angle_max == robot.laser_angle_max_rad
    assert (scan.range_min, scan.range_max) == (robot.laser_range_min_m, robot.laser_range_max_m)
    assert scan.header.frame_id == "base_laser_link"
    decoded = LaserScan.decode(scan.encode())
    np.testing.assert_array_equal(decoded.ranges, scan.ranges)


def test_laser_skips_robot_floor_and_tag(make_sim) -> None:
    """In the empty scene (tag only) no beam returns."""
    sim = make_sim(load_scenario("empty"))
    sim.set_head_target(1.0)
    for _ in range(50):
        sim.set_cmd_vel(0.5, 0.3)
        sim.step()
    assert np.all(np.isposinf(sim.cast_scan().ranges))


def test_table_laser_sees_only_the_legs(make_sim) -> None:
    sim = make_sim(load_scenario("table"))
    distance, geom = sim.laser_hits()
    origin, directions = beams(sim)
    hit = np.isfinite(distance)
    points = origin + distance[hit, None] * directions[hit]
    legs = [g for g in sim.obstacle_geoms if "_leg" in g]
    assert len(legs) == 4
    names = {sim.model.geom(int(g)).name for g in geom[hit]}
    assert names <= set(legs) and len(names) >= 2
    axes = np.array([sim.data.geom(g).xpos[:2] for g in legs])
    radius = sim.model.geom(legs[0]).size[0]
    off_circle = np.abs(np.linalg.norm(points[:, None, :2] - axes[None], axis=2) - radius)
    assert np.all(off_circle.min(axis=1) < 0.01)


def test_noise_is_seeded_gaussian(make_sim, sim_params, scenario_of) -> None:
    noisy = params.replace(sim_params, laser_noise_std_m=0.01, realism_seed=7)
    scenario = scenario_of([BOX])
    exact = make_sim(scenario).cast_scan().ranges.astype(float)
    first = make_sim(scenario, params=noisy).cast_scan().ranges.astype(float)
    again = make_sim(scenario, params=noisy).cast_scan().ranges.astype(float)
    np.testing.assert_array_equal(first, again)
    hit = np.isfinite(exact)
    error = first[hit] - exact[hit]
    assert np.std(error) == pytest.approx(0.01, rel=0.3)
    assert abs(np.mean(error)) < 0.004
    assert np.all(np.isposinf(first[~hit]))
