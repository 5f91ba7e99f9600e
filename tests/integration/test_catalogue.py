"""The catalogue with the default profile (issues 4 and 6): every scene once, the criteria taking
turns (sorted scenes, alternately fixed and prediction, so each criterion meets half the scenes
and both meet obstacles), each run its own router and six processes, in lockstep. Every run must
end, write its row, leave no process behind, and arrive without a collision, keeping more than
0.1 m from every obstacle. Every scene with both criteria is `reactive-nav suite` (docs/results.md):
it took 19 of `make test`'s 54 minutes."""

from __future__ import annotations

import json
import uuid

import pytest

from deploy.suite import run_suite
from sim_bridge.scenario import catalogue

pytestmark = [pytest.mark.integration, pytest.mark.xdist_group("pipeline")]
CRITERIA = ("fixed", "prediction")
PREFIX = f"suite{uuid.uuid4().hex[:6]}"  # this test's runs' namespaces, whatever else runs here


def test_the_catalogue_arrives_with_the_criteria_taking_turns(tmp_path, processes_of) -> None:
    scenes = catalogue()  # sorted
    turns = {c: [s for i, s in enumerate(scenes) if CRITERIA[i % 2] == c] for c in CRITERIA}
    runs, written = [], []
    for criterion, chosen in turns.items():
        out = tmp_path / criterion
        runs += run_suite(
            chosen, [criterion], ["default"], "lockstep", out, jobs=2, namespace_prefix=PREFIX
        )
        written += json.loads((out / "suite.json").read_text())["runs"]
    assert len(runs) == len(written) == len(scenes)
    assert {(r["scenario"], r["criterion"]) for r in written} == {
        (s, c) for c, chosen in turns.items() for s in chosen
    }
    assert processes_of(f"{PREFIX}_") == []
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
