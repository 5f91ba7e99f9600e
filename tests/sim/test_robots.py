"""Several robots in one world (issue 16, item 2): the ``[[robots]]`` scene, the model with each
robot's names prefixed, each robot's sensors seeing the others and not itself, commands reaching
only their robot, and collisions between robots in each one's truth."""

from __future__ import annotations

import math
import tomllib

import mujoco
import numpy as np
import pytest

from common.robot import load_robot
from sim_bridge import robot as robot_mjcf
from sim_bridge import world
from sim_bridge.rooms import check_placement
from sim_bridge.scenario import (
    ROBOTS_DIR,
    ScenarioError,
    load_scenario,
    parse_scenario,
    robot_scenes,
)
from sim_bridge.sim import Simulation

SWAP = "swap_doorway"


def swap_data() -> dict:
    return tomllib.loads((ROBOTS_DIR / f"{SWAP}.toml").read_text())


def test_the_shipped_scenes_load_and_are_placed() -> None:
    robot = load_robot()
    assert set(robot_scenes()) >= {"swap_doorway", "four_crossing"}
    for name in robot_scenes():
        scenario = load_scenario(name)
        check_placement(scenario, robot)
        assert scenario.several
        assert len({e.target.id for e in scenario.robots}) == len(scenario.robots)
    assert len(load_scenario("four_crossing").robots) == 4


def test_a_one_robot_scene_is_one_unnamed_robot() -> None:
    scenario = load_scenario("armchair")
    assert not scenario.several
    assert [e.name for e in scenario.robots] == [""]
    assert scenario.robot.pose == (0.0, 0.0, 0.0) and scenario.target.id == 0


@pytest.mark.parametrize(
    ("change", "field", "reason"),
    [
        (lambda d: d.update(robot={"pose": [0, 0, 0]}), "robot", "not both"),
        (lambda d: d.update(robots=[]), "robots", "at least one"),
        (lambda d: d["robots"][1].update(name="west"), "robots[1].name", "already a robot"),
        (lambda d: d["robots"][1]["target"].update(id=1), "robots[1].target.id", "tag 1"),
        (lambda d: d["robots"][0].update(name="a/b"), "robots[0].name", "one namespace"),
        (lambda d: d["robots"][0].update(name="a b"), "robots[0].name", "letters"),
        (lambda d: d["robots"][0].pop("name"), "robots[0].name", "missing"),
        (lambda d: d["robots"][0]["target"].pop("size"), "robots[0].target.size", "missing"),
    ],
)
def test_a_bad_robots_entry_names_the_field(change, field, reason) -> None:
    data = swap_data()
    change(data)
    with pytest.raises(ScenarioError) as error:
        parse_scenario(data, "swap.toml")
    assert error.value.source == "swap.toml"
    assert error.value.field == field
    assert reason in error.value.reason


def test_robots_overlapping_at_their_starts_are_refused() -> None:
    data = swap_data()
    data["robots"][1]["pose"] = [-2.0, -0.3, 0.0]
    scenario = parse_scenario(data, "swap.toml")
    with pytest.raises(ScenarioError, match="robots 'west' and 'east' overlap"):
        check_placement(scenario, load_robot())


def test_each_robot_is_the_one_robot_model_under_its_prefix(sim_params) -> None:
    robot = load_robot()
    one = world.build_model(load_scenario("empty"), robot, sim_params)
    several = world.build_model(load_scenario(SWAP), robot, sim_params)
    for prefix in ("west/", "east/"):
        for i in range(one.nbody):
            name = one.body(i).name
            if name == "world":
                continue
            other = several.body(prefix + name)
            assert other.mass == pytest.approx(one.body(i).mass)
            assert np.allclose(other.inertia, one.body(i).inertia)
        for i in range(one.njnt):
            joint = several.joint(prefix + one.joint(i).name)
            assert np.allclose(joint.range, one.joint(i).range)
        for i in range(one.nu):
            actuator = several.actuator(prefix + one.actuator(i).name)
            assert np.allclose(actuator.gainprm, one.actuator(i).gainprm)
            assert np.allclose(actuator.ctrlrange, one.actuator(i).ctrlrange)
        shell = several.geom(prefix + robot_mjcf.FOOTPRINT_GEOM)
        assert shell.group[0] == world.ROBOT_SHELL_GROUP
        assert shell.contype[0] == robot_mjcf.BODY_BIT


