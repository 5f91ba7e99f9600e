"""``reactive-nav fleet``: many robots on one network (issue 16, item 3). One Zenoh router, hosted
here; each robot its own namespace (``fleet_NN``), its own room (a scenario) and its own
pipeline, all its services in one process (``--compose all``: one process per robot saves the
cores that six would cost), every robot running at once. Then, with ``--solo`` (the default),
each room again alone, with a router of its own, and each robot's record compared with its
solo run's, row for row: in lockstep they are equal unless something of another robot's got
into its loop. A monitor on the router counts every ``cmd_vel`` by its key's namespace; one
outside the fleet's, or a robot whose record departs from its solo run, is crosstalk.

Written to ``OUT/fleet.json`` (and each run's metrics.json and trace.csv under ``OUT/``)."""

from __future__ import annotations

import argparse
import json
import math
import sys
import threading
from collections import Counter
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import zenoh

from common.node import configure_logging
from common.robot import load_robot
from common.topics import TOPICS
from deploy.launch import endpoint, free_port, router_config
from deploy.run import RunConfig, checked_scenario, run_scenario
from deploy.suite import default_jobs
from sim_bridge.scenario import ScenarioError, catalogue

NAMESPACE = "fleet_{:02d}"
SOLO_NAMESPACE = "solo_{:02d}"


@dataclass
class RobotResult:
    robot: int
    namespace: str
    scenario: str
    outcome: str
    time_to_goal_s: float | None
    collisions: int
    commands: int  # cmd_vel samples the monitor heard on its namespace
    solo_outcome: str | None = None
    same_as_solo: bool | None = None  # every trace row equal to the solo run's
    first_difference_t_s: float | None = None


class CommandMonitor:
    """Every ``cmd_vel`` on the router, counted by its key's namespace."""

    def __init__(self, session: zenoh.Session) -> None:
        self.by_namespace: Counter[str] = Counter()
        self._lock = threading.Lock()
        self._suffix = f"/{TOPICS['cmd_vel'].suffix}"
        self._sub = session.declare_subscriber(f"**{self._suffix}", self._on_sample)

    def _on_sample(self, sample: zenoh.Sample) -> None:
        namespace = str(sample.key_expr)[: -len(self._suffix)]
        with self._lock:
            self.by_namespace[namespace] += 1

    def close(self) -> None:
        self._sub.undeclare()


def trace_rows(path: Path) -> list[str]:
    return path.read_text().splitlines()[1:] if path.exists() else []


def first_difference(a: list[str], b: list[str], until_t: float) -> float | None:
    """The sim time of the first trace row up to ``until_t`` where ``a`` and ``b`` part (None:
    equal). After the outcome a run's last rows depend on when it was stopped: compare to the
    earlier outcome."""

    def upto(rows: list[str]) -> list[str]:
        return [row for row in rows if float(row.split(",")[0]) <= until_t]

    a, b = upto(a), upto(b)
    for row_a, row_b in zip(a, b, strict=False):
        if row_a != row_b:
            return float(row_a.split(",")[0])
    if len(a) != len(b):
        shorter = a if len(a) < len(b) else b
        return float(shorter[-1].split(",")[0]) if shorter else 0.0
    return None


def outcome_t(metrics: dict[str, Any], max_sim_s: float | None) -> float:
    """When a run's outcome came (sim s): its arrival, else its last truth, or the time it
    was ended at (rows past it depend on when the run was stopped)."""
    return metrics["time_to_goal_s"] or min(metrics["sim_time_s"], max_sim_s or math.inf)


def fleet_config(
    scenario: str,
    out: Path,
    namespace: str,
    clock: str,
    router: str | None,
    max_sim_s: float | None,
) -> RunConfig:
    return RunConfig(
        scenario,
        out,
        clock=clock,
        namespace=namespace,
        progress=False,
        report=False,
        compose="all",
        router=router,
        max_sim_s=max_sim_s,
    )


