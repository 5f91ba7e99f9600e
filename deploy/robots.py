"""A ``[[robots]]`` scene end to end (issue 16, item 2; docs/scenarios.md#several-robots): one
sim steps the world with every robot in it, and each robot has its own pipeline in its own
namespace ``NS/NAME`` (its five controllers composed in one process, which saves the cores
that five would cost), reading its own tag from a one-robot scenario file written for it
(``OUT/NAME/target.toml``). To each robot the others are obstacles that move: its laser and
camera see their bodies. ``reactive-nav run`` comes here when the scene has several robots.

The run goes on until every robot has its outcome (arrived, collision, target lost or
timeout); a robot's outcome is its first, as in a one-robot run. Written: for each robot
``OUT/NAME/metrics.json``, ``trace.csv`` and ``report.png``, and ``OUT/metrics.json`` with
every robot's metrics and the scene's outcome: ``arrived`` when every robot arrived, else the
first robot's that did not, by the scene's order.

``reactive-nav robots --scenario S --variations N --seed K``: the scene N times, each robot's
start moved by up to ``--jitter-m`` and turned by up to ``--jitter-deg`` (uniform, drawn from
the seed; a draw that the placement check refuses is drawn again), each variation run in
lockstep; a table of every robot's outcome, and ``OUT/robots.json``."""

from __future__ import annotations

import argparse
import json
import logging
import os
import signal
import sys
import threading
import time
import tomllib
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import zenoh

from common.node import configure_logging
from common.robot import Robot, load_robot
from common.topics import liveliness_key
from deploy.launch import (
    COMPOSE_ENTRY,
    SERVICE_ENTRY,
    Processes,
    client_config,
    endpoint,
    free_port,
    pipeline_flags,
    router_config,
    service_command,
    split_overrides,
)
from deploy.record import Recorder, metrics, write_trace
from deploy.run import (
    WATCH_POLL_S,
    RunConfig,
    StopRequested,
    add_run_args,
    checked_settings,
    query_counts,
    raise_if_exited,
    raise_interrupted,
    run_scenario,
    with_realism,
)
from deploy.run import outcome_of as robot_outcome
from deploy.services import CONTROLLERS
from services.mixer.gap import patience_of
from sim_bridge.node import robot_namespaces, wait_alive
from sim_bridge.rooms import check_placement, room_toml
from sim_bridge.scenario import RobotEntry, Scenario, ScenarioError, parse_scenario, resolve

log = logging.getLogger(__name__)

RECORDER = "recorder"
TARGET_FILE = "target.toml"  # OUT/NAME/: the robot's own one-robot scenario, for its controllers
START_TIMEOUT_S = 90.0  # every pipeline alive: several robots' processes start on 2 cores
STALL_TIMEOUT_S = 30.0
PROGRESS_PERIOD_S = 1.0
JITTER_M = 0.15  # robots: each start moved by up to this in x and y (m) ...
JITTER_DEG = 10.0  # ... and turned by up to this (deg)
DRAWS = 100  # tries for a variation that the placement check accepts


def target_toml(scenario: Scenario, entry: RobotEntry) -> str:
    """The one-robot scenario of ``entry`` (its start and tag; no obstacles: the controllers
    read only its ``[target]``)."""
    t = entry.target
    return room_toml(
        {
            "name": f"{scenario.name}/{entry.name}",
            "description": f"robot {entry.name} of {scenario.source}",
            "timeout_s": scenario.timeout_s,
            "robot": {"pose": list(entry.start.pose), "head_deg": entry.start.head_deg},
            "target": {
                "position": list(t.position),
                "yaw_deg": t.yaw_deg,
                "size": t.size,
                "id": t.id,
                "standoff": t.standoff,
            },
        }
    )


def one_robot_view(scenario: Scenario, entry: RobotEntry) -> Scenario:
    """The scene as one robot's report draws it: its start and tag, every obstacle."""
    return replace(scenario, robots=(RobotEntry("", entry.start, entry.target),))


def robot_mixer_overrides(name: str, overrides: list[str]) -> list[str]:
    """A robot's mixer overrides: its ``gap_patience`` drawn from its name (two robots that
    meet in a gap must not yield at the same tick; services/mixer/gap.py), then the
    command line's, which win."""
    return [f"gap_patience={patience_of(name)!r}", *overrides]


