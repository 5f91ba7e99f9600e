"""End to end, what the laser cannot see (issue 19): a table's top, 0.75 m up, over the legs
that are all a laser 0.10 m above the floor shows.

- `table_overhang`: a conference table whose legs stand wide of the straight way, so that the
  laser sees a clear way under its top. Without depth the robot drives into the top (laser
  processing's leg tops do not join legs 1.76 m apart: `leg_link_m`); with the sim's depth
  camera and laser processing's depth fusion (the default profile) it goes round the table
  without touching it. The
  run is cut once the robot is past the table (its back edge at x = 4.0 m, reached at 24.8 s).
- `table_beside_start` (hard room 12 of seed 1): the robot starts 0.46 m from a table, beside
  it, its head on the tag, and the spiral takes it along the table; the camera never sees the
  top. Both runs are without the depth, to show the leg tops alone. With the leg tops off the
  body meets the top (at 6.3 s); with them (the default) the top's edges stand in the scan,
  the guard and the spiral keep off them, and nothing is touched. The run is cut at 15 s, long
  after that contact."""

from __future__ import annotations

import csv
from pathlib import Path

import pytest

from deploy.run import RunConfig, run_scenario
from sim_bridge.scenario import CATALOGUE_DIR
from tests.conftest import live_processes

pytestmark = [pytest.mark.integration, pytest.mark.xdist_group("pipeline")]

OVERHANG = str(CATALOGUE_DIR / "extra" / "table_overhang.toml")
TABLE_BACK_EDGE_X_M = 4.0
PAST_THE_TABLE_S = 30.0
BESIDE_START = str(CATALOGUE_DIR / "extra" / "table_beside_start.toml")
ALONG_THE_TABLE_S = 15.0
BESIDE_START_TOP = "obstacle1_table_top"
# The leg tops' pair of runs without the depth (on by default), so that they show the tops alone.
PREDICTION_NO_DEPTH = ["mixer.criterion=prediction", "sim.depth_camera=false"]


def run(
    tmp_path: Path, namespace: str, scene: str, overrides: list[str], max_sim_s: float
) -> tuple[dict, list[dict]]:
    config = RunConfig(
        scene,
        tmp_path / "run",
        namespace=namespace,
        progress=False,
        report=False,
        overrides=overrides,
        max_sim_s=max_sim_s,
    )
    result = run_scenario(config)
    assert live_processes(namespace) == []
    with (config.out / "trace.csv").open() as f:
        return result, list(csv.DictReader(f))


def test_without_depth_the_robot_drives_into_the_table_top(tmp_path, namespace) -> None:
    result, _ = run(tmp_path, namespace, OVERHANG, ["sim.depth_camera=false"], PAST_THE_TABLE_S)
    assert result["outcome"] == "collision", result


def test_with_depth_the_robot_goes_round_the_table(tmp_path, namespace) -> None:
    result, trace = run(tmp_path, namespace, OVERHANG, [], PAST_THE_TABLE_S)  # the default
    assert result["collisions"] == 0, result
    assert result["outcome"] == "timeout", result  # cut at PAST_THE_TABLE_S, as meant
    assert result["min_clearance_m"] > 0.2
    assert max(float(row["x_m"]) for row in trace) > TABLE_BACK_EDGE_X_M


def test_without_leg_tops_the_robot_drives_into_the_top_beside_it(tmp_path, namespace) -> None:
    overrides = [*PREDICTION_NO_DEPTH, "laser_processing.leg_tops=false"]
    result, _ = run(tmp_path, namespace, BESIDE_START, overrides, ALONG_THE_TABLE_S)
    assert result["outcome"] == "collision", result
    assert result["contacts"] == [BESIDE_START_TOP], result


def test_with_leg_tops_the_robot_keeps_off_the_top_beside_it(tmp_path, namespace) -> None:
    overrides = PREDICTION_NO_DEPTH
    result, _ = run(tmp_path, namespace, BESIDE_START, overrides, ALONG_THE_TABLE_S)
    assert result["collisions"] == 0, result
    assert result["outcome"] == "timeout", result  # cut at ALONG_THE_TABLE_S, as meant
    assert result["min_clearance_m"] > 0.05, result  # 0.11 m here
