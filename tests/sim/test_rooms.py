"""Random rooms (``reactive-nav rooms``): deterministic files that load, every constraint holds
on 30 rooms, and the solvability checks themselves tell a blocked room from an open one."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from common.params import ParamError
from common.robot import Robot
from sim_bridge import rooms
from sim_bridge.scenario import OBSTACLE_TYPES, Scenario, load_scenario

SEED = 7
COUNT = 30
GOAL = (6.0 - 1.2 - 0.12, 0.0)  # the catalogue tag's goal base pose: standoff and Δ before it


@pytest.fixture(scope="module")
def params() -> rooms.RoomParams:
    return rooms.load_room_params()


@pytest.fixture(scope="module")
def written(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("rooms")
    assert rooms.main(["--count", str(COUNT), "--seed", str(SEED), "--out", str(out)]) == 0
    return out


@pytest.fixture(scope="module")
def scenarios(written: Path) -> dict[str, Scenario]:
    return {p.name: load_scenario(p) for p in sorted(written.glob("room_*.toml"))}


def _files(out: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(out.iterdir())}


def _wall(start: tuple[float, float], end: tuple[float, float]) -> dict[str, Any]:
    return {"type": "wall", "from": list(start), "to": list(end), "thickness": 0.2, "height": 0.9}


def test_writes_the_rooms_and_their_index(written: Path) -> None:
    names = [f"room_{i:03d}.toml" for i in range(COUNT)]
    assert sorted(p.name for p in written.glob("*.toml")) == names
    index = json.loads((written / rooms.INDEX_FILE).read_text())
    assert index["seed"] == SEED
    assert list(index["rooms"]) == names
    for room in index["rooms"].values():
        assert math.isfinite(room["shortest_path_m"])
        assert room["shortest_path_m"] >= room["straight_m"]


def test_every_file_loads_as_written(scenarios: dict[str, Scenario], written: Path) -> None:
    assert len(scenarios) == COUNT
    for file, scenario in scenarios.items():
        assert scenario.name == Path(file).stem
        assert scenario.description.startswith(f"Random room {int(scenario.name[5:])} of seed")
        assert scenario.timeout_s > 0
        text = (written / file).read_text()
        data = rooms.room_data(
            scenario.name,
            scenario.description,
            _target_table(scenario),
            [_obstacle_table(o) for o in scenario.obstacles],
            rooms.load_room_params(),
        )
        assert rooms.room_toml(data) == text  # the writer round-trips what the loader reads


def _target_table(scenario: Scenario) -> dict[str, Any]:
    t = scenario.target
    return {
        "position": list(t.position),
        "yaw_deg": t.yaw_deg,
        "size": t.size,
        "id": t.id,
        "standoff": t.standoff,
    }


def _obstacle_table(obstacle: Any) -> dict[str, Any]:
    if obstacle.type == "cylinder":
        keys = ("position", "radius", "height")
    elif obstacle.type == "sphere":
        keys = ("position", "radius")
    elif obstacle.type == "wall":
        return {
            "type": "wall",
            "from": list(obstacle.start),
            "to": list(obstacle.end),
            "thickness": obstacle.thickness,
            "height": obstacle.height,
        }
    else:
        keys = ("position", "yaw_deg", "size")
    table = {"type": obstacle.type}
    for key in keys:
        value = getattr(obstacle, key)
        table[key] = list(value) if isinstance(value, tuple) else value
    return table


def test_every_constraint_holds(
    scenarios: dict[str, Scenario], written: Path, robot: Robot, params: rooms.RoomParams
) -> None:
    index = json.loads((written / rooms.INDEX_FILE).read_text())["rooms"]
    clear = robot.footprint_radius_m + params.clear_margin_m
    for file, scenario in scenarios.items():
        assert rooms.room_problems(scenario, robot, params) == [], file
        assert scenario.robot.pose == (0.0, 0.0, 0.0) and scenario.robot.head_deg == 0.0
        tx, ty, tz = scenario.target.position
        assert 5.0 <= math.hypot(tx, ty) <= 8.0
        assert abs(math.degrees(math.atan2(ty, tx))) <= params.tag_bearing_deg
        assert tz == robot.camera_z_m
        assert (scenario.target.size, scenario.target.standoff) == (0.5, 1.2)
        assert 1 <= len(scenario.obstacles) <= 4
        assert max(rooms.obstacle_top_m(o) for o in scenario.obstacles) <= 0.95
        assert rooms.on_the_line(scenario, robot, params)
        start, goal = rooms.start_xy(scenario), rooms.goal_xy(scenario, robot)
        assert rooms.crosses(scenario.obstacles[0], start, goal)
        for obstacle in scenario.obstacles:
            assert rooms.clearance_m(obstacle, start) >= clear
            assert rooms.clearance_m(obstacle, goal) >= clear
        assert rooms.corridor_exists(scenario, robot, 1.2, params.cell_m, params.room_margin_m)
        path = rooms.room_path_m(scenario, robot, params)
        assert math.dist(start, goal) <= path < math.inf
        assert index[file]["shortest_path_m"] == round(path, 3)


def test_every_type_appears(scenarios: dict[str, Scenario]) -> None:
    kinds = {o.type for s in scenarios.values() for o in s.obstacles}
    assert kinds == set(OBSTACLE_TYPES)
    blockers = [s.obstacles[0].type for s in scenarios.values()]
    assert blockers[: len(OBSTACLE_TYPES)] == list(OBSTACLE_TYPES)


def test_same_seed_same_bytes_and_room_k_ignores_the_count(written: Path, tmp_path: Path) -> None:
    assert rooms.main(["--count", "3", "--seed", str(SEED), "--out", str(tmp_path / "a")]) == 0
    again = _files(tmp_path / "a")
    first = _files(written)
    for name in ("room_000.toml", "room_001.toml", "room_002.toml"):
        assert again[name] == first[name]
    assert rooms.main(["--count", "3", "--seed", str(SEED), "--out", str(tmp_path / "b")]) == 0
    assert _files(tmp_path / "b") == again
    assert rooms.main(["--count", "3", "--seed", str(SEED + 1), "--out", str(tmp_path / "c")]) == 0
    other = _files(tmp_path / "c")
    assert all(other[name] != again[name] for name in again)


def test_a_second_run_removes_the_rooms_beyond_its_count(tmp_path: Path) -> None:
    assert rooms.main(["--count", "3", "--out", str(tmp_path)]) == 0
    (tmp_path / "notes.toml").write_text("")
    assert rooms.main(["--count", "2", "--out", str(tmp_path)]) == 0
    assert sorted(p.name for p in tmp_path.glob("*.toml")) == [
        "notes.toml",
        "room_000.toml",
        "room_001.toml",
    ]
    assert list(json.loads((tmp_path / rooms.INDEX_FILE).read_text())["rooms"]) == [
        "room_000.toml",
        "room_001.toml",
    ]


@pytest.mark.parametrize("count", ["0", "-3", "two"])
def test_a_bad_count_exits_2(count: str, tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    with pytest.raises(SystemExit) as exit_:
        rooms.main(["--count", count, "--out", str(tmp_path / "x")])
    assert exit_.value.code == 2
    assert "--count: expected a whole number >= 1" in capsys.readouterr().err
    assert not (tmp_path / "x").exists()


def test_a_wall_across_the_room_is_unsolvable(
    scenario_of: Any, robot: Robot, params: rooms.RoomParams
) -> None:
    scenario = scenario_of([_wall((3.0, -20.0), (3.0, 20.0))])
    cell, margin = params.cell_m, params.room_margin_m
    assert not rooms.corridor_exists(scenario, robot, 1.2, cell, margin)
    assert rooms.shortest_path_m(scenario, robot, 0.32, cell, margin) == math.inf
    assert rooms.room_problems(scenario, robot, params)


@pytest.mark.parametrize(("gap", "corridor"), [(1.0, False), (2.0, True)])
def test_a_gap_passes_a_corridor_only_when_wide_enough(
    gap: float, corridor: bool, scenario_of: Any, robot: Robot, params: rooms.RoomParams
) -> None:
    """Two walls across the room, their ends ``gap`` apart on the straight line."""
    half = gap / 2
    scenario = scenario_of([_wall((3.0, half), (3.0, 20.0)), _wall((3.0, -half), (3.0, -20.0))])
    cell, margin = params.cell_m, params.room_margin_m
    assert rooms.corridor_exists(scenario, robot, 1.2, cell, margin) is corridor
    path = rooms.shortest_path_m(scenario, robot, 0.32, cell, margin)  # the robot fits in both
    assert math.dist((0.0, 0.0), GOAL) <= path < math.dist((0.0, 0.0), GOAL) * 1.01


def test_an_empty_room_s_shortest_path_is_the_straight_line(
    scenario_of: Any, robot: Robot, params: rooms.RoomParams
) -> None:
    for target in ({}, {"position": [5.0, 3.0, 1.1], "yaw_deg": -149.0}):
        scenario = scenario_of([], target=target)
        straight = math.dist(rooms.start_xy(scenario), rooms.goal_xy(scenario, robot))
        path = rooms.room_path_m(scenario, robot, params)
        assert straight <= path < straight + 1e-6  # string pulling undoes the grid's staircase


def test_a_table_top_is_an_obstacle(scenario_of: Any, robot: Robot) -> None:
    """The laser sees only the legs, but the robot is taller than the table."""
    table = {"type": "table", "position": [3.0, 0.0], "size": [1.2, 0.8, 0.75]}
    grid = rooms.occupancy_grid(scenario_of([table]), robot, 0.0, 0.05, 1.0)
    assert not grid.is_free((3.0, 0.0))  # between the legs, under the top
    assert grid.is_free((3.0, 0.6))
    floating = {"type": "sphere", "position": [3.0, 0.0], "radius": 0.2, "z": 2.0}
    grid = rooms.occupancy_grid(scenario_of([floating]), robot, 0.0, 0.05, 1.0)
    assert grid.is_free((3.0, 0.0))  # above the robot's top


def test_the_grid_keeps_every_cell_of_a_thin_leg(scenario_of: Any, robot: Robot) -> None:
    cylinder = {"type": "cylinder", "position": [2.01, 0.013], "radius": 0.01, "height": 0.5}
    grid = rooms.occupancy_grid(scenario_of([cylinder]), robot, 0.0, 0.05, 1.0)
    assert grid.occupied.sum() >= 1
    assert not grid.is_free((2.01, 0.013))


def test_an_obstacle_near_the_tag_hides_it_from_the_start(
    scenario_of: Any, robot: Robot, params: rooms.RoomParams
) -> None:
    """0.95 m is below the camera, not below every ray to the tag's lower edge."""
    box = {"type": "box", "position": [5.2, 0.0], "size": [0.2, 0.6, 0.95]}
    scenario = scenario_of([box])
    face = rooms.tag_face_points(scenario, params.tag_view_margin_m)
    start = rooms.camera_xy(0.0, 0.0, 0.0, robot)
    goal = rooms.camera_xy(*scenario.target.goal_base_pose(robot), robot)
    assert rooms.hides_tag(scenario.obstacles[0], start, face, robot.camera_z_m)
    assert not rooms.hides_tag(scenario.obstacles[0], goal, face, robot.camera_z_m)
    low = scenario_of([{**box, "position": [2.0, 0.0]}])
    assert not rooms.hides_tag(low.obstacles[0], start, face, robot.camera_z_m)


