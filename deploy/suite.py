"""``reactive-nav suite``: every catalogue scene (or every scenario file of a folder) with the
chosen criteria and profiles, one table row per run, and ``suite.json`` = {"runs": [...]}
(docs/record.md), rewritten after each run so an interrupted suite keeps what it measured.

Criteria: ``--criterion`` (``both`` by default); without it, ``--set mixer.criterion=X`` runs X
alone; given both, they must agree. Every scenario and every run's settings are checked before
the first run starts: a bad one (a ``--set`` too) exits 2 at once."""

from __future__ import annotations

import argparse
import json
import os
import signal
import statistics
import sys
import threading
import time
import uuid
from collections.abc import Iterable, Sequence
from concurrent.futures import ThreadPoolExecutor, as_completed
from pathlib import Path
from typing import Any

from common.node import CLOCK_MODES, configure_logging
from common.params import PROFILES
from common.robot import load_robot
from deploy.cluster import client_for as cluster_client
from deploy.cluster import run_on_cluster
from deploy.launch import setting
from deploy.record import OUTCOMES
from deploy.run import (
    RunConfig,
    add_compose_arg,
    add_realism_arg,
    checked_scenario,
    checked_settings,
    run_scenario,
    with_realism,
)
from services.mixer.model import CRITERIA
from sim_bridge.scenario import ScenarioError, catalogue

ROOMS_INDEX = "rooms.json"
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


def criteria_of(criterion: str | None, overrides: Sequence[str]) -> list[str]:
    """The criteria to run: ``--criterion`` (``both``: every one), else the one ``--set
    mixer.criterion`` gives, else every one. ValueError when ``both`` meets a ``--set`` (a
    single criterion that disagrees with it is refused with the run's settings)."""
    given = setting(overrides, "mixer", "criterion")
    if criterion is None:
        return [str(given)] if given is not None else list(CRITERIA)
    if criterion == "both" and given is not None:
        raise ValueError(
            f"--criterion both and --set mixer.criterion={given} disagree: give one of them"
        )
    return choices(criterion, CRITERIA)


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


def shortest_paths(rooms: Path | None) -> dict[str, float]:
    """The grid's shortest collision-free path (m) of each room, by file name, from the
    ``rooms.json`` that ``reactive-nav rooms`` writes beside its files."""
    index = rooms / ROOMS_INDEX if rooms is not None else None
    if index is None or not index.exists():
        return {}
    entries = json.loads(index.read_text())["rooms"]
    return {name: entry["shortest_path_m"] for name, entry in entries.items()}


def with_efficiency(
    result: dict[str, Any], scenario: str, shortest: dict[str, float]
) -> dict[str, Any]:
    """``path_efficiency``: path length over the shortest collision-free path (arrived runs)."""
    best = shortest.get(Path(scenario).name)
    arrived = result["outcome"] == "arrived"
    efficiency = round(result["path_length_m"] / best, 3) if arrived and best else None
    return {**result, "shortest_path_m": best, "path_efficiency": efficiency}


def summary(runs: Sequence[dict[str, Any]]) -> dict[str, dict[str, Any]]:
    """Per profile and criterion: outcome rates, mean time to goal and path efficiency."""
    groups: dict[str, list[dict[str, Any]]] = {}
    for run in runs:
        groups.setdefault(f"{run['profile']}/{run['criterion']}", []).append(run)
    table = {}
    for name, group in groups.items():
        arrived = [r for r in group if r["outcome"] == "arrived"]
        efficiencies = [r["path_efficiency"] for r in arrived if r.get("path_efficiency")]
        table[name] = {
            "runs": len(group),
            **{
                f"{o}_rate": round(sum(r["outcome"] == o for r in group) / len(group), 3)
                for o in OUTCOMES
            },
            "collisions": sum(r["collisions"] for r in group),
            "mean_time_to_goal_s": round(statistics.mean(r["time_to_goal_s"] for r in arrived), 1)
            if arrived
            else None,
            "mean_path_efficiency": round(statistics.mean(efficiencies), 3)
            if efficiencies
            else None,
            "min_clearance_m": min(
                (r["min_clearance_m"] for r in group if r["min_clearance_m"] is not None),
                default=None,
            ),
        }
    return table


def default_jobs() -> int:
    """Runs at a time by default: one per core this process may use (each run's processes
    keep about one core busy in lockstep)."""
    return max(1, len(os.sched_getaffinity(0)))


