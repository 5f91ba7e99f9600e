"""Fixtures of the sim tests: the robot, the sim's parameters, scenarios built in code."""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")  # before anything imports mujoco's renderer

from collections.abc import Iterator
from typing import Any

import pytest

from common.robot import Robot, load_robot
from sim_bridge.params import SimParams, load_sim_params
from sim_bridge.scenario import Scenario, parse_scenario
from sim_bridge.sim import Simulation


@pytest.fixture(scope="session")
def robot() -> Robot:
    return load_robot()


@pytest.fixture(scope="session")
def sim_params() -> SimParams:
    return load_sim_params()


def _scenario_of(
    obstacles: list[dict[str, Any]] | None = None,
    pose: tuple[float, float, float] = (0.0, 0.0, 0.0),
    head_deg: float = 0.0,
    target: dict[str, Any] | None = None,
) -> Scenario:
    """A scenario made in code: the catalogue's tag (or ``target``'s fields instead), the given
    robot start and obstacles."""
    data: dict[str, Any] = {
        "name": "test",
        "timeout_s": 60.0,
        "robot": {"pose": list(pose), "head_deg": head_deg},
        "target": {
            "position": [6.0, 0.0, 1.1],
            "yaw_deg": 180.0,
            "size": 0.5,
            "id": 0,
            "standoff": 1.2,
        },
        "obstacles": obstacles or [],
    }
    data["target"].update(target or {})
    return parse_scenario(data, "<test>")


@pytest.fixture(scope="session")
def scenario_of() -> Any:
    """``scenario_of(obstacles, pose, head_deg, target)``: a scenario made in code."""
    return _scenario_of


@pytest.fixture
def make_sim(robot: Robot, sim_params: SimParams) -> Iterator[Any]:
    """``make_sim(scenario, camera=False, **options)``: a Simulation, closed after the test."""
    made: list[Simulation] = []

    def make(
        scenario: Scenario, camera: bool = False, params: SimParams = sim_params, **options: Any
    ):
        sim = Simulation(scenario, robot, params, camera=camera, **options)
        made.append(sim)
        return sim

    yield make
    for sim in made:
        sim.close()
