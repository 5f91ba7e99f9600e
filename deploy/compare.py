"""``reactive-nav compare BEFORE AFTER``: two suites' runs side by side, room by room.

A change to the navigator is judged by what it does to every room, not by the rates alone:
which runs changed outcome, how many ran exactly as before, which arrive sooner or later and
by how much, where the nearest pass grew or shrank. BEFORE and AFTER are ``suite.json`` files
(or folders holding one, docs/record.md). Runs are paired by scene, criterion and profile; when
the two suites ran different profiles (the thesis' against the default, say) and each ran one,
by scene and criterion. The output is Markdown, to paste into docs/results.md."""

from __future__ import annotations

import argparse
import json
import statistics
import sys
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

SUITE_FILE = "suite.json"
# the fields of a run (metrics.json, docs/record.md) that a comparison reads
RUN_FIELDS = (
    "scenario",
    "criterion",
    "profile",
    "outcome",
    "time_to_goal_s",
    "path_length_m",
    "min_clearance_m",
    "collisions",
)
EXTREMES = 3  # the largest changes listed each way
ARRIVED = "arrived"

Key = tuple[str, ...]


class SuiteFileError(ValueError):
    """A suite file that cannot be compared: the message names the file and what is wrong."""


@dataclass(frozen=True)
class Side:
    """One suite's runs, as read from its file."""

    label: str
    runs: list[dict[str, Any]]


@dataclass
class Comparison:
    """What changed from one suite to the other (each run a pair of records)."""

    changed_outcome: list[tuple[dict[str, Any], dict[str, Any]]] = field(default_factory=list)
    identical: int = 0
    sooner: list[tuple[dict[str, Any], dict[str, Any]]] = field(default_factory=list)
    later: list[tuple[dict[str, Any], dict[str, Any]]] = field(default_factory=list)
    other: int = 0  # not the same, the same outcome, neither sooner nor later
    clearance_grew: int = 0
    clearance_shrank: list[tuple[dict[str, Any], dict[str, Any]]] = field(default_factory=list)
    only_before: list[dict[str, Any]] = field(default_factory=list)
    only_after: list[dict[str, Any]] = field(default_factory=list)


def read_suite(path: Path, label: str | None = None) -> Side:
    """A suite's runs from ``path`` (a suite.json, or a folder holding one), every run checked
    for the fields a comparison reads."""
    file = path / SUITE_FILE if path.is_dir() else path
    try:
        document = json.loads(file.read_text())
    except OSError as exc:
        raise SuiteFileError(f"{file}: cannot be read ({exc.strerror})") from exc
    except json.JSONDecodeError as exc:
        raise SuiteFileError(f"{file}: not JSON ({exc.msg}, line {exc.lineno})") from exc
    runs = document.get("runs") if isinstance(document, dict) else None
    if not isinstance(runs, list):
        raise SuiteFileError(f"{file}: expected an object with a list 'runs' (docs/record.md)")
    for index, run in enumerate(runs):
        missing = [name for name in RUN_FIELDS if not isinstance(run, dict) or name not in run]
        if missing:
            raise SuiteFileError(f"{file}: runs[{index}] lacks {', '.join(missing)}")
    return Side(label or str(path), runs)


def pairing_key(before: Side, after: Side) -> tuple[str, ...]:
    """The fields runs are paired by: scene, criterion and profile; scene and criterion when
    the suites ran different profiles, one each."""
    profiles = [{run["profile"] for run in side.runs} for side in (before, after)]
    if profiles[0] == profiles[1] or not all(len(p) == 1 for p in profiles):
        return ("scenario", "criterion", "profile")
    return ("scenario", "criterion")


def _by_key(side: Side, names: Sequence[str]) -> dict[Key, dict[str, Any]]:
    runs: dict[Key, dict[str, Any]] = {}
    for run in side.runs:
        key = tuple(str(run[name]) for name in names)
        if key in runs:
            raise SuiteFileError(f"{side.label}: two runs of {'/'.join(key)}")
        runs[key] = run
    return runs


def _same(before: dict[str, Any], after: dict[str, Any]) -> bool:
    return all(
        before[name] == after[name]
        for name in ("outcome", "time_to_goal_s", "path_length_m", "min_clearance_m")
    )


def compare(before: Side, after: Side) -> Comparison:
    """Pair the runs and sort each pair: outcome changed, the same run, sooner or later (both
    arrived), nearest pass grown or shrunk; runs without a partner are kept apart."""
    names = pairing_key(before, after)
    old, new = _by_key(before, names), _by_key(after, names)
    result = Comparison(
        only_before=[old[k] for k in old if k not in new],
        only_after=[new[k] for k in new if k not in old],
    )
    for key in (k for k in old if k in new):
        pair = (old[key], new[key])
        if _same(*pair):
            result.identical += 1
            continue
        if pair[0]["outcome"] != pair[1]["outcome"]:
            result.changed_outcome.append(pair)
        elif pair[0]["outcome"] == ARRIVED:
            delta = pair[1]["time_to_goal_s"] - pair[0]["time_to_goal_s"]
            if delta < 0:
                result.sooner.append(pair)
            elif delta > 0:
                result.later.append(pair)
            else:
                result.other += 1
        else:
            result.other += 1
        clearances = (pair[0]["min_clearance_m"], pair[1]["min_clearance_m"])
        if None not in clearances:
            if clearances[1] > clearances[0]:
                result.clearance_grew += 1
            elif clearances[1] < clearances[0]:
                result.clearance_shrank.append(pair)
    result.sooner.sort(key=_time_change)
    result.later.sort(key=_time_change, reverse=True)
    result.clearance_shrank.sort(key=lambda p: p[1]["min_clearance_m"] - p[0]["min_clearance_m"])
    return result