def pipeline_commands(
    config: RunConfig, scenario: Scenario, connect: str, overrides: list[str]
) -> tuple[list[str], dict[str, dict[str, list[str]]]]:
    """The sim's command line, and each robot's controllers' flags (for ``deploy.compose``)."""
    by_service = split_overrides(overrides)
    names = [e.name for e in scenario.robots]
    awaits = [f"{n}/{s}" for n in names for s in (*CONTROLLERS, RECORDER)]
    sim_flags = ["--scenario", scenario.source, "--await", *awaits]
    sim = service_command(
        "sim",
        connect,
        config.namespace,
        config.clock,
        config.profile,
        by_service["sim"],
        sim_flags,
        parent_pid=os.getpid(),
    )
    pipelines = {}
    for entry, ns in zip(
        scenario.robots, robot_namespaces(config.namespace, scenario), strict=True
    ):
        target = config.out / entry.name / TARGET_FILE
        extra = pipeline_flags(str(target), by_service)
        own = {**by_service, "mixer": robot_mixer_overrides(entry.name, by_service["mixer"])}
        pipelines[entry.name] = {
            name: service_command(
                name,
                connect,
                ns,
                config.clock,
                config.profile,
                own[name],
                extra[name],
                parent_pid=os.getpid(),
            )[len(SERVICE_ENTRY) + 1 :]
            for name in CONTROLLERS
        }
    return sim, pipelines


def progress_line(snapshots: dict[str, dict[str, Any]], outcomes: dict[str, str | None]) -> str:
    t = min(s["t"] for s in snapshots.values())
    parts = []
    for name, snap in snapshots.items():
        status = snap["status"]
        state = outcomes[name] or ("waiting" if status is None else f"state={status[1]}")
        parts.append(f"{name}: {state}")
    return f"t={t:6.2f}s  " + "  ".join(parts)


def run_robots(
    config: RunConfig, scenario: Scenario, robot: Robot, overrides: list[str], criterion: str
) -> dict[str, Any]:
    """Run a ``[[robots]]`` scene; return the scene's metrics (also written to
    ``config.out``)."""
    if config.compose or config.record or config.ros2:
        raise ValueError(
            "a scene of several robots runs each robot's controllers composed, without "
            "--compose, --record or --ros2"
        )
    config.out.mkdir(parents=True, exist_ok=True)
    for entry in scenario.robots:
        (config.out / entry.name).mkdir(exist_ok=True)
        (config.out / entry.name / TARGET_FILE).write_text(target_toml(scenario, entry))
    connect = config.router or endpoint(config.port or free_port())
    sim_command, pipelines = pipeline_commands(config, scenario, connect, overrides)
    namespaces = dict(
        zip(
            (e.name for e in scenario.robots),
            robot_namespaces(config.namespace, scenario),
            strict=True,
        )
    )
    timeout_s = min(scenario.timeout_s, config.max_sim_s or scenario.timeout_s)
    processes = Processes(config.out / "logs")
    wake = threading.Event()
    started = time.monotonic()
    error = None
    outcomes: dict[str, str | None] = dict.fromkeys(namespaces)
    counts: dict[str, tuple[dict[str, int], dict[str, int]]] = {}  # dropped, failed
    joins = client_config(connect) if config.router else router_config(connect)
    in_main_thread = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGTERM, raise_interrupted) if in_main_thread else None
    with zenoh.open(joins) as session:
        recorders = {
            n: Recorder(session, ns, on_end=wake.set, end_s=timeout_s)
            for n, ns in namespaces.items()
        }
        tokens = [
            session.liveliness().declare_token(liveliness_key(ns, RECORDER))
            for ns in namespaces.values()
        ]
        try:
            for name, flags in pipelines.items():
                spec = config.out / name / "compose.json"
                spec.write_text(json.dumps({"services": flags}, indent=2) + "\n")
                processes.start(name, [*COMPOSE_ENTRY, "--spec", str(spec)])
            processes.start("sim", sim_command)
            wait_started(session, config.namespace, list(namespaces), processes)
            watch(recorders, outcomes, processes, timeout_s, wake, config)
            for name, ns in namespaces.items():
                counts[name] = query_counts(session, ns)
        except (KeyboardInterrupt, StopRequested):
            error = "interrupted"
            log.warning("interrupted: stopping every service")
        except RuntimeError as exc:
            error = str(exc)
            log.error("%s", exc)
        finally:
            rss_mb = processes.peak_rss_mb()
            cpu_s = processes.cpu_s()
            processes.stop()
            for token in tokens:
                token.undeclare()
            for recorder in recorders.values():
                recorder.close()
            if in_main_thread:
                signal.signal(signal.SIGTERM, previous)
    wall_s = time.monotonic() - started
    per_robot = {}
    for entry in scenario.robots:
        record = recorders[entry.name].record
        result = metrics(
            record,
            scenario=f"{scenario.name}/{entry.name}",
            criterion=criterion,
            clock=config.clock,
            profile=config.profile,
            outcome=outcomes[entry.name] or "error",
            goal_pose=entry.target.goal_base_pose(robot),
            dropped=counts.get(entry.name, ({}, {}))[0],
            wall_s=wall_s,
            rss_mb=rss_mb,
            cpu_s=cpu_s,
            error=error,
            failed=counts.get(entry.name, ({}, {}))[1],
        )
        result["namespace"] = namespaces[entry.name]
        out = config.out / entry.name
        (out / "metrics.json").write_text(json.dumps(result, indent=2) + "\n")
        write_trace(out / "trace.csv", record)
        if config.report:
            from deploy.report import write_report

            write_report(out / "report.png", one_robot_view(scenario, entry), record, result, robot)
        per_robot[entry.name] = result
    scene = scene_metrics(scenario, per_robot, error, wall_s)
    (config.out / "metrics.json").write_text(json.dumps(scene, indent=2) + "\n")
    return scene