def test_segment_interval_and_clearance(scenario_of: Any) -> None:
    box = scenario_of([{"type": "box", "position": [2.0, 0.0], "yaw_deg": 45.0, "size": [1, 1, 1]}])
    (fp,) = rooms.footprints(box.obstacles[0])
    t0, t1 = rooms.segment_interval(fp, (0.0, 0.0), (4.0, 0.0))
    assert (4 * t0, 4 * t1) == pytest.approx((2 - math.sqrt(0.5), 2 + math.sqrt(0.5)))
    assert rooms.segment_interval(fp, (0.0, 1.0), (4.0, 1.0)) is None
    assert rooms.clearance_m(box.obstacles[0], (0.0, 0.0)) == pytest.approx(2 - math.sqrt(0.5))
    ball = scenario_of([{"type": "sphere", "position": [2.0, 0.3], "radius": 0.4}]).obstacles[0]
    (fp,) = rooms.footprints(ball)
    t0, t1 = rooms.segment_interval(fp, (0.0, 0.0), (4.0, 0.0))
    assert (4 * t0, 4 * t1) == pytest.approx((2 - math.sqrt(0.07), 2 + math.sqrt(0.07)))
    distances = rooms.footprint_distance(fp, np.array([2.0, 3.0]), np.array([0.3, 0.3]))
    assert distances == pytest.approx([0.0, 0.6])