def test_each_laser_sees_the_other_robots_and_not_itself(sim_params) -> None:
    with Simulation(load_scenario("four_crossing"), load_robot(), sim_params, camera=False) as sim:
        names = [e.name for e in sim.scenario.robots]
        for i, name in enumerate(names):
            _, geoms = sim.laser_hits(i)
            seen = {sim.model.geom(int(g)).name for g in geoms if g >= 0}
            robots_seen = {n.split("/")[0] for n in seen if "/" in n}
            assert robots_seen == set(names) - {name}


def test_a_camera_sees_the_robot_in_front_of_it(sim_params) -> None:
    with Simulation(load_scenario(SWAP), load_robot(), sim_params) as sim:
        east = sim.data.joint("east/root")
        east.qpos[:3] = (-0.6, -0.35, 0.0)  # 1.6 m in front of west's camera
        mujoco.mj_forward(sim.model, sim.data)
        seen = sim.render_image(0).to_array()
        east.qpos[:3] = (2.2, 1.5, 0.0)  # in the east room, behind the partition
        mujoco.mj_forward(sim.model, sim.data)
        unseen = sim.render_image(0).to_array()
        changed = np.any(seen != unseen, axis=2)
        cols = np.nonzero(changed)[1]
        assert changed.mean() > 0.05  # a body 0.54 m wide at 1.6 m: a broad grey column
        assert abs(cols.mean() - 320) < 60  # straight ahead


def test_a_command_drives_its_own_robot_only(sim_params) -> None:
    with Simulation(load_scenario(SWAP), load_robot(), sim_params, camera=False) as sim:
        for _ in range(100):
            sim.set_cmd_vel(0.5, 0.0, index=1)
            sim.set_cmd_vel(0.0, 0.0, index=0)
            sim.advance()
        west, east = (t.truth for t in sim.sample_all())
        assert math.hypot(west.pose[0] + 2.2, west.pose[1] + 0.35) < 0.005
        assert east.pose[0] < 2.2 - 0.3  # east drives along -x, its heading
        assert east.velocity[0] > 0.3


def test_two_robots_meeting_collide_in_both_truths(sim_params) -> None:
    """Head on through the gap: each one's truth names the other's footprint, clearance 0."""
    data = swap_data()
    data["robots"][0]["pose"] = [-2.2, 0.05, 0.0]
    data["robots"][1]["pose"] = [2.2, -0.05, 180.0]
    scenario = parse_scenario(data, "swap.toml")
    with Simulation(scenario, load_robot(), sim_params, camera=False) as sim:
        clearances = []
        for _ in range(1000):
            for i in (0, 1):
                sim.set_cmd_vel(0.6, 0.0, index=i)
            sim.advance()
            west, east = (t.truth for t in sim.sample_all())
            clearances.append(west.clearance_m)
            if west.contacts:
                break
        assert "east/base_footprint" in west.contacts
        assert "west/base_footprint" in east.contacts
        assert west.clearance_m == 0.0 and east.clearance_m == 0.0
        assert min(clearances[:-5]) > 0.0  # it was clear, then closed in


def test_two_robots_side_by_side_touch_only_with_their_footprints(sim_params) -> None:
    """The wheels touch the floor only: two robots side by side 0.58 m apart (their wheels'
    spheres, 0.30 m out at the axle, overlap; their 0.27 m footprints do not) are no
    collision; 0.50 m apart their footprints touch."""
    contacts = {}
    for apart in (0.58, 0.50):
        data = swap_data()
        data["robots"][0]["pose"] = [-2.2, 0.0, 0.0]
        data["robots"][1]["pose"] = [-2.2, -apart, 0.0]
        scenario = parse_scenario(data, "swap.toml")
        with Simulation(scenario, load_robot(), sim_params, camera=False) as sim:
            touched: set[str] = set()
            for _ in range(20):
                sim.advance()
                west, east = (t.truth for t in sim.sample_all())
                touched |= set(west.contacts)
            contacts[apart] = (touched, abs(east.pose[1] + apart) < 1e-3)
    assert contacts[0.58] == (set(), True)  # untouched, and not pushed aside
    assert "east/base_footprint" in contacts[0.50][0]