def progress_line(done: int, total: int, outcomes: Sequence[str], elapsed_s: float) -> str:
    """One line for the whole suite: runs done, outcomes so far, elapsed and the estimated time
    left (the mean wall time per run so far, times the runs left)."""
    counts = ", ".join(f"{n} {o}" for o in OUTCOMES if (n := outcomes.count(o)))
    eta = _clock(elapsed_s / done * (total - done)) if done else "?"
    return f"[{done}/{total}] {counts or 'none done'}; {_clock(elapsed_s)} elapsed, ~{eta} left"


def _clock(seconds: float) -> str:
    minutes, secs = divmod(round(seconds), 60)
    return f"{minutes}m{secs:02d}s" if minutes else f"{secs}s"


class _Progress:
    """The suite's progress line on stderr: rewritten in place on a terminal, a line per
    update otherwise (a log)."""

    def __init__(self, total: int) -> None:
        self._total = total
        self._started = time.monotonic()
        self._outcomes: list[str] = []
        self._tty = sys.stderr.isatty()

    def update(self, outcome: str | None = None) -> None:
        if outcome is not None:
            self._outcomes.append(outcome)
        line = progress_line(
            len(self._outcomes), self._total, self._outcomes, time.monotonic() - self._started
        )
        print(
            f"\r\033[K{line}" if self._tty else line,
            end="" if self._tty else "\n",
            file=sys.stderr,
            flush=True,
        )

    def row(self, text: str, outcome: str) -> None:
        """A run's table row on stdout (the progress line cleared first), then the line."""
        if self._tty:
            print("\r\033[K", end="", file=sys.stderr, flush=True)
        print(text, flush=True)
        self.update(outcome)

    def close(self) -> None:
        if self._tty:
            print(file=sys.stderr)


def run_suite(
    scenarios: Iterable[str],
    criteria: Sequence[str],
    profiles: Sequence[str],
    clock: str,
    out: Path,
    overrides: Sequence[str] = (),
    max_sim_s: float | None = None,
    jobs: int = 1,
    rooms: Path | None = None,
    show_progress: bool = False,
    cluster: str | None = None,
    namespace_prefix: str | None = None,
    compose: str | None = None,
) -> list[dict[str, Any]]:
    """Every (scenario, profile, criterion), ``jobs`` at a time, each with its own router,
    port and namespace (``PREFIX_SCENE_CRITERION_PROFILE``; the prefix ``suite`` and a tag of
    this suite's own by default, so that suites side by side on one host, and their processes,
    stay apart); ``suite.json`` is rewritten after each run. Every scenario and every
    run's settings are checked before the first starts (ScenarioError or ValueError naming the
    bad one; nothing is written). With a ``cluster`` (a Dask scheduler's address, or
    ``local``) the runs go to its workers instead (:mod:`deploy.cluster`). ``compose`` runs
    each run's services composed (``run --compose``): the same lockstep run for less CPU."""
    shortest = shortest_paths(rooms)
    prefix = namespace_prefix or f"suite{uuid.uuid4().hex[:6]}"
    configs = [
        (
            scenario,
            RunConfig(
                scenario,
                out / f"{Path(scenario).stem}_{criterion}_{profile}",
                criterion,
                clock,
                profile,
                namespace=f"{prefix}_{Path(scenario).stem}_{criterion}_{profile}",
                overrides=list(overrides),
                progress=False,
                max_sim_s=max_sim_s,
                compose=compose,
            ),
        )
        for scenario in scenarios
        for profile in profiles
        for criterion in criteria
    ]
    robot = load_robot()
    for scenario in dict.fromkeys(scenario for scenario, _ in configs):
        checked_scenario(scenario, robot)
    for profile in profiles:
        for criterion in criteria:
            checked_settings(criterion, overrides, profile)
    out.mkdir(parents=True, exist_ok=True)
    runs: list[dict[str, Any]] = []
    print(header(), flush=True)
    progress = _Progress(len(configs)) if show_progress else None

    def record(scenario: str, metrics: dict[str, Any]) -> None:
        result = with_efficiency(metrics, scenario, shortest)
        runs.append(result)
        if progress is None:
            print(row(result), flush=True)
        else:
            progress.row(row(result), result["outcome"])
        (out / "suite.json").write_text(
            json.dumps({"runs": runs, "summary": summary(runs)}, indent=2) + "\n"
        )

    if cluster is not None:
        with cluster_client(cluster, jobs) as client:
            try:
                if progress is not None:
                    progress.update()
                for scenario, metrics in run_on_cluster(client, configs):
                    record(scenario, metrics)
            finally:
                if progress is not None:
                    progress.close()
        return runs
    cancel = threading.Event()
    for _, config in configs:
        config.cancel = cancel
    with ThreadPoolExecutor(max_workers=jobs) as pool:
        futures = {pool.submit(run_scenario, config): scenario for scenario, config in configs}
        try:
            if progress is not None:
                progress.update()
            for future in as_completed(futures):
                record(futures[future], future.result())
        except KeyboardInterrupt:
            cancel.set()  # every run in flight stops its services and writes what it has
            for future in futures:
                future.cancel()
            raise
        finally:
            if progress is not None:
                progress.close()
    return runs