def test_the_parameters_are_checked() -> None:
    assert rooms.load_room_params().max_height_m == 0.95
    with pytest.raises(ParamError, match="box_height_m"):
        rooms.load_room_params({"box_height_m": [0.3, 1.2]})
    with pytest.raises(ParamError, match="sphere_radius_m"):
        rooms.load_room_params({"sphere_radius_m": [0.2, 0.5]})
    with pytest.raises(ParamError, match="table_width_m"):
        rooms.load_room_params({"table_width_m": [1.0, 0.6]})
    with pytest.raises(ParamError, match="obstacle_count"):
        rooms.load_room_params({"obstacle_count": [0, 4]})


def test_an_impossible_room_is_a_clear_error(robot: Robot) -> None:
    narrow = rooms.load_room_params(
        {"corridor_width_m": 20.0, "obstacle_tries": 2, "room_tries": 3}
    )
    with pytest.raises(rooms.RoomError, match="no valid room in 3 tries"):
        rooms.generate_room(0, 3, robot, narrow)


HARD_SEED, HARD_COUNT = 11, 8


@pytest.fixture(scope="module")
def hard(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("hard")
    argv = ["--count", str(HARD_COUNT), "--seed", str(HARD_SEED), "--out", str(out)]
    assert rooms.main([*argv, "--difficulty", "hard"]) == 0
    return out


def test_hard_rooms_are_crowded_narrow_and_turned_yet_solvable(hard: Path, robot: Robot) -> None:
    """``--difficulty hard``: rooms_hard.toml over rooms.toml. Every room holds every check
    at the hard values: 4-8 obstacles and 1-2 walls near the goal, a corridor only 0.8 m
    wide required (and found), the tag turned up to 60°; and together they are harder than
    the normal rooms: more obstacles, some gap under 1.2 m, some tag turned past 10°."""
    p = rooms.load_room_params(difficulty="hard")
    assert (p.obstacle_count, p.corridor_width_m, p.tag_yaw_jitter_deg) == ([4, 8], 0.8, 60.0)
    index = json.loads((hard / rooms.INDEX_FILE).read_text())
    assert index["difficulty"] == "hard"
    narrow = turned = 0
    for file in sorted(hard.glob("room_*.toml")):
        scenario = load_scenario(file)
        assert rooms.room_problems(scenario, robot, p) == [], file.name
        assert 5 <= len(scenario.obstacles) <= 10
        goal = rooms.goal_xy(scenario, robot)
        near = [
            o for o in scenario.obstacles if o.type == "wall" and rooms.clearance_m(o, goal) < 1.5
        ]
        assert near, f"{file.name}: no wall near the goal"
        narrow += not rooms.corridor_exists(scenario, robot, 1.2, p.cell_m, p.room_margin_m)
        x, y, _ = scenario.target.position
        back = math.degrees(math.atan2(-y, -x))
        turned += abs((scenario.target.yaw_deg - back + 180) % 360 - 180) > 10
    assert narrow >= 1 and turned >= HARD_COUNT // 2, (narrow, turned)


def test_a_difficulty_is_a_file_over_the_normal_one() -> None:
    normal, hard_p = rooms.load_room_params(), rooms.load_room_params(difficulty="hard")
    assert normal.goal_walls == [0, 0] and hard_p.goal_walls == [1, 2]
    assert hard_p.box_side_m == normal.box_side_m  # what the file does not name stays
    over = rooms.load_room_params(["corridor_width_m=1.0"], difficulty="hard")
    assert over.corridor_width_m == 1.0  # an override over both
