"""``reactive-nav suite``: every catalogue scene (or every scenario file of a folder) with the
chosen criteria and profiles, one table row per run, and ``suite.json`` = {"runs": [...]}
(SPEC §7), rewritten after each run so an interrupted suite keeps what it measured."""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

from common.node import CLOCK_MODES, configure_logging
from common.params import PROFILES
from deploy.run import RunConfig, run_scenario
from services.mixer.criteria import CRITERIA
from sim_bridge.scenario import ScenarioError, catalogue

COLUMNS = (
    ("scene", 16),
    ("criterion", 10),
    ("profile", 8),
    ("outcome", 11),
    ("t_goal", 7),
    ("path_m", 7),
    ("clear_m", 7),
    ("entries", 8),
    ("first_entry", 14),
    ("wall_s", 7),
)


def choices(value: str, allowed: Sequence[str]) -> list[str]:
    return list(allowed) if value == "both" else [value]


def row(result: dict[str, Any]) -> str:
    entries = result["spiral_entries"]
    first = entries[0] if entries else None
    first_text = (
        f"{first['t_s']:.1f}s@{first['distance_m']:.2f}m"
        if first and first["distance_m"] is not None
        else "-"
    )
    cells = (
        result["scenario"],
        result["criterion"],
        result["profile"],
        result["outcome"],
        _number(result["time_to_goal_s"], 1),
        _number(result["path_length_m"], 2),
        _number(result["min_clearance_m"], 2),
        str(len(entries)),
        first_text,
        _number(result["wall_time_s"], 1),
    )
    return "  ".join(f"{cell:<{width}}" for cell, (_, width) in zip(cells, COLUMNS, strict=True))


def header() -> str:
    return "  ".join(f"{name:<{width}}" for name, width in COLUMNS)


def _number(value: float | None, digits: int) -> str:
    return "-" if value is None else f"{value:.{digits}f}"


def scenarios_of(rooms: Path | None) -> list[str]:
    if rooms is None:
        return list(catalogue())
    files = sorted(str(p) for p in rooms.glob("*.toml"))
    if not files:
        raise ScenarioError(str(rooms), "", "a folder holding scenario files (*.toml)")
    return files


def run_suite(
    scenarios: Iterable[str],
    criteria: Sequence[str],
    profiles: Sequence[str],
    clock: str,
    out: Path,
    overrides: Sequence[str] = (),
    max_sim_s: float | None = None,
) -> list[dict[str, Any]]:
    out.mkdir(parents=True, exist_ok=True)
    runs: list[dict[str, Any]] = []
    print(header(), flush=True)
    for scenario in scenarios:
        for profile in profiles:
            for criterion in criteria:
                name = f"{Path(scenario).stem}_{criterion}_{profile}"
                config = RunConfig(
                    scenario,
                    out / name,
                    criterion,
                    clock,
                    profile,
                    namespace=f"suite_{name}",
                    overrides=list(overrides),
                    progress=False,
                    max_sim_s=max_sim_s,
                )
                result = run_scenario(config)
                runs.append(result)
                print(row(result), flush=True)
                (out / "suite.json").write_text(json.dumps({"runs": runs}, indent=2) + "\n")
    return runs


def main(argv: Sequence[str], command: str = "suite") -> int:
    parser = argparse.ArgumentParser(prog=f"reactive-nav {command}", description=__doc__)
    parser.add_argument("--criterion", choices=(*CRITERIA, "both"), default="both")
    parser.add_argument("--profile", choices=(*PROFILES, "both"), default="default")
    parser.add_argument("--clock", choices=CLOCK_MODES, default="lockstep")
    parser.add_argument(
        "--rooms", type=Path, help="a folder of scenario files instead of the catalogue"
    )
    parser.add_argument("--out", type=Path, default=Path("out/suite"))
    parser.add_argument(
        "--set", dest="overrides", action="append", default=[], metavar="SERVICE.NAME=VALUE"
    )
    parser.add_argument(
        "--max-sim-s",
        type=float,
        metavar="S",
        help="end each run after S sim seconds (a quick check)",
    )
    parser.add_argument("--log-level", default="WARNING")
    args = parser.parse_args(list(argv))
    configure_logging(args.log_level, "suite")
    started = time.monotonic()
    try:
        runs = run_suite(
            scenarios_of(args.rooms),
            choices(args.criterion, CRITERIA),
            choices(args.profile, PROFILES),
            args.clock,
            args.out,
            args.overrides,
            args.max_sim_s,
        )
    except (ScenarioError, ValueError) as exc:
        print(f"reactive-nav {command}: {exc}", file=sys.stderr)
        return 2
    arrived = sum(r["outcome"] == "arrived" for r in runs)
    print(
        f"{arrived}/{len(runs)} arrived in {time.monotonic() - started:.0f} s; "
        f"{args.out / 'suite.json'}"
    )
    return 0