def main(argv: Sequence[str], command: str = "suite") -> int:
    parser = argparse.ArgumentParser(prog=f"reactive-nav {command}", description=__doc__)
    parser.add_argument(
        "--criterion",
        choices=(*CRITERIA, "both"),
        default=None,
        help="the criteria to run (default both; with --set mixer.criterion=X, X alone)",
    )
    parser.add_argument("--profile", choices=(*PROFILES, "both"), default="default")
    parser.add_argument("--clock", choices=CLOCK_MODES, default="lockstep")
    parser.add_argument(
        "--rooms", type=Path, help="a folder of scenario files instead of the catalogue"
    )
    parser.add_argument("--out", type=Path, default=Path("out/suite"))
    parser.add_argument(
        "--set", dest="overrides", action="append", default=[], metavar="SERVICE.NAME=VALUE"
    )
    add_realism_arg(parser)
    parser.add_argument(
        "--max-sim-s",
        type=float,
        metavar="S",
        help="end each run after S sim seconds (a quick check)",
    )
    parser.add_argument(
        "--jobs",
        type=int,
        default=default_jobs(),
        help="runs at a time, each its own router and processes (default: one per core, "
        f"{default_jobs()} here)",
    )
    add_compose_arg(
        parser,
        "each run's services composed, as run --compose ('all' for a bare --compose): in "
        "lockstep the same runs, for less CPU each, so more fit at a time",
    )
    parser.add_argument(
        "--cluster",
        metavar="ADDRESS",
        help="hand the runs to a Dask distributed scheduler (tcp://HOST:8786), or to a local "
        "cluster of --jobs workers ('local'), instead of this process's own pool",
    )
    parser.add_argument("--log-level", default="WARNING")
    args = parser.parse_args(list(argv))
    configure_logging(args.log_level, "suite")
    signal.signal(signal.SIGTERM, _interrupt)  # as Ctrl-C: every run stops and writes its record
    started = time.monotonic()
    overrides = with_realism(args.realism, args.overrides)
    try:
        runs = run_suite(
            scenarios_of(args.rooms),
            criteria_of(args.criterion, overrides),
            choices(args.profile, PROFILES),
            args.clock,
            args.out,
            overrides,
            args.max_sim_s,
            args.jobs,
            args.rooms,
            show_progress=True,
            cluster=args.cluster,
            compose=args.compose,
        )
    except (ScenarioError, ValueError) as exc:
        print(f"reactive-nav {command}: {exc}", file=sys.stderr)
        return 2
    wall_s = time.monotonic() - started
    print()
    print(summary_table(summary(runs)))
    arrived = sum(r["outcome"] == "arrived" for r in runs)
    print(
        f"{arrived}/{len(runs)} arrived; wall time {wall_s:.0f} s "
        f"{f'on the cluster {args.cluster}' if args.cluster else f'with --jobs {args.jobs}'}; "
        f"{args.out / 'suite.json'}"
    )
    return 0


def _interrupt(_signum: int, _frame: Any) -> None:
    raise KeyboardInterrupt


def summary_table(table: dict[str, dict[str, Any]]) -> str:
    keys = (
        "runs",
        "arrived_rate",
        "collision_rate",
        "timeout_rate",
        "target_lost_rate",
        "error_rate",
        "collisions",
        "mean_time_to_goal_s",
        "mean_path_efficiency",
        "min_clearance_m",
    )
    widths = [len(k) for k in keys]
    lines = ["  ".join(["profile/criterion".ljust(20), *keys])]
    for name, row_ in table.items():
        cells = (_cell(row_[k]).ljust(w) for k, w in zip(keys, widths, strict=True))
        lines.append("  ".join([name.ljust(20), *cells]))
    return "\n".join(lines)


def _cell(value: Any) -> str:
    """A figure as it is, a missing one (None) as '-'."""
    if value is None:
        return "-"
    return str(value)