def scene_metrics(
    scenario: Scenario, per_robot: dict[str, dict[str, Any]], error: str | None, wall_s: float
) -> dict[str, Any]:
    """The scene's metrics.json: its outcome (``arrived`` iff every robot arrived, else the
    first other outcome in the scene's order), when the last robot arrived, and each robot's."""
    outcomes = [r["outcome"] for r in per_robot.values()]
    outcome = next((o for o in outcomes if o != "arrived"), "arrived")
    arrivals = [r["time_to_goal_s"] for r in per_robot.values()]
    return {
        "scenario": scenario.name,
        "outcome": outcome,
        "time_to_goal_s": max(arrivals) if outcome == "arrived" else None,
        "robots_arrived": sum(o == "arrived" for o in outcomes),
        "robots": per_robot,
        "error": error,
        "wall_s": round(wall_s, 1),
    }


def wait_started(
    session: zenoh.Session, namespace: str, robots: list[str], processes: Processes
) -> None:
    """Every robot's controllers alive (as the sim waits for them: :func:`wait_alive`);
    RuntimeError naming what is not, or the process that exited."""
    names = [f"{robot}/{service}" for robot in robots for service in CONTROLLERS]
    missing = wait_alive(
        session, namespace, names, START_TIMEOUT_S, lambda: bool(processes.exited())
    )
    raise_if_exited(processes)
    if missing:
        raise RuntimeError(f"not alive after start: {', '.join(sorted(missing))}")


def watch(
    recorders: dict[str, Recorder],
    outcomes: dict[str, str | None],
    processes: Processes,
    timeout_s: float,
    wake: threading.Event,
    config: RunConfig,
) -> None:
    """Wait until every robot has an outcome (each its first, into ``outcomes``), showing
    progress; RuntimeError when a process dies or the sim stalls."""
    last_t, last_progress_wall, last_print = -1.0, time.monotonic(), 0.0
    while True:
        wake.wait(WATCH_POLL_S)
        wake.clear()
        if config.cancel is not None and config.cancel.is_set():
            raise StopRequested()
        snapshots = {name: r.snapshot() for name, r in recorders.items()}
        for name, snap in snapshots.items():
            if outcomes[name] is None:
                outcomes[name] = robot_outcome(snap, timeout_s)
        now = time.monotonic()
        done = all(outcomes.values())
        if config.progress and (done or now - last_print >= PROGRESS_PERIOD_S):
            print(progress_line(snapshots, outcomes), flush=True)
            last_print = now
        if done:
            return
        raise_if_exited(processes)
        t = min(s["t"] for s in snapshots.values())
        if t > last_t:
            last_t, last_progress_wall = t, now
        elif now - last_progress_wall > STALL_TIMEOUT_S:
            raise RuntimeError(f"no progress of the sim for {STALL_TIMEOUT_S:.0f} s")


def outcome_line(result: dict[str, Any], out: Path) -> str:
    """The run's last line: each robot's outcome, and where the reports are."""
    robots = ", ".join(
        f"{name} {r['outcome']}" + (f" in {r['time_to_goal_s']} s" if r["time_to_goal_s"] else "")
        for name, r in result["robots"].items()
    )
    return (
        f"{result['scenario']}: {result['outcome']} ({robots})"
        + (f" ({result['error']})" if result["error"] else "")
        + f"; reports: {out}/ROBOT/report.png"
    )


