"""End to end with the head camera's depth (issue 19): `table_overhang`, a conference table
whose legs stand wide of the straight way, so that the laser sees a clear way under its top.
Without depth the robot drives into the top; with the sim's depth camera and laser
processing's depth fusion it goes round the table without touching it. The run is cut once
the robot is past the table (its back edge at x = 4.0 m, reached at 24.8 s)."""

from __future__ import annotations

import csv
from pathlib import Path

import pytest

from deploy.run import RunConfig, run_scenario
from sim_bridge.scenario import CATALOGUE_DIR
from tests.conftest import live_processes

pytestmark = [pytest.mark.integration, pytest.mark.xdist_group("pipeline")]

SCENE = str(CATALOGUE_DIR / "extra" / "table_overhang.toml")
TABLE_BACK_EDGE_X_M = 4.0
PAST_THE_TABLE_S = 30.0


def run(tmp_path: Path, namespace: str, overrides: list[str]) -> tuple[dict, list[dict]]:
    config = RunConfig(
        SCENE,
        tmp_path / "run",
        namespace=namespace,
        progress=False,
        report=False,
        overrides=overrides,
        max_sim_s=PAST_THE_TABLE_S,
    )
    result = run_scenario(config)
    assert live_processes(namespace) == []
    with (config.out / "trace.csv").open() as f:
        return result, list(csv.DictReader(f))


def test_without_depth_the_robot_drives_into_the_table_top(tmp_path, namespace) -> None:
    result, _ = run(tmp_path, namespace, [])
    assert result["outcome"] == "collision", result


def test_with_depth_the_robot_goes_round_the_table(tmp_path, namespace) -> None:
    result, trace = run(tmp_path, namespace, ["sim.depth_camera=true"])
    assert result["collisions"] == 0, result
    assert result["outcome"] == "timeout", result  # cut at PAST_THE_TABLE_S, as meant
    assert result["min_clearance_m"] > 0.2
    assert max(float(row["x_m"]) for row in trace) > TABLE_BACK_EDGE_X_M
