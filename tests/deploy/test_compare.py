"""``reactive-nav compare``: two suites' runs paired room by room; a bad suite file named."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

from deploy.cli import main as cli_main
from deploy.compare import Side, SuiteFileError, compare, format_comparison, read_suite


def run(
    scene: str,
    outcome: str = "arrived",
    t_goal: float | None = 30.0,
    clearance: float | None = 0.2,
    path_m: float = 5.0,
    profile: str = "default",
    criterion: str = "fixed",
) -> dict[str, Any]:
    return {
        "scenario": scene,
        "criterion": criterion,
        "profile": profile,
        "outcome": outcome,
        "time_to_goal_s": t_goal if outcome == "arrived" else None,
        "path_length_m": path_m,
        "min_clearance_m": clearance,
        "collisions": int(outcome == "collision"),
        "wall_time_s": 10.0,
        "path_efficiency": 1.2 if outcome == "arrived" else None,
    }


BEFORE = [
    run("room_000"),
    run("room_001", t_goal=40.0),
    run("room_002", t_goal=50.0, clearance=0.30),
    run("room_003", outcome="timeout"),
    run("room_004", t_goal=20.0),
    run("room_005"),
]
AFTER = [
    run("room_000"),  # the same
    run("room_001", t_goal=35.5),  # sooner by 4.5 s
    run("room_002", t_goal=58.0, clearance=0.15),  # later, nearer
    run("room_003", t_goal=90.0),  # timeout -> arrived
    run("room_004", outcome="collision", clearance=0.0),  # arrived -> collision
    run("room_006"),  # no partner
]


def test_pairs_are_sorted_by_what_changed() -> None:
    result = compare(Side("before", BEFORE), Side("after", AFTER))
    assert result.identical == 1
    assert [(b["scenario"], a["outcome"]) for b, a in result.changed_outcome] == [
        ("room_003", "arrived"),
        ("room_004", "collision"),
    ]
    assert [a["scenario"] for _, a in result.sooner] == ["room_001"]
    assert [a["scenario"] for _, a in result.later] == ["room_002"]
    assert [a["scenario"] for _, a in result.clearance_shrank] == ["room_004", "room_002"]
    assert [r["scenario"] for r in result.only_before] == ["room_005"]
    assert [r["scenario"] for r in result.only_after] == ["room_006"]


def test_the_table_names_each_changed_run_and_the_rates() -> None:
    before, after = Side("before", BEFORE), Side("after", AFTER)
    text = format_comparison(before, after, compare(before, after))
    assert "| before | 5/6 | 0 | room_003/fixed/default timeout |" in text
    assert "| after | 5/6 | 1 | room_004/fixed/default collision |" in text
    assert "| room_004/fixed/default | arrived 20.00 | collision - | 0.200 → 0.000 |" in text
    assert "1 the same" in text and "2 changed outcome" in text
    assert "median change +1.75 s" in text  # -4.5 and +8.0


def test_suites_of_different_profiles_pair_by_scene_and_criterion() -> None:
    thesis = [run("room_000", profile="thesis", t_goal=44.0)]
    default = [run("room_000", t_goal=31.0)]
    result = compare(Side("thesis", thesis), Side("default", default))
    assert [a["time_to_goal_s"] for _, a in result.sooner] == [31.0]
    assert not result.only_before and not result.only_after


def test_a_bad_suite_file_is_named_with_what_it_lacks(tmp_path: Path) -> None:
    bad = tmp_path / "suite.json"
    bad.write_text(json.dumps({"runs": [{"scenario": "room_000", "outcome": "arrived"}]}))
    with pytest.raises(SuiteFileError, match=r"suite\.json: runs\[0\] lacks criterion"):
        read_suite(tmp_path)
    bad.write_text("{not json")
    with pytest.raises(SuiteFileError, match="not JSON"):
        read_suite(bad)
    bad.write_text(json.dumps([1, 2]))
    with pytest.raises(SuiteFileError, match="a list 'runs'"):
        read_suite(bad)


def test_the_command_prints_markdown_and_exits_2_on_a_missing_file(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    for name, runs in (("a", BEFORE), ("b", AFTER)):
        (tmp_path / name).mkdir()
        (tmp_path / name / "suite.json").write_text(json.dumps({"runs": runs}))
    argv = ["compare", str(tmp_path / "a"), str(tmp_path / "b"), "--after-label", "new"]
    assert cli_main(argv) == 0
    assert "| new | 5/6 | 1 |" in capsys.readouterr().out
    assert cli_main(["compare", str(tmp_path / "a"), str(tmp_path / "none.json")]) == 2
    assert "none.json: cannot be read" in capsys.readouterr().err
