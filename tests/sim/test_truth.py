"""Ground truth: poses, clearance to the nearest obstacle surface, collisions."""

from __future__ import annotations

import math

import numpy as np
import pytest

from common.messages import SimTruth

BOX = {"type": "box", "position": [2.0, 0.0], "size": [0.6, 0.6, 0.6]}


def test_clearance_is_the_exact_gap(make_sim, scenario_of, robot) -> None:
    sim = make_sim(scenario_of([BOX]))
    expected = 2.0 - 0.3 - robot.footprint_radius_m
    assert sim.truth().clearance_m == pytest.approx(expected, abs=1e-3)
    side = make_sim(scenario_of([BOX], pose=(2.0, 1.0, 0.0)))  # beside the box
    assert side.truth().clearance_m == pytest.approx(1.0 - 0.3 - robot.footprint_radius_m, abs=1e-3)


def test_no_obstacle_is_infinite_clearance(make_sim, scenario_of) -> None:
    truth = make_sim(scenario_of()).truth()
    assert truth.clearance_m == math.inf and truth.contacts == [] and not truth.collision


def test_driving_into_a_box_is_a_collision(make_sim, scenario_of) -> None:
    sim = make_sim(scenario_of([BOX]))
    history = []
    for _ in range(1000):
        sim.set_cmd_vel(0.3, 0.0)
        truth = sim.step().truth
        history.append(truth)
        if truth.collision:
            break
    assert truth.contacts == ["obstacle0_box"]
    clearance = np.array([t.clearance_m for t in history])
    assert np.all(np.diff(clearance[:-1]) < 0)  # closing in
    assert clearance[-2] < 0.005  # ~0 just before the contact
    assert clearance[-1] == 0.0
    assert SimTruth.decode(truth.encode()).contacts == ["obstacle0_box"]


def test_driving_under_a_table_top_is_a_collision(make_sim, scenario_of) -> None:
    """The laser sees only the legs, but the 1.2 m body hits the 0.75 m top between them."""
    table = {"type": "table", "position": [1.2, 0.0], "yaw_deg": 90.0, "size": [1.2, 0.8, 0.75]}
    sim = make_sim(scenario_of([table]))
    for _ in range(500):
        sim.set_cmd_vel(0.3, 0.0)
        truth = sim.step().truth
        if truth.collision:
            break
    assert truth.contacts == ["obstacle0_table_top"]


def test_poses_agree_with_the_robot_geometry(make_sim, scenario_of, robot) -> None:
    sim = make_sim(scenario_of(pose=(1.0, -2.0, 30.0), head_deg=-40.0))
    truth = sim.truth()
    x, y, yaw = truth.pose
    assert (x, y) == pytest.approx((1.0, -2.0), abs=1e-6)
    assert yaw == pytest.approx(math.radians(30.0), abs=1e-6)
    assert truth.head_pan == pytest.approx(math.radians(-40.0), abs=1e-6)
    cx, cy, cz, heading = truth.camera
    delta = robot.head_delta_m
    assert (cx, cy) == pytest.approx((x + delta * math.cos(yaw), y + delta * math.sin(yaw)))
    assert cz == pytest.approx(robot.camera_z_m, abs=1e-3)
    assert heading == pytest.approx(yaw + truth.head_pan, abs=1e-6)