def run_fleet(
    scenarios: Sequence[str],
    out: Path,
    clock: str,
    solo: bool,
    jobs: int,
    max_sim_s: float | None = None,
) -> tuple[list[RobotResult], dict[str, int]]:
    """Every scenario's robot at once on one router, then (``solo``) each alone; the robots'
    results and the commands heard per namespace."""
    robot = load_robot()
    for scenario in scenarios:
        checked_scenario(scenario, robot)
    out.mkdir(parents=True, exist_ok=True)
    router = endpoint(free_port())
    namespaces = [NAMESPACE.format(i) for i in range(len(scenarios))]
    with zenoh.open(router_config(router)) as session:
        monitor = CommandMonitor(session)
        configs = [
            fleet_config(s, out / ns, ns, clock, router, max_sim_s)
            for s, ns in zip(scenarios, namespaces, strict=True)
        ]
        with ThreadPoolExecutor(max_workers=len(configs)) as pool:
            metrics = list(pool.map(run_scenario, configs))
        monitor.close()
        heard = dict(monitor.by_namespace)
    results = [
        RobotResult(
            i,
            ns,
            m["scenario"],
            m["outcome"],
            m["time_to_goal_s"],
            m["collisions"],
            heard.get(ns, 0),
        )
        for i, (ns, m) in enumerate(zip(namespaces, metrics, strict=True))
    ]
    if solo:
        solo_configs = [
            fleet_config(
                s, out / SOLO_NAMESPACE.format(i), SOLO_NAMESPACE.format(i), clock, None, max_sim_s
            )
            for i, s in enumerate(scenarios)
        ]
        with ThreadPoolExecutor(max_workers=jobs) as pool:
            solo_metrics = list(pool.map(run_scenario, solo_configs))
        for result, config, solo_m, fleet_c, fleet_m in zip(
            results, solo_configs, solo_metrics, configs, metrics, strict=True
        ):
            result.solo_outcome = solo_m["outcome"]
            parted = first_difference(
                trace_rows(fleet_c.out / "trace.csv"),
                trace_rows(config.out / "trace.csv"),
                min(outcome_t(fleet_m, max_sim_s), outcome_t(solo_m, max_sim_s)),
            )
            result.same_as_solo = parted is None
            result.first_difference_t_s = parted
    return results, heard


def crosstalk(results: Sequence[RobotResult], heard: dict[str, int]) -> int:
    """Commands heard outside the fleet's namespaces, plus robots whose record departs from
    their solo run's (lockstep)."""
    ours = {r.namespace for r in results}
    foreign = sum(n for ns, n in heard.items() if ns not in ours)
    return foreign + sum(1 for r in results if r.same_as_solo is False)


def table(results: Sequence[RobotResult]) -> str:
    lines = ["robot  namespace  scenario          outcome    t_goal  collisions  cmd_vel  solo"]
    for r in results:
        same = (
            "-"
            if r.same_as_solo is None
            else "same"
            if r.same_as_solo
            else (f"parts at t={r.first_difference_t_s}")
        )
        t_goal = "-" if r.time_to_goal_s is None else f"{r.time_to_goal_s:g}"
        lines.append(
            f"{r.robot:>5}  {r.namespace:<9}  {r.scenario:<16}  {r.outcome:<9}  {t_goal:>6}  "
            f"{r.collisions:>10}  {r.commands:>7}  {same}"
        )
    return "\n".join(lines)


def main(argv: Sequence[str], command: str = "fleet") -> int:
    p = argparse.ArgumentParser(
        prog=f"reactive-nav {command}",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument(
        "--scenario",
        action="append",
        default=[],
        metavar="NAME|FILE",
        help="one robot's room (repeatable; default: one robot per catalogue scene)",
    )
    p.add_argument("--clock", choices=("lockstep", "realtime"), default="lockstep")
    p.add_argument("--no-solo", dest="solo", action="store_false", help="skip the solo runs")
    p.add_argument("--jobs", type=int, default=default_jobs(), help="solo runs at a time")
    p.add_argument(
        "--max-sim-s", type=float, metavar="S", help="end each run (as a timeout) at this sim time"
    )
    p.add_argument("--out", type=Path, default=Path("out") / "fleet")
    p.add_argument("--log-level", default="WARNING")
    args = p.parse_args(list(argv))
    configure_logging(args.log_level, command)
    scenarios = args.scenario or list(catalogue())
    try:
        results, heard = run_fleet(
            scenarios, args.out, args.clock, args.solo, args.jobs, args.max_sim_s
        )
    except (ScenarioError, ValueError) as exc:
        print(f"reactive-nav {command}: {exc}", file=sys.stderr)
        return 2
    count = crosstalk(results, heard)
    report: dict[str, Any] = {
        "robots": [asdict(r) for r in results],
        "commands_by_namespace": heard,
        "crosstalk": count,
    }
    (args.out / "fleet.json").write_text(json.dumps(report, indent=2) + "\n")
    print(table(results))
    arrived = sum(r.outcome == "arrived" for r in results)
    print(f"{arrived}/{len(results)} arrived; crosstalk: {count}")
    return 0 if arrived == len(results) and count == 0 else 1
