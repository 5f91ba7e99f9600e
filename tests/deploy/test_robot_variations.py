"""``reactive-nav robots``' variations of a scene of several robots: placed, within the jitter,
the same for the same seed; and its table."""

from __future__ import annotations

from pathlib import Path

import pytest

from common.robot import load_robot
from deploy.robots import scene_metrics, table, variations
from sim_bridge.rooms import check_placement
from sim_bridge.scenario import ScenarioError, load_scenario


def test_variations_are_placed_within_the_jitter_and_seeded(tmp_path: Path) -> None:
    declared = load_scenario("four_crossing")
    files = variations("four_crossing", 5, 3, tmp_path / "a", 0.15, 10.0)
    assert [f.name for f in files] == [f"four_crossing_{k:02d}.toml" for k in range(5)]
    starts = set()
    for file in files:
        varied = load_scenario(file)
        check_placement(varied, load_robot())
        assert varied.obstacles == declared.obstacles
        for entry, original in zip(varied.robots, declared.robots, strict=True):
            assert entry.name == original.name and entry.target == original.target
            (x, y, yaw), (x0, y0, yaw0) = entry.start.pose, original.start.pose
            assert abs(x - x0) <= 0.15 and abs(y - y0) <= 0.15 and abs(yaw - yaw0) <= 10.0
            starts.add(entry.start.pose)
    assert len(starts) == 5 * 4  # every start drawn anew
    again = variations("four_crossing", 5, 3, tmp_path / "b", 0.15, 10.0)
    assert [f.read_text() for f in again] == [f.read_text() for f in files]
    other = variations("four_crossing", 1, 4, tmp_path / "c", 0.15, 10.0)
    assert other[0].read_text() != files[0].read_text()


def test_only_a_scene_of_several_robots_has_variations(tmp_path: Path) -> None:
    with pytest.raises(ScenarioError, match="several robots"):
        variations("armchair", 2, 1, tmp_path, 0.15, 10.0)


def test_the_table_counts_the_variations_where_every_robot_arrived() -> None:
    def robot(outcome: str, collisions: int = 0) -> dict:
        t = 30.0 if outcome == "arrived" else None
        return {
            "outcome": outcome,
            "time_to_goal_s": t,
            "min_clearance_m": 0.3,
            "collisions": collisions,
        }

    scenario = load_scenario("swap_doorway")
    results = [
        scene_metrics(scenario, {"west": robot("arrived"), "east": robot("arrived")}, None, 1.0),
        scene_metrics(scenario, {"west": robot("arrived"), "east": robot("timeout")}, None, 1.0),
    ]
    assert [r["outcome"] for r in results] == ["arrived", "timeout"]
    assert results[0]["time_to_goal_s"] == 30.0 and results[1]["robots_arrived"] == 1
    text = table(results)
    assert "every robot arrived: 1/2; variations with a collision: 0/2" in text
    assert "| swap_doorway | arrived 30.0 s | timeout |" in text
