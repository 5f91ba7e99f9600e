"""Suites on a cluster (issue 16, item 4): `suite --cluster` hands its runs to Dask
distributed. On a local cluster of worker processes: the rows are those the suite's own pool
gives (lockstep is deterministic), and a worker killed during a run has that run retried on
another, its services gone with it."""

from __future__ import annotations

import json
import os
import signal
import time
import uuid
from pathlib import Path

import pytest

from deploy.cluster import LOCAL, client_for, run_on_cluster
from deploy.run import RunConfig
from deploy.suite import run_suite

pytestmark = [pytest.mark.integration, pytest.mark.xdist_group("pipeline")]
SCENES = ["empty", "box"]
SIM_S = 3.0
PREFIX = f"suite{uuid.uuid4().hex[:6]}"  # this test's runs' namespaces, whatever else runs here
STARTED_TIMEOUT_S = 120.0


def trace_until(run_dir: Path, t_s: float) -> list[str]:
    """The rows of a run's trace before ``t_s``: a run ended by --max-sim-s stops within a few
    ticks of it, as the wall clock has it, so only the rows before are the same each time."""
    lines = (run_dir / "trace.csv").read_text().splitlines()
    return [lines[0], *(line for line in lines[1:] if float(line.split(",")[0]) < t_s)]


def test_a_cluster_suite_writes_the_rows_of_a_local_one(tmp_path: Path, processes_of) -> None:
    args = (SCENES, ["fixed"], ["default"], "lockstep")
    local = run_suite(*args, tmp_path / "local", max_sim_s=SIM_S, jobs=2, namespace_prefix=PREFIX)
    clustered = run_suite(
        *args, tmp_path / "cluster", max_sim_s=SIM_S, jobs=2, cluster=LOCAL, namespace_prefix=PREFIX
    )
    assert [r["outcome"] for r in clustered] == ["timeout"] * len(SCENES)  # ended by SIM_S
    assert sorted(r["scenario"] for r in clustered) == sorted(r["scenario"] for r in local)
    for scene in SCENES:
        runs = [tmp_path / where / f"{scene}_fixed_default" for where in ("local", "cluster")]
        assert trace_until(runs[0], SIM_S - 0.1) == trace_until(runs[1], SIM_S - 0.1)
        assert len(trace_until(runs[1], SIM_S - 0.1)) > 250  # 10 ms ticks
    written = json.loads((tmp_path / "cluster" / "suite.json").read_text())
    assert sorted(r["scenario"] for r in written["runs"]) == sorted(SCENES)
    assert written["summary"]["default/fixed"]["runs"] == len(SCENES)
    assert [p for scene in SCENES for p in processes_of(f"{PREFIX}_{scene}_fixed_default ")] == []


def _worker_running(client, key: str) -> str | None:
    """The address of the worker that is running the task ``key``, if one is."""
    for worker, keys in client.processing().items():
        if key in keys:
            return worker
    return None


def test_a_worker_killed_mid_run_has_its_run_retried_on_another(
    tmp_path: Path, processes_of
) -> None:
    namespace = f"cluster_{uuid.uuid4().hex[:8]}"
    config = RunConfig(
        "box",
        tmp_path / "run",
        "fixed",
        namespace=namespace,
        progress=False,
        report=False,
        max_sim_s=SIM_S,
    )
    with client_for(LOCAL, 2) as client:
        results = run_on_cluster(client, [("box", config)])
        deadline = time.monotonic() + STARTED_TIMEOUT_S
        worker = None
        while not (worker and processes_of(namespace)):  # the run's services are up
            assert time.monotonic() < deadline, "the run never started on a worker"
            worker = _worker_running(client, namespace)
            time.sleep(0.1)
        pid = client.run(os.getpid, workers=[worker])[worker]
        os.kill(pid, signal.SIGKILL)
        scenario, metrics = next(results)
    assert scenario == "box"
    assert metrics["outcome"] == "timeout", metrics  # ran to SIM_S, retried after the kill
    assert metrics["error"] is None
    with pytest.raises(ProcessLookupError):
        os.kill(pid, 0)
    assert processes_of(namespace) == []
