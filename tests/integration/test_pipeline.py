"""End to end (issue 4): a Zenoh router hosted in the test process, every service its own OS
process, real MuJoCo rendering and detection. Each test has its own port and namespace; the
pipelines run one at a time (one xdist group) so that two never share the 2 cores."""

from __future__ import annotations

import csv
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from deploy.run import RunConfig, run_scenario
from deploy.suite import run_suite
from sim_bridge.scenario import catalogue, resolve

pytestmark = [pytest.mark.integration, pytest.mark.xdist_group("pipeline")]


def processes_of(namespace: str) -> list[str]:
    """Command lines of live processes started for ``namespace`` (none may be left)."""
    found = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            cmdline = (entry / "cmdline").read_bytes().replace(b"\0", b" ").decode()
        except OSError:
            continue
        if f"--namespace {namespace} " in cmdline and str(os.getpid()) != entry.name:
            found.append(cmdline)
    return found


def run(tmp_path: Path, namespace: str, scenario: str, **kwargs) -> dict:
    config = RunConfig(scenario, tmp_path / "run", namespace=namespace, progress=False, **kwargs)
    result = run_scenario(config)
    assert processes_of(namespace) == []
    on_disk = json.loads((config.out / "metrics.json").read_text())
    assert on_disk["outcome"] == result["outcome"]
    assert (config.out / "report.png").stat().st_size > 20_000
    return result


def poses(out: Path) -> list[tuple[str, str, str, str]]:
    with (out / "trace.csv").open() as f:
        return [(r["t_s"], r["x_m"], r["y_m"], r["yaw_rad"]) for r in csv.DictReader(f)]


@pytest.mark.parametrize("criterion", ["fixed", "prediction"])
def test_empty_arrives_with_both_criteria(tmp_path, namespace, criterion) -> None:
    result = run(tmp_path, namespace, "empty", criterion=criterion)
    assert result["outcome"] == "arrived", result
    assert result["collisions"] == 0
    assert result["final_corner_error_px"] < 5.0
    assert result["final_pose_error_m"] < 0.15
    assert result["deadline_misses"] == 0
    assert sum(result["dropped_messages"].values()) == 0
    assert set(result["dropped_messages"]) >= {"sim", "detector", "mixer", "recorder"}


@pytest.mark.parametrize("clock", ["lockstep", "realtime"])
def test_armchair_arrives_with_prediction(tmp_path, namespace, clock) -> None:
    result = run(tmp_path, namespace, "armchair", criterion="prediction", clock=clock)
    assert result["outcome"] == "arrived", result
    assert result["collisions"] == 0
    assert result["min_clearance_m"] > 0.1
    assert result["spiral_entries"], "the armchair is on the way: the spiral must be entered"
    if clock == "realtime":
        assert result["latency_ms"]["scan_to_cmd"]["p50"] < 50


def test_two_lockstep_runs_have_identical_pose_sequences(tmp_path, namespace) -> None:
    outs = []
    for i in range(2):
        config = RunConfig(
            "table_chair",
            tmp_path / f"run{i}",
            namespace=f"{namespace}_{i}",
            progress=False,
            report=False,
            max_sim_s=25.0,
        )
        run_scenario(config)
        outs.append(poses(config.out))
    assert len(outs[0]) > 2000
    assert outs[0] == outs[1]


def test_a_scenario_file_given_by_path_runs_the_same_way(tmp_path, namespace) -> None:
    moved = tmp_path / "my_room.toml"
    text = resolve("empty").read_text().replace('name = "empty"', 'name = "my_room"')
    moved.write_text(text.replace("pose = [0.0, 0.0, 0.0]", "pose = [0.5, 0.3, 5.0]"))
    result = run(tmp_path, namespace, str(moved))
    assert result["scenario"] == "my_room"
    assert result["outcome"] == "arrived", result


def test_the_whole_suite_runs_and_writes_every_row(tmp_path, namespace) -> None:
    """Both criteria on every catalogue scene, each capped at 8 sim seconds for CI: whatever
    the outcomes, every run ends, its row is written and no process is left."""
    out = tmp_path / "suite"
    runs = run_suite(
        catalogue(), ["fixed", "prediction"], ["default"], "lockstep", out, max_sim_s=8.0
    )
    written = json.loads((out / "suite.json").read_text())["runs"]
    assert len(runs) == len(written) == 2 * len(catalogue())
    assert {(r["scenario"], r["criterion"]) for r in written} == {
        (s, c) for s in catalogue() for c in ("fixed", "prediction")
    }
    assert all(r["outcome"] != "error" for r in written), [r["error"] for r in written]
    assert processes_of("suite_") == []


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
        (["spiral", "--set", "d_star_m=abc"], "parameter 'd_star_m': expected float"),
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
