"""The catalogue with the default profile (issues 4 and 6): every scene with both criteria, each
run its own router and six processes, in lockstep. Every run must end, write its row, leave no
process behind, and arrive without a collision, keeping more than 0.1 m from every obstacle."""

from __future__ import annotations

import json

import pytest

from deploy.suite import run_suite
from sim_bridge.scenario import catalogue

pytestmark = [pytest.mark.integration, pytest.mark.xdist_group("pipeline")]
CRITERIA = ("fixed", "prediction")


def test_the_catalogue_arrives_with_both_criteria(tmp_path, processes_of) -> None:
    out = tmp_path / "suite"
    runs = run_suite(catalogue(), CRITERIA, ["default"], "lockstep", out, jobs=2)
    written = json.loads((out / "suite.json").read_text())
    assert len(runs) == len(written["runs"]) == len(CRITERIA) * len(catalogue())
    assert {(r["scenario"], r["criterion"]) for r in written["runs"]} == {
        (s, c) for s in catalogue() for c in CRITERIA
    }
    assert processes_of("suite_") == []
    failures = {
        (r["scenario"], r["criterion"]): (r["outcome"], r["error"])
        for r in runs
        if r["outcome"] != "arrived"
    }
    assert failures == {}
    assert all(r["collisions"] == 0 for r in runs)
    clearances = {
        r["scenario"]: r["min_clearance_m"] for r in runs if r["min_clearance_m"] is not None
    }
    assert min(clearances.values()) > 0.1, clearances
    assert all(r["spiral_entries"] for r in runs if r["scenario"] != "empty")
    assert written["summary"]["default/fixed"]["arrived_rate"] == 1.0
