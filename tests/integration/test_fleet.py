"""Many robots on one network (issue 16, item 3), in small: two robots, each its own namespace,
room and composed pipeline, on one router at once, in lockstep; each robot's record is its solo
run's, row for row, and every cmd_vel the router carried was on a fleet namespace. The pure
checks show that a departing record and a foreign command are counted."""

from __future__ import annotations

from pathlib import Path

import pytest

from deploy.fleet import RobotResult, crosstalk, first_difference, run_fleet

SCENES = ("empty", "sphere")
MAX_SIM_S = 12.0  # both still driving: empty arrives at 14.8 s (the docs run to the end)
TICKS = round(MAX_SIM_S / 0.01)


def result(namespace: str, same: bool | None) -> RobotResult:
    return RobotResult(0, namespace, "empty", "arrived", 1.0, 0, 10, "arrived", same)


def test_a_departing_record_and_a_foreign_command_are_crosstalk() -> None:
    ours = [result("fleet_00", True), result("fleet_01", True)]
    assert crosstalk(ours, {"fleet_00": 10, "fleet_01": 10}) == 0
    assert crosstalk(ours, {"fleet_00": 10, "intruder": 3}) == 3
    assert crosstalk([result("fleet_00", False)], {"fleet_00": 10}) == 1


def test_records_part_at_the_first_differing_row_up_to_the_outcome() -> None:
    a = ["0,1", "0.01,2", "0.02,3", "0.03,9"]
    assert first_difference(a, a[:3], 0.02) is None  # rows after the outcome do not count
    assert first_difference(a, ["0,1", "0.01,5", "0.02,3"], 0.02) == pytest.approx(0.01)
    assert first_difference(a, a[:2], 0.03) == pytest.approx(0.01)  # one ended early


@pytest.mark.xdist_group("pipeline")  # real processes: one pipeline at a time
def test_two_robots_on_one_router_drive_as_each_alone(tmp_path: Path) -> None:
    results, heard = run_fleet(SCENES, tmp_path, "lockstep", solo=True, jobs=2, max_sim_s=MAX_SIM_S)
    assert [r.scenario for r in results] == list(SCENES)
    assert all(r.collisions == 0 for r in results), results
    assert all(r.same_as_solo for r in results), results
    assert set(heard) == {r.namespace for r in results}  # nothing on any other namespace
    assert all(r.commands >= TICKS for r in results), heard  # a command every tick, each its own
    assert crosstalk(results, heard) == 0