def variations(
    name_or_file: str, count: int, seed: int, out: Path, jitter_m: float, jitter_deg: float
) -> list[Path]:
    """``count`` variations of a ``[[robots]]`` scene written into ``out`` (``NAME_KK.toml``):
    each robot's start moved and turned by a uniform draw within the jitters, from ``seed``."""
    path = resolve(name_or_file)
    data = tomllib.loads(path.read_text(encoding="utf-8"))
    robot = load_robot()
    if not parse_scenario(data, str(path)).several:
        raise ScenarioError(str(path), "robots", "expected a scene of several robots")
    rng = np.random.default_rng(seed)
    out.mkdir(parents=True, exist_ok=True)
    files = []
    for k in range(count):
        name = f"{data['name']}_{k:02d}"
        for _ in range(DRAWS):
            varied = {**data, "name": name, "robots": []}
            for entry in data["robots"]:
                x, y, yaw = entry["pose"]
                dx, dy = rng.uniform(-jitter_m, jitter_m, 2)
                turn = rng.uniform(-jitter_deg, jitter_deg)
                varied["robots"].append({**entry, "pose": [x + dx, y + dy, yaw + turn]})
            try:
                check_placement(parse_scenario(varied, name), robot)
                break
            except ScenarioError:
                continue
        else:
            raise ScenarioError(str(path), "robots", f"no placed variation in {DRAWS} draws")
        file = out / f"{name}.toml"
        file.write_text(room_toml(varied))
        files.append(file)
    return files


def table(results: list[dict[str, Any]]) -> str:
    """One row per variation: each robot's outcome and time, the nearest pass, collisions."""
    names = list(results[0]["robots"]) if results else []
    rows = ["| variation | " + " | ".join(names) + " | min clearance (m) | collisions |"]
    rows.append("|---" * (len(names) + 3) + "|")
    for result in results:
        robots = result["robots"].values()
        cells = [
            r["outcome"] + (f" {r['time_to_goal_s']:.1f} s" if r["time_to_goal_s"] else "")
            for r in robots
        ]
        clearance = min(
            (r["min_clearance_m"] for r in robots if r["min_clearance_m"] is not None), default=None
        )
        collisions = sum(r["collisions"] for r in robots)
        rows.append(
            f"| {result['scenario']} | "
            + " | ".join(cells)
            + f" | {clearance if clearance is not None else '-'} | {collisions} |"
        )
    arrived = sum(r["outcome"] == "arrived" for r in results)
    collided = sum(any(x["collisions"] for x in r["robots"].values()) for r in results)
    rows.append(
        f"\nevery robot arrived: {arrived}/{len(results)}; "
        f"variations with a collision: {collided}/{len(results)}"
    )
    return "\n".join(rows)


def main(argv: Sequence[str], command: str = "robots") -> int:
    parser = argparse.ArgumentParser(
        prog=f"reactive-nav {command}",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument(
        "--scenario", required=True, metavar="NAME|FILE", help="a scene of several robots"
    )
    parser.add_argument("--variations", type=int, default=10, metavar="N", help="how many runs")
    parser.add_argument("--seed", type=int, default=1, help="the variations' draws")
    parser.add_argument(
        "--jitter-m", type=float, default=JITTER_M, help="each start moved by up to this in x, y"
    )
    parser.add_argument(
        "--jitter-deg", type=float, default=JITTER_DEG, help="each start turned by up to this"
    )
    parser.add_argument(
        "--out",
        type=Path,
        default=Path("out") / "robots",
        help="the variations' files, each run's folder, robots.json",
    )
    add_run_args(parser)
    args = parser.parse_args(list(argv))
    configure_logging(args.log_level, command)
    overrides = with_realism(args.realism, args.overrides)
    try:
        checked_settings(args.criterion, overrides, args.profile)
        files = variations(
            args.scenario, args.variations, args.seed, args.out, args.jitter_m, args.jitter_deg
        )
    except (ScenarioError, ValueError) as exc:
        print(f"reactive-nav {command}: {exc}", file=sys.stderr)
        return 2
    results = []
    for file in files:
        config = RunConfig(
            str(file),
            args.out / file.stem,
            args.criterion,
            args.clock,
            args.profile,
            args.namespace,
            overrides=overrides,
            progress=False,
            max_sim_s=args.max_sim_s,
        )
        results.append(run_scenario(config))
        print(outcome_line(results[-1], config.out), flush=True)
    (args.out / "robots.json").write_text(json.dumps(results, indent=2) + "\n")
    print(table(results))
    return 0 if all(r["outcome"] == "arrived" for r in results) else 1