def _time_change(pair: tuple[dict[str, Any], dict[str, Any]]) -> float:
    return pair[1]["time_to_goal_s"] - pair[0]["time_to_goal_s"]


def side_summary(side: Side) -> dict[str, Any]:
    """One suite in a row: arrivals, collisions, the runs that did not arrive, times, path
    efficiency, the nearest pass and the summed wall time."""
    runs = side.runs
    arrived = [r for r in runs if r["outcome"] == ARRIVED]
    times = [r["time_to_goal_s"] for r in arrived]
    efficiencies = [r["path_efficiency"] for r in arrived if r.get("path_efficiency")]
    clearances = [r["min_clearance_m"] for r in runs if r["min_clearance_m"] is not None]
    return {
        "arrived": f"{len(arrived)}/{len(runs)}",
        "collisions": str(sum(r["collisions"] for r in runs)),
        "not_arrived": ", ".join(
            f"{_name(r)} {r['outcome']}" for r in sorted(runs, key=_name) if r["outcome"] != ARRIVED
        )
        or "-",
        "mean_t_goal_s": _figure(statistics.mean(times) if times else None, 1),
        "median_t_goal_s": _figure(statistics.median(times) if times else None, 1),
        "mean_path_efficiency": _figure(statistics.mean(efficiencies) if efficiencies else None, 2),
        "min_clearance_m": _figure(min(clearances) if clearances else None, 3),
        "summed_wall_s": _figure(sum(r.get("wall_time_s") or 0.0 for r in runs), 0),
    }


def _name(run: dict[str, Any]) -> str:
    return f"{run['scenario']}/{run['criterion']}/{run['profile']}"


def _figure(value: float | None, digits: int) -> str:
    return "-" if value is None else f"{value:.{digits}f}"


def _pair_line(pair: tuple[dict[str, Any], dict[str, Any]]) -> str:
    before, after = pair
    return (
        f"| {_name(after)} | {before['outcome']} {_figure(before['time_to_goal_s'], 2)} | "
        f"{after['outcome']} {_figure(after['time_to_goal_s'], 2)} | "
        f"{_figure(before['min_clearance_m'], 3)} → {_figure(after['min_clearance_m'], 3)} |"
    )


def _changes(title: str, pairs: Sequence[tuple[dict[str, Any], dict[str, Any]]]) -> list[str]:
    if not pairs:
        return []
    return [
        "",
        title,
        "",
        "| run | before (outcome, t_goal s) | after | nearest pass m |",
        "|---|---|---|---|",
        *(_pair_line(pair) for pair in pairs),
    ]


def format_comparison(before: Side, after: Side, result: Comparison) -> str:
    """The comparison as Markdown: a row per suite, then the runs that changed."""
    summaries = [side_summary(before), side_summary(after)]
    columns = list(summaries[0])
    lines = [
        "| suite | " + " | ".join(columns) + " |",
        "|---" * (len(columns) + 1) + "|",
        *(
            f"| {side.label} | " + " | ".join(row[c] for c in columns) + " |"
            for side, row in zip((before, after), summaries, strict=True)
        ),
        "",
        f"- paired runs: {result.identical} the same (outcome, time, path and nearest pass), "
        f"{len(result.changed_outcome)} changed outcome, {len(result.sooner)} arrived sooner, "
        f"{len(result.later)} later, {result.other} otherwise changed (not arrived either "
        "time, or arrived at the same time by another path)",
        f"- nearest pass: grew in {result.clearance_grew}, shrank in "
        f"{len(result.clearance_shrank)}",
    ]
    both = result.sooner + result.later
    if both:
        changes = [_time_change(pair) for pair in both]
        lines.append(
            f"- time to goal of the runs arrived both times and not the same: median change "
            f"{statistics.median(changes):+.2f} s"
        )
    for title, runs in (
        ("only before", result.only_before),
        ("only after", result.only_after),
    ):
        if runs:
            lines.append(f"- {title}: {', '.join(_name(r) for r in runs)}")
    lines += _changes("**Outcome changed**", result.changed_outcome)
    lines += _changes(f"**Sooner** (the {EXTREMES} largest)", result.sooner[:EXTREMES])
    lines += _changes(f"**Later** (the {EXTREMES} largest)", result.later[:EXTREMES])
    lines += _changes(
        f"**Nearest pass shrank** (the {EXTREMES} largest falls)",
        result.clearance_shrank[:EXTREMES],
    )
    return "\n".join(lines)


def main(argv: Sequence[str], command: str = "compare") -> int:
    parser = argparse.ArgumentParser(prog=f"reactive-nav {command}", description=__doc__)
    parser.add_argument("before", type=Path, help="a suite.json, or the folder of one")
    parser.add_argument("after", type=Path, help="a suite.json, or the folder of one")
    parser.add_argument("--before-label", help="the first suite's name in the table")
    parser.add_argument("--after-label", help="the second suite's name in the table")
    args = parser.parse_args(list(argv))
    try:
        before = read_suite(args.before, args.before_label)
        after = read_suite(args.after, args.after_label)
        result = compare(before, after)
    except SuiteFileError as exc:
        print(f"reactive-nav {command}: {exc}", file=sys.stderr)
        return 2
    print(format_comparison(before, after, result))
    return 0
