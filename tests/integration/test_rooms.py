"""Random rooms in CI (issue 6): 10 rooms of seed 7 (never tuned on) with the default profile,
none with a collision or an error. The arrival rate over 20 and 100 rooms is measured by
`reactive-nav rooms` and `reactive-nav suite --rooms` (docs/results.md), not asserted here: 10
rooms keep `make test` within its time (20 took 26 of its 54 minutes)."""

from __future__ import annotations

import json
import uuid

import pytest

from deploy.suite import run_suite, scenarios_of
from sim_bridge.rooms import main as make_rooms

pytestmark = [pytest.mark.integration, pytest.mark.xdist_group("pipeline")]
SEED, COUNT = 7, 10
PREFIX = f"suite{uuid.uuid4().hex[:6]}"  # this test's runs' namespaces, whatever else runs here


def test_ten_held_out_rooms_without_a_collision(tmp_path, processes_of) -> None:
    rooms = tmp_path / "rooms"
    assert make_rooms(["--count", str(COUNT), "--seed", str(SEED), "--out", str(rooms)]) == 0
    runs = run_suite(
        scenarios_of(rooms),
        ["prediction"],
        ["default"],
        "lockstep",
        tmp_path / "suite",
        jobs=2,
        rooms=rooms,
        namespace_prefix=PREFIX,
    )
    assert len(runs) == COUNT
    assert processes_of(f"{PREFIX}_") == []
    assert [r["scenario"] for r in runs if r["collisions"]] == []
    assert [r["scenario"] for r in runs if r["outcome"] in ("collision", "error")] == []
    summary = json.loads((tmp_path / "suite" / "suite.json").read_text())["summary"]
    assert summary["default/prediction"]["runs"] == COUNT
    efficiencies = [r["path_efficiency"] for r in runs if r["path_efficiency"] is not None]
    assert all(e >= 0.98 for e in efficiencies)  # no path shorter than the shortest one
