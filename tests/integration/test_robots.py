"""Several robots in one world (issue 16, item 2), through the real path: one sim process steps
the world with both robots of ``swap_doorway_closed`` in it (a 1.0 m doorway the only way
between two rooms), each robot's five controllers run in its own namespace (composed in one
process), and each arrives through the doorway with no collision, with furniture or with the
other robot, though each sees the other in its laser and camera and both want the doorway at
once. The one-robot view of each robot's files, and the refusals, are checked too."""

from __future__ import annotations

import csv
import json
import tomllib
from pathlib import Path

import pytest

from common.goal import load_target
from deploy.robots import TARGET_FILE
from deploy.run import RunConfig, run_scenario
from sim_bridge.scenario import load_scenario

SCENE = "swap_doorway_closed"


def test_a_scene_of_several_robots_refuses_what_it_cannot_run(tmp_path: Path) -> None:
    for option in ({"compose": "all"}, {"record": True}, {"ros2": "rmw_zenoh"}):
        config = RunConfig(SCENE, tmp_path / "out", progress=False, **option)
        with pytest.raises(ValueError, match="several robots"):
            run_scenario(config)
        assert not (tmp_path / "out").exists()  # nothing started, nothing written


@pytest.mark.xdist_group("pipeline")  # real processes: one pipeline at a time
def test_two_robots_swap_sides_through_the_doorway_and_both_arrive(
    tmp_path: Path, namespace
) -> None:
    config = RunConfig(
        SCENE,
        tmp_path,
        namespace=namespace,
        progress=False,
        report=False,
        overrides=["mixer.take_the_gap=true"],  # the gap behaviour, a candidate, off by default
    )
    scene = run_scenario(config)
    assert scene["error"] is None, scene["error"]
    robots = scene["robots"]
    assert list(robots) == ["west", "east"]
    for name, result in robots.items():
        assert result["outcome"] == "arrived", (name, result)
        assert result["collisions"] == 0, (name, result)
        assert result["namespace"] == f"{namespace}/{name}"
        assert result["deadline_misses"] == 0
    assert scene["outcome"] == "arrived" and scene["robots_arrived"] == 2
    assert scene["time_to_goal_s"] == max(r["time_to_goal_s"] for r in robots.values())
    # each robot's controllers read their own tag, from the file written for them
    declared = load_scenario(SCENE)
    for entry in declared.robots:
        assert load_target(tmp_path / entry.name / TARGET_FILE) == entry.target
        with (tmp_path / entry.name / "trace.csv").open() as f:
            rows = list(csv.DictReader(f))
        assert len(rows) > 100
        # through the doorway, by the gap behaviour: the cabinets stand at |x| <= 0.3 m,
        # |y| >= 0.5 m, and reach the side walls
        assert any(r["controller"] == "gap" for r in rows), entry.name
        at_the_wall = [r for r in rows if abs(float(r["x_m"])) < 0.05]
        assert at_the_wall and all(abs(float(r["y_m"])) < 0.5 for r in at_the_wall)
    written = json.loads((tmp_path / "metrics.json").read_text())
    assert written["outcome"] == "arrived"
    assert tomllib.loads((tmp_path / "west" / TARGET_FILE).read_text())["target"]["id"] == 1
