"""Scenario files: the catalogue loads and steps cleanly; a bad file is one clear error."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from sim_bridge import world
from sim_bridge.scenario import (
    CATALOGUE_DIR,
    PROP_TYPES,
    Prop,
    ScenarioError,
    Sphere,
    Wall,
    catalogue,
    load_scenario,
    resolve,
)

CATALOGUE = (
    "armchair",
    "box",
    "box_rotated",
    "concave",
    "empty",
    "sphere",
    "table",
    "table_chair",
    "two_cylinders",
    "two_l_sofas",
)

NO_OBSTACLES = """
name = "good"
description = "a valid file"
timeout_s = 60

[robot]
pose = [0.0, 0.0, 0.0]

[target]
position = [6.0, 0.0, 1.1]
yaw_deg = 180.0
size = 0.5
id = 0
standoff = 1.2
"""
GOOD = (
    NO_OBSTACLES
    + """
[[obstacles]]
type = "box"
position = [3.0, 0.0]
size = [0.5, 0.5, 0.5]

[[obstacles]]
type = "sphere"
position = [2.0, 1.0]
radius = 0.3

[[obstacles]]
type = "wall"
from = [0.0, 2.0]
to = [4.0, 2.0]
thickness = 0.1
height = 1.0
"""
)


def write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "scene.toml"
    path.write_text(text, encoding="utf-8")
    return path


def test_catalogue_is_the_thesis_scenes() -> None:
    assert catalogue() == CATALOGUE


@pytest.mark.parametrize("name", CATALOGUE)
def test_catalogue_scene_loads_and_steps_1s_without_warnings(name: str, make_sim) -> None:
    scenario = load_scenario(name)
    assert scenario.name == name and scenario.description and scenario.timeout_s > 0
    sim = make_sim(scenario)
    for _ in range(round(1.0 / sim.params.control_period_s)):
        sim.set_cmd_vel(0.3, 0.2)
        tick = sim.step()
    assert sim.warnings() == {}
    assert not tick.truth.contacts
    assert tick.truth.clearance_m > 0


@pytest.mark.parametrize("name", [n for n in CATALOGUE if n != "empty"])
def test_driving_straight_at_the_tag_collides(name: str, make_sim) -> None:
    """The obstacles stand on the straight line from the start to the tag
    (docs/scenarios.md#catalogue)."""
    sim = make_sim(load_scenario(name))
    goal_x = sim.scenario.target.position[0] - sim.scenario.target.standoff
    tick = sim.sample()
    while not tick.truth.contacts and tick.truth.pose[0] < goal_x:
        sim.set_cmd_vel(sim.robot.max_linear_mps, 0.0)
        tick = sim.step()
    assert tick.truth.contacts, f"reached x = {tick.truth.pose[0]:.2f} m without a collision"
    assert all(c.startswith(world.OBSTACLE_PREFIX) for c in tick.truth.contacts)


def test_good_file_parses(tmp_path: Path) -> None:
    s = load_scenario(write(tmp_path, GOOD))
    box, sphere, wall = s.obstacles
    assert box == Prop("box", (3.0, 0.0), 0.0, (0.5, 0.5, 0.5))
    assert sphere == Sphere((2.0, 1.0), 0.3, 0.3)  # resting on the floor by default
    assert wall == Wall((0.0, 2.0), (4.0, 2.0), 0.1, 1.0)
    assert s.robot.head_deg == 0.0 and s.target.yaw_rad == pytest.approx(math.pi)


BAD = [
    ('type = "box"', 'type = "pyramid"', "obstacles[0].type", "expected one of box"),
    ("radius = 0.3", "radius = 0.3\ncolour = 1", "obstacles[1].colour", "unknown key"),
    ("size = 0.5\n", "", "target.size", "missing field"),
    ("id = 0", 'id = "zero"', "target.id", "expected an integer"),
    ("size = [0.5, 0.5, 0.5]", "size = [0.5, -0.5, 0.5]", "obstacles[0].size", "> 0"),
    ("size = [0.5, 0.5, 0.5]", "size = [0.5, 0.5]", "obstacles[0].size", "3 numbers"),
    ("thickness = 0.1", "thickness = 0", "obstacles[2].thickness", "> 0"),
    ("pose = [0.0, 0.0, 0.0]", "pose = [0.0, 0.0, true]", "robot.pose", "3 numbers"),
    ("timeout_s = 60", "timeout_s = 60\nspeed = 2", "speed", "unknown key"),
    ("timeout_s = 60", 'timeout_s = "long"', "timeout_s", "expected a number > 0"),
    ("to = [4.0, 2.0]", "to = [0.0, 2.0]", "obstacles[2].to", "other than from"),
    ("[robot]", "robot = 3\n[robo]", "robot", "expected a table"),
]


@pytest.mark.parametrize(("old", "new", "field", "reason"), BAD)
def test_bad_file_names_file_and_field(
    tmp_path: Path, old: str, new: str, field: str, reason: str
) -> None:
    assert old in GOOD
    path = write(tmp_path, GOOD.replace(old, new, 1))
    with pytest.raises(ScenarioError) as caught:
        load_scenario(path)
    message = str(caught.value)
    assert message.startswith(f"{path}: {field}: "), message
    assert reason in message
    assert caught.value.field == field


def test_not_toml_and_unknown_name(tmp_path: Path) -> None:
    with pytest.raises(ScenarioError, match="not valid TOML"):
        load_scenario(write(tmp_path, "name = "))
    with pytest.raises(ScenarioError, match="catalogue"):
        load_scenario("no_such_scene")
    with pytest.raises(ScenarioError, match="file not found"):
        load_scenario(tmp_path / "missing.toml")


def test_resolve_name_or_file(tmp_path: Path) -> None:
    assert resolve("armchair") == CATALOGUE_DIR / "armchair.toml"
    path = write(tmp_path, GOOD)
    assert resolve(str(path)) == path


@pytest.mark.parametrize("kind", PROP_TYPES)
def test_furniture_fills_its_size_box(kind: str) -> None:
    """Every part lies inside the piece's size box, and together they span all of it."""
    size = (1.1, 0.7, 0.8)
    _, _, parts = world.obstacle_parts(Prop(kind, (0.0, 0.0), 0.0, size))
    low = [math.inf] * 3
    high = [-math.inf] * 3
    for part in parts:
        half = part.size if part.shape == "box" else (part.size[0], part.size[0], part.size[1])
        for axis in range(3):
            low[axis] = min(low[axis], part.centre[axis] - half[axis])
            high[axis] = max(high[axis], part.centre[axis] + half[axis])
    expected_low = (-size[0] / 2, -size[1] / 2, 0.0)
    expected_high = (size[0] / 2, size[1] / 2, size[2])
    assert low == pytest.approx(expected_low) and high == pytest.approx(expected_high)


def test_table_and_chair_are_legs_below_the_laser(robot) -> None:
    """At the laser's height a table and a chair are four legs and nothing else."""
    for kind, size in (("table", (1.2, 0.8, 0.75)), ("chair", (0.45, 0.45, 0.9))):
        _, _, parts = world.obstacle_parts(Prop(kind, (0.0, 0.0), 0.0, size))
        at_laser = [
            p.name
            for p in parts
            if abs(robot.laser_z_m - p.centre[2]) <= (p.size[2] if p.shape == "box" else p.size[1])
        ]
        assert sorted(at_laser) == ["leg0", "leg1", "leg2", "leg3"], kind


@pytest.mark.parametrize(
    ("obstacle", "expected"),
    [
        (
            'type = "box"\nposition = [0.1, 0.0]\nsize = [0.4, 0.4, 0.5]',
            "obstacles[0] (box at (0.1, 0)) overlaps the robot's start footprint",
        ),
        (
            'type = "cylinder"\nposition = [4.7, 0.1]\nradius = 0.2\nheight = 1.0',
            "obstacles[0] (cylinder at (4.7, 0.1)) overlaps the goal pose's footprint",
        ),
        (
            'type = "box"\nposition = [6.0, 0.0]\nsize = [0.3, 0.3, 1.5]',
            "obstacles[0] (box at (6, 0)) overlaps the tag (id 0)",
        ),
    ],
    ids=["start", "goal", "tag"],
)
def test_an_obstacle_on_the_start_goal_or_tag_is_refused_naming_both(
    tmp_path: Path, robot, obstacle: str, expected: str
) -> None:
    from common.scenario_file import ScenarioError
    from sim_bridge.rooms import check_placement
    from sim_bridge.scenario import load_scenario

    path = tmp_path / "overlap.toml"
    path.write_text(NO_OBSTACLES + "[[obstacles]]\n" + obstacle + "\n")
    with pytest.raises(ScenarioError) as error:
        check_placement(load_scenario(path), robot)
    assert str(path) in str(error.value)
    assert expected in str(error.value)


def test_a_shelf_above_the_robot_is_no_overlap(tmp_path: Path, robot) -> None:
    from sim_bridge.rooms import placement_problems
    from sim_bridge.scenario import load_scenario

    path = tmp_path / "shelf.toml"
    shelf = 'type = "sphere"\nposition = [0.0, 0.0]\nradius = 0.1\nz = 2.0'
    path.write_text(NO_OBSTACLES + "[[obstacles]]\n" + shelf + "\n")
    assert placement_problems(load_scenario(path), robot) == []
