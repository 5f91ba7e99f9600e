"""``run --ros2 rmw_zenoh`` and ``run --ros2 bridge`` (issue 15): the sim as a ROS 2 robot
(its scan, image and joint states as CDR on the robot's keys, its commands taken from them),
ros2_gateway between it and the services. In lockstep both drive what the msgpack run drives,
up to the cap (5 s): the same mixer states tick by tick, poses within 1 mm (a ROS 2 LaserScan's
angles are float32; ours are float64). The full runs: docs/ros2.md."""

from __future__ import annotations

import csv
from pathlib import Path

import pytest

from deploy.run import RunConfig, run_scenario
from tests.conftest import live_processes

pytestmark = [pytest.mark.integration, pytest.mark.xdist_group("pipeline")]

CAP_S = 5.0  # past armchair's spiral entry (2.5 s) and into the spiral
TOLERANCE_M = 1e-3


def trace(out: Path) -> list[dict[str, str]]:
    with (out / "trace.csv").open() as f:
        return [row for row in csv.DictReader(f) if float(row["t_s"]) <= CAP_S]


def test_the_sim_as_a_ros2_robot_drives_as_the_msgpack_sim(tmp_path, namespace) -> None:
    traces, results = {}, {}
    for mode in (None, "rmw_zenoh", "bridge"):
        config = RunConfig(
            "armchair",
            tmp_path / f"run_{mode}",
            namespace=f"{namespace}_{mode}",
            progress=False,
            report=False,
            max_sim_s=CAP_S,
            ros2=mode,
        )
        results[mode] = run_scenario(config)
        assert live_processes(config.namespace) == []
        traces[mode] = trace(config.out)
    baseline = traces[None]
    assert len(baseline) == round(CAP_S * 100) + 1
    assert {row["state"] for row in baseline} >= {"0", "1"}  # it entered the spiral
    for mode in ("rmw_zenoh", "bridge"):
        rows = traces[mode]
        assert results[mode]["deadline_misses"] == 0, mode
        assert sum(results[mode]["dropped_messages"].values()) == 0, mode
        assert [r["state"] for r in rows] == [r["state"] for r in baseline], mode
        worst = max(
            abs(float(a[axis]) - float(b[axis]))
            for a, b in zip(rows, baseline, strict=True)
            for axis in ("x_m", "y_m")
        )
        assert worst < TOLERANCE_M, (mode, worst)
