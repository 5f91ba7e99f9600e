"""``suite --compose``: each run's services in one process, the same lockstep runs."""

from __future__ import annotations

import uuid
from pathlib import Path

import pytest

from deploy.suite import run_suite
from tests.deploy.test_cluster import trace_until

pytestmark = [pytest.mark.integration, pytest.mark.xdist_group("pipeline")]
SIM_S = 3.0
PREFIX = f"suite{uuid.uuid4().hex[:6]}"


def test_a_composed_suite_runs_what_one_process_per_service_runs(tmp_path: Path) -> None:
    args = (["box"], ["fixed"], ["default"], "lockstep")
    apart = run_suite(*args, tmp_path / "apart", max_sim_s=SIM_S, namespace_prefix=PREFIX)
    composed = run_suite(
        *args, tmp_path / "composed", max_sim_s=SIM_S, namespace_prefix=PREFIX, compose="all"
    )
    assert set(composed[0]["cpu_s"]) == {"composed"}  # every service in one process
    assert "mixer" in apart[0]["cpu_s"]
    traces = [
        trace_until(tmp_path / where / "box_fixed_default", SIM_S - 0.1)
        for where in ("apart", "composed")
    ]
    assert traces[0] == traces[1]
    assert len(traces[0]) > 250  # 10 ms ticks
