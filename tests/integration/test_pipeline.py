"""End to end (issue 4): a Zenoh router hosted in the test process, every service its own OS
process, real MuJoCo rendering and detection. Each test has its own port and namespace; the
pipelines run one at a time (one xdist group) so that two never share the 2 cores."""

from __future__ import annotations

import csv
import json
import subprocess
import sys
from pathlib import Path

import pytest

from deploy.run import RunConfig, run_scenario
from sim_bridge.scenario import resolve
from tests.conftest import live_processes

pytestmark = [pytest.mark.integration, pytest.mark.xdist_group("pipeline")]


def run(tmp_path: Path, namespace: str, scenario: str, **kwargs) -> dict:
    config = RunConfig(scenario, tmp_path / "run", namespace=namespace, progress=False, **kwargs)
    result = run_scenario(config)
    assert live_processes(namespace) == []
    on_disk = json.loads((config.out / "metrics.json").read_text())
    assert on_disk["outcome"] == result["outcome"]
    assert (config.out / "report.png").stat().st_size > 20_000
    return result


def poses(out: Path) -> list[tuple[str, str, str, str]]:
    with (out / "trace.csv").open() as f:
        return [(r["t_s"], r["x_m"], r["y_m"], r["yaw_rad"]) for r in csv.DictReader(f)]


def test_armchair_arrives_with_prediction_in_realtime(tmp_path, namespace) -> None:
    """Lockstep runs of every scene are in test_catalogue.py; this one against the wall clock."""
    result = run(tmp_path, namespace, "armchair", criterion="prediction", clock="realtime")
    assert result["outcome"] == "arrived", result
    assert result["collisions"] == 0
    assert result["min_clearance_m"] > 0.1
    assert result["spiral_entries"], "the armchair is on the way: the spiral must be entered"
    assert result["latency_ms"]["scan_to_cmd"] is not None  # measured, not asserted: bench


def test_two_lockstep_runs_have_identical_pose_sequences(tmp_path, namespace) -> None:
    """Bit for bit (the trace's poses, written as text from the float64 truth), up to the
    cap: after it, how many more ticks the sim takes before the launcher stops it is not the
    sim's business."""
    cap_s = 25.0
    outs = []
    for i in range(2):
        config = RunConfig(
            "table_chair",
            tmp_path / f"run{i}",
            namespace=f"{namespace}_{i}",
            progress=False,
            report=False,
            max_sim_s=cap_s,
        )
        run_scenario(config)
        outs.append([row for row in poses(config.out) if float(row[0]) <= cap_s])
    assert len(outs[0]) == round(cap_s * 100) + 1  # every tick of 10 ms, from t = 0
    assert outs[0] == outs[1]


def test_composed_services_drive_as_separate_processes_do(tmp_path, namespace) -> None:
    """``--compose all`` and ``--compose controllers`` change where the services run, not what
    they compute: in lockstep their poses equal those of one process per service, bit for bit,
    up to the cap. Each run's record has every process's CPU time."""
    cap_s = 5.0
    traces = {}
    for compose in (None, "all", "controllers"):
        config = RunConfig(
            "table_chair",
            tmp_path / f"run_{compose}",
            namespace=f"{namespace}_{compose}",
            progress=False,
            report=False,
            max_sim_s=cap_s,
            compose=compose,
        )
        result = run_scenario(config)
        assert live_processes(config.namespace) == []
        # each process's CPU time, read with its peak memory before it stops
        assert result["cpu_s"].keys() == result["rss_mb"].keys() != set()
        assert all(cpu > 0 for cpu in result["cpu_s"].values()), result["cpu_s"]
        traces[compose] = [row for row in poses(config.out) if float(row[0]) <= cap_s]
    assert len(traces[None]) == round(cap_s * 100) + 1
    assert traces["all"] == traces[None]
    assert traces["controllers"] == traces[None]


REFERENCE_TRACE = Path(__file__).parents[1] / "data" / "table_chair_lockstep_25s_latency0.csv"
# What the code the trace was recorded on did: no declared latency and the infinite floor
# (before issue 12), IBVS's constant gain (before issue 17), no leg tops and no depth (before
# issue 19's).
RECORDED_ON = [
    "sim.image_latency_ticks=0",
    "sim.scan_latency_ticks=0",
    "sim.floor_margin_m=0",
    "ibvs.gain=constant",
    "laser_processing.leg_tops=false",
    "sim.depth_camera=false",
]


def test_latency_zero_reproduces_the_trace_recorded_before_declared_latency(
    tmp_path, namespace
) -> None:
    """With no declared latency, each tick's command waits for that tick's own image and scan
    as before issue 12: the whole trace (poses, mixer state, d(O_s), corner error, guard) equals
    the one recorded on the code before it, row for row, up to the 25 s cap."""
    cap_s = 25.0
    config = RunConfig(
        "table_chair",
        tmp_path / "run",
        namespace=namespace,
        progress=False,
        report=False,
        max_sim_s=cap_s,
        overrides=RECORDED_ON,
    )
    run_scenario(config)
    with (config.out / "trace.csv").open() as f:
        rows = [r for r in csv.reader(f)]
    with REFERENCE_TRACE.open() as f:
        reference = list(csv.reader(f))
    assert rows[0] == reference[0]
    assert len(reference) == round(cap_s * 100) + 2  # the header and every tick from t = 0
    # Every tick before the cap: the mixer's status of the last tick may reach the recorder
    # after the launcher stopped the run (a row takes the latest status at or before its tick).
    assert rows[1 : len(reference) - 1] == reference[1:-1]


def test_a_scenario_file_given_by_path_runs_the_same_way(tmp_path, namespace) -> None:
    moved = tmp_path / "my_room.toml"
    text = resolve("empty").read_text().replace('name = "empty"', 'name = "my_room"')
    moved.write_text(text.replace("pose = [0.0, 0.0, 0.0]", "pose = [0.5, 0.3, 5.0]"))
    result = run(tmp_path, namespace, str(moved))
    assert result["scenario"] == "my_room"
    assert result["outcome"] == "arrived", result


def test_run_exits_zero_iff_arrived(tmp_path, namespace) -> None:
    command = [
        sys.executable,
        "-m",
        "deploy.cli",
        "run",
        "--scenario",
        "empty",
        "--namespace",
        namespace,
        "--out",
        str(tmp_path / "cli"),
        "--max-sim-s",
        "3",
    ]
    timed_out = subprocess.run(command, capture_output=True, text=True, timeout=300)
    assert timed_out.returncode == 1
    assert "empty: timeout" in timed_out.stdout
    missing = subprocess.run([*command[:5], "nonesuch"], capture_output=True, text=True, timeout=60)
    assert missing.returncode == 2 and "nonesuch" in missing.stderr


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (
            ["spiral", "--target", "empty.toml", "--set", "d_star_m=abc"],
            "parameter 'd_star_m': expected float",
        ),
        (["mixer", "--target", "empty.toml", "--set", "criterion=best"], "criterion"),
        (["ibvs", "--target", "/no/such/room.toml"], "/no/such/room.toml: file not found"),
        (["sim", "--scenario", "no_such_scene"], "no_such_scene"),
    ],
)
def test_a_service_with_bad_input_exits_with_a_clear_message(argv, message) -> None:
    done = subprocess.run(
        [sys.executable, "-m", "deploy.services", *argv],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == 2
    assert message in done.stderr
