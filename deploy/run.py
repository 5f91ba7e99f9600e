"""``reactive-nav run``: one scenario end to end. A Zenoh router hosted in this process, every
service as its own process (or several in one with ``--compose``), progress on the terminal, and at
the end ``metrics.json``, ``trace.csv`` and ``report.png`` (docs/record.md). A scene of several
robots (``[[robots]]``) runs as :mod:`deploy.robots` says. Exit status 0 iff
the robot arrived; 2, with nothing started or written, for a bad scenario, namespace or --set.

The criterion is one setting, the mixer's parameter ``criterion``: ``--criterion X`` sets it, as
``--set mixer.criterion=X`` does; given both, they must agree; given neither, the mixer's
default (services/mixer/params.toml) holds. metrics.json records the one the mixer ran with.

In realtime, a sim that falls behind the wall clock (the machine is too slow: every sensor
rate falls with it) is said once, and metrics.json has the run's real_time_factor."""

from __future__ import annotations

import argparse
import json
import logging
import os
import shutil
import signal
import sys
import threading
import time
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import zenoh

from common import params as params_mod
from common.liveliness import Liveliness
from common.node import CLOCK_MODES, configure_logging
from common.params import PROFILES
from common.robot import Robot, load_robot
from common.ros2_wire import MODES as ROS2_MODES
from common.topics import (
    DEFAULT_NAMESPACE,
    RECORD_TOKEN,
    check_namespace,
    info_key,
    liveliness_key,
)
from deploy.launch import (
    COMPOSE_ENTRY,
    SERVICE_ENTRY,
    Processes,
    check_parameters,
    client_config,
    endpoint,
    free_port,
    pipeline_flags,
    router_config,
    service_command,
    setting,
    split_overrides,
)
from deploy.record import Recorder, metrics, write_trace
from deploy.services import CONTROLLERS, SERVICE_MODULES
from services.mixer.model import CRITERIA, MixerParams
from services.mixer.model import PARAMS_FILE as MIXER_PARAMS_FILE
from sim_bridge import realism
from sim_bridge.rooms import check_placement
from sim_bridge.scenario import Scenario, ScenarioError, catalogue, load_scenario

log = logging.getLogger(__name__)

RECORDER = "recorder"
BAG_DIR = "bag"  # run --record: the bag's directory in the run's out
BAG_PROCESS = "record"  # ... and its process (logs/record.log)
BAG_CLOSE_S = 30.0  # for it to write the bag from its spool and close it: this long, and ...
BAG_CLOSE_PER_SIM_S = 2.0  # ... this long per sim second recorded (~0.5 s here, when idle)
CLI_ENTRY = (sys.executable, "-m", "deploy.cli")
ROS2_GATEWAY = "ros2_gateway"
START_TIMEOUT_S = 60.0  # every service alive (imports, MuJoCo, EGL) on a loaded 2-core machine
STALL_TIMEOUT_S = 30.0  # no sim progress for this long (wall): the run is an error
PROGRESS_PERIOD_S = 1.0
WATCH_POLL_S = 0.5  # between the recorder's end events, how often the watcher looks at the run
# Realtime: the sim's pace (sim s per wall s) over the last PACE_WINDOW_S of wall time; below
# PACE_WARN_BELOW the run says once that it falls behind.
PACE_WINDOW_S = 5.0
PACE_WARN_BELOW = 0.95


# --compose: which services share one process
COMPOSE_GROUPS = {"all": tuple(SERVICE_MODULES), "controllers": CONTROLLERS}


class StopRequested(Exception):  # noqa: N818 (a request, not an error)
    """Ctrl-C or SIGTERM: stop everything and write what was recorded."""


@dataclass
class RunConfig:
    scenario: str
    out: Path
    criterion: str | None = None  # None: --set mixer.criterion, else the mixer's default
    clock: str = "lockstep"
    profile: str = "default"
    namespace: str = DEFAULT_NAMESPACE
    port: int | None = None
    overrides: list[str] = field(default_factory=list)  # SERVICE.NAME=VALUE
    progress: bool = True
    report: bool = True
    max_sim_s: float | None = None  # end the run (as a timeout) sooner than the scenario's
    compose: str | None = None  # None, or which services share one process (COMPOSE_GROUPS)
    record: bool = False  # every key into out/bag, a rosbag2 MCAP bag (deploy/bag.py)
    ros2: str | None = None  # the sim as a ROS 2 robot in this mode, behind ros2_gateway
    cancel: threading.Event | None = None  # set from another thread to stop the run
    router: str | None = None  # join this router (a fleet's) instead of hosting one


def settings(criterion: str | None, overrides: Sequence[str]) -> list[str]:
    """A run's ``--set SERVICE.NAME=VALUE`` with ``--criterion`` as ``mixer.criterion``: one
    setting, said once. ValueError when both are given and differ."""
    given = setting(overrides, "mixer", "criterion")
    if criterion is None or given == criterion:
        return list(overrides)
    if given is not None:
        raise ValueError(
            f"--criterion {criterion} and --set mixer.criterion={given} disagree: give one of them"
        )
    return [*overrides, f"mixer.criterion={criterion}"]


def checked_settings(
    criterion: str | None,
    overrides: Sequence[str],
    profile: str,
    services: Sequence[str] = tuple(SERVICE_MODULES),
) -> tuple[list[str], str]:
    """A run's settings (:func:`settings`) and the criterion the mixer will run with, every
    service's parameters loaded with them first, so that a bad one is refused before anything
    starts (ValueError; a ParamError names the service and the parameter)."""
    resolved = settings(criterion, overrides)
    loaded = check_parameters(resolved, profile, services)
    return resolved, loaded["mixer"].criterion


def checked_scenario(name_or_file: str, robot: Robot) -> Scenario:
    """The scenario, loaded and its obstacles' placement checked as the sim will (ScenarioError
    naming the file and the problem, before anything starts)."""
    scenario = load_scenario(name_or_file)
    check_placement(scenario, robot)
    return scenario


def run_services(config: RunConfig) -> tuple[str, ...]:
    """The services a run starts: the pipeline's, and the gateway with ``ros2``."""
    return (*SERVICE_MODULES, *((ROS2_GATEWAY,) if config.ros2 else ()))


def ros2_settings(config: RunConfig) -> list[str]:
    """``run --ros2 MODE``: the sim a ROS 2 robot in that mode, the gateway in the same."""
    if config.ros2 is None:
        return []
    if config.ros2 not in ROS2_MODES:
        raise ValueError(f"--ros2 {config.ros2!r}: expected one of {', '.join(ROS2_MODES)}")
    return [f"sim.ros2={config.ros2}", f"{ROS2_GATEWAY}.mode={config.ros2}"]


def service_commands(
    config: RunConfig, scenario_file: str, connect: str, overrides: Sequence[str]
) -> dict[str, list[str]]:
    """Each service's command line, with the run's settings ``overrides`` (:func:`settings`)."""
    by_service = split_overrides(overrides)
    awaits = (RECORDER, ROS2_GATEWAY) if config.ros2 else (RECORDER,)
    extra = pipeline_flags(scenario_file, by_service, awaits=awaits)
    return {
        name: service_command(
            name,
            connect,
            config.namespace,
            config.clock,
            config.profile,
            by_service[name],
            extra[name],
            parent_pid=os.getpid(),  # they exit with this process, however it ends
        )
        for name in run_services(config)
    }


def start_services(processes: Processes, commands: dict[str, list[str]], config: RunConfig) -> None:
    """Each service its own process, or (``compose``) a group of them in one, started first,
    and the others each in its own (the sim last, as without)."""
    composed = composed_services(config.compose)
    if composed:
        flags = {name: commands[name][len(SERVICE_ENTRY) + 1 :] for name in composed}
        spec = config.out / "compose.json"
        spec.write_text(json.dumps({"services": flags}, indent=2) + "\n")
        processes.start("composed", [*COMPOSE_ENTRY, "--spec", str(spec)])
    for name, command in commands.items():
        if name not in composed:
            processes.start(name, command)


def composed_services(compose: str | None) -> tuple[str, ...]:
    """The services that ``compose`` puts in one process (none for None)."""
    if compose is None:
        return ()
    try:
        return COMPOSE_GROUPS[compose]
    except KeyError:
        raise ValueError(
            f"--compose {compose!r}: expected one of {', '.join(COMPOSE_GROUPS)}"
        ) from None


def query_counts(session: zenoh.Session, namespace: str) -> tuple[dict[str, int], dict[str, int]]:
    """Each live service's count of malformed payloads dropped and of computations that
    failed (from its info queryable)."""
    dropped, failed = {}, {}
    for reply in session.get(info_key(namespace, "*"), timeout=2.0):
        if reply.ok is None:
            continue
        info = json.loads(reply.ok.payload.to_bytes())
        dropped[info["name"]] = sum(info.get("dropped", {}).values())
        failed[info["name"]] = sum(info.get("failed", {}).values())
    return dropped, failed


def progress_line(snapshot: dict[str, Any]) -> str:
    status = snapshot["status"]
    if status is None:
        return f"t={snapshot['t']:6.2f}s  waiting for the mixer"
    _, state, controller, d_os, error_px, guard = status
    d_text = f"{d_os:5.2f} m" if d_os == d_os else "  -- "
    e_text = f"{error_px:6.1f} px" if error_px == error_px else "   lost"
    return (
        f"t={snapshot['t']:6.2f}s  state={state} {controller:<6}  d(Os)={d_text}  "
        f"corner error={e_text}" + ("  GUARD" if guard else "")
    )


def outcome_of(snapshot: dict[str, Any], timeout_s: float) -> str | None:
    if snapshot["contacts"] is not None:
        return "collision"
    if snapshot["arrived_t"] is not None:
        return "arrived"
    if snapshot["target_lost_t"] is not None:
        return "target_lost"
    if snapshot["t"] >= timeout_s:
        return "timeout"
    return None


def raise_interrupted(_signum: int, _frame: Any) -> None:
    """SIGTERM's handler: stop as Ctrl-C does (StopRequested)."""
    raise StopRequested()


def run_scenario(config: RunConfig) -> dict[str, Any]:
    """Run one scenario; return its metrics (also written to ``config.out``). A bad scenario,
    namespace or setting raises ScenarioError or ValueError before anything starts or is
    written."""
    robot = load_robot()
    scenario = checked_scenario(config.scenario, robot)
    check_namespace(config.namespace)
    overrides, criterion = checked_settings(
        config.criterion,
        [*ros2_settings(config), *config.overrides],
        config.profile,
        run_services(config),
    )
    if scenario.several:
        from deploy.robots import run_robots  # it builds on this module

        return run_robots(config, scenario, robot, overrides, criterion)
    config.out.mkdir(parents=True, exist_ok=True)
    connect = config.router or endpoint(config.port or free_port())
    commands = service_commands(config, scenario.source, connect, overrides)
    target = scenario.target
    wake = threading.Event()
    processes = Processes(config.out / "logs")
    started = time.monotonic()
    outcome, error = "error", None
    in_main_thread = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGTERM, raise_interrupted) if in_main_thread else None
    joins = client_config(connect) if config.router else router_config(connect)
    with zenoh.open(joins) as session:
        timeout_s = min(scenario.timeout_s, config.max_sim_s or scenario.timeout_s)
        recorder = Recorder(session, config.namespace, on_end=wake.set, end_s=timeout_s)
        liveliness = Liveliness(session, config.namespace)
        token = session.liveliness().declare_token(liveliness_key(config.namespace, RECORDER))
        bag = Processes(config.out / "logs")
        dropped: dict[str, int] = {}
        failed: dict[str, int] = {}
        rss_mb: dict[str, float] = {}
        cpu_s: dict[str, float] = {}
        try:
            start_bag(bag, liveliness, config, scenario, connect, overrides)
            start_services(processes, commands, config)
            missing = liveliness.wait_for(
                run_services(config), START_TIMEOUT_S, give_up=lambda: bool(processes.exited())
            )
            raise_if_exited(processes)
            if missing:
                raise RuntimeError(f"not alive after start: {', '.join(sorted(missing))}")
            outcome = watch(
                recorder,
                processes,
                timeout_s,
                wake,
                config.progress,
                config.cancel,
                realtime=config.clock == "realtime",
            )
            dropped, failed = query_counts(session, config.namespace)
            rss_mb = processes.peak_rss_mb()
            cpu_s = processes.cpu_s()
        except (KeyboardInterrupt, StopRequested):
            error = "interrupted"
            log.warning("interrupted: stopping every service")
        except RuntimeError as exc:
            error = str(exc)
            log.error("%s", exc)
        finally:
            processes.stop()
            # after the services: it has all they sent
            bag.stop(BAG_CLOSE_S + BAG_CLOSE_PER_SIM_S * recorder.record.sim_time_s)
            if bag.exited().get(BAG_PROCESS, 0) != 0:
                log.error("the recording failed:\n%s", bag.log_tail(BAG_PROCESS))
            elif config.record:
                print(f"bag: {bag.log_tail(BAG_PROCESS, lines=1)}", file=sys.stderr)
            token.undeclare()
            liveliness.close()
            recorder.close()
            if in_main_thread:
                signal.signal(signal.SIGTERM, previous)
    result = metrics(
        recorder.record,
        scenario=scenario.name,
        criterion=criterion,
        clock=config.clock,
        profile=config.profile,
        outcome=outcome,
        goal_pose=target.goal_base_pose(robot),
        dropped=dropped,
        wall_s=time.monotonic() - started,
        rss_mb=rss_mb,
        cpu_s=cpu_s,
        error=error,
        failed=failed,
    )
    (config.out / "metrics.json").write_text(json.dumps(result, indent=2) + "\n")
    write_trace(config.out / "trace.csv", recorder.record)
    if config.report:
        from deploy.report import write_report

        write_report(config.out / "report.png", scenario, recorder.record, result, robot)
    return result


def start_bag(
    bag: Processes,
    liveliness: Liveliness,
    config: RunConfig,
    scenario: Scenario,
    connect: str,
    overrides: Sequence[str],
) -> None:
    """With ``config.record``, ``reactive-nav record`` in a process of its own (so writing the
    bag never holds up the router in this one) into ``out/bag`` (the last run's replaced, as its
    metrics.json is), with the run's settings for a replay; returns once it is subscribed, before
    any service starts, so it misses nothing."""
    if not config.record:
        return
    from deploy.bag import spool_path  # rosbags' typestore: loaded only to record

    path = config.out / BAG_DIR
    if path.exists():
        shutil.rmtree(path)
    if spool_path(path).exists():  # a recording killed last time left it, as the bag it replaces
        log.warning(
            "removing %s, the last recording's, which never wrote its bag", spool_path(path)
        )
        spool_path(path).unlink()
    settings = config.out / "bag_run.json"
    settings.write_text(
        json.dumps(
            {
                "scenario_name": scenario.name,
                "scenario_toml": Path(scenario.source).read_text(),
                "clock": config.clock,
                "profile": config.profile,
                "settings": list(overrides),
                "namespace": config.namespace,
            }
        )
    )
    bag.start(
        BAG_PROCESS,
        [
            *CLI_ENTRY,
            "record",
            "--namespace",
            config.namespace,
            "--out",
            str(path),
            "--run-settings",
            str(settings),
            "--connect",
            connect,
            "--exit-with-parent",
            str(os.getpid()),
        ],
    )
    if liveliness.wait_for([RECORD_TOKEN], START_TIMEOUT_S, give_up=lambda: bool(bag.exited())):
        raise RuntimeError(
            f"the recording did not start: {bag.log_tail(BAG_PROCESS) or 'no output'}"
        )


class Pace:
    """The sim's pace, sim seconds per wall second, over a sliding window of wall time: once
    the window is full, :meth:`update` gives the pace the first time it is below ``warn_below``
    (then None for good: said once)."""

    def __init__(self, window_s: float = PACE_WINDOW_S, warn_below: float = PACE_WARN_BELOW):
        self.window_s, self.warn_below = window_s, warn_below
        self._samples: deque[tuple[float, float]] = deque()  # (wall s, sim s)
        self._warned = False

    def update(self, wall_s: float, sim_s: float) -> float | None:
        if self._warned or sim_s <= 0.0:  # the sim's clock has not started yet
            return None
        self._samples.append((wall_s, sim_s))
        while len(self._samples) > 1 and wall_s - self._samples[1][0] >= self.window_s:
            self._samples.popleft()
        first_wall, first_sim = self._samples[0]
        if wall_s - first_wall < self.window_s:
            return None
        pace = (sim_s - first_sim) / (wall_s - first_wall)
        if pace >= self.warn_below:
            return None
        self._warned = True
        return pace


def pace_warning(pace: float) -> str:
    return (
        f"realtime: the sim falls behind the wall clock ({pace:.2f} sim s per wall s over the "
        f"last {PACE_WINDOW_S:.0f} s, below {PACE_WARN_BELOW}): this machine is too slow for "
        "realtime and every sensor rate falls with it; lockstep does not"
    )


def raise_if_exited(processes: Processes) -> None:
    """RuntimeError naming a service that has exited, with its status and the end of its log."""
    exited = processes.exited()
    if exited:
        name, status = next(iter(exited.items()))
        raise RuntimeError(f"{name} exited with status {status}:\n{processes.log_tail(name)}")


def watch(
    recorder: Recorder,
    processes: Processes,
    timeout_s: float,
    wake: threading.Event,
    progress: bool,
    cancel: threading.Event | None = None,
    *,
    realtime: bool = False,
) -> str:
    """Wait for an outcome, showing progress (and, in ``realtime``, saying once when the sim
    falls behind the wall clock); RuntimeError when a service dies or stalls, StopRequested
    when ``cancel`` is set."""
    last_t, last_progress_wall, last_print = -1.0, time.monotonic(), 0.0
    pace = Pace()
    while True:
        wake.wait(WATCH_POLL_S)
        wake.clear()
        if cancel is not None and cancel.is_set():
            raise StopRequested()
        snapshot = recorder.snapshot()
        outcome = outcome_of(snapshot, timeout_s)
        now = time.monotonic()
        if progress and (outcome or now - last_print >= PROGRESS_PERIOD_S):
            print(progress_line(snapshot), flush=True)
            last_print = now
        behind = pace.update(now, snapshot["t"]) if realtime else None
        if behind is not None:
            if progress:
                print(pace_warning(behind), flush=True)
            else:
                log.warning("%s", pace_warning(behind))
        if outcome is not None:
            return outcome
        raise_if_exited(processes)
        if snapshot["t"] > last_t:
            last_t, last_progress_wall = snapshot["t"], now
        elif now - last_progress_wall > STALL_TIMEOUT_S:
            raise RuntimeError(f"no progress of the sim for {STALL_TIMEOUT_S:.0f} s")


def add_run_args(parser: argparse.ArgumentParser) -> None:
    """The flags ``run`` shares with its callers: how the pipeline runs, not where."""
    mixer_default = params_mod.load(MixerParams, MIXER_PARAMS_FILE).criterion
    parser.add_argument(
        "--criterion",
        choices=CRITERIA,
        default=None,
        help="the mixer's criterion, i.e. --set mixer.criterion=X (default: that --set if "
        f"given, else the mixer's default, {mixer_default}); given both, they must agree",
    )
    parser.add_argument(
        "--clock",
        choices=CLOCK_MODES,
        default="lockstep",
        help="lockstep (default): each tick waits for the mixer's commands, runs are "
        "reproducible; realtime: the sim steps against the wall clock",
    )
    parser.add_argument(
        "--profile",
        choices=PROFILES,
        default="default",
        help="default: the thesis' laws with the remedies a robot needs; thesis: the "
        "published method exactly (docs/design.md#profiles)",
    )
    parser.add_argument(
        "--namespace",
        default=DEFAULT_NAMESPACE,
        help=f"the prefix of every key (default {DEFAULT_NAMESPACE})",
    )
    parser.add_argument("--port", type=int, help="the router's port (default: a free one)")
    parser.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="SERVICE.NAME=VALUE",
        help="a service's parameter, VALUE in TOML (repeatable; every parameter is in its "
        "service's params.toml); checked before anything starts",
    )
    add_realism_arg(parser)
    add_compose_arg(
        parser,
        "services in one process over one Zenoh session (like ROS 2 composition): 'all' (the "
        "default for a bare --compose) every service, 'controllers' every service but the sim, "
        "which keeps its own process (and its own core)",
    )
    parser.add_argument(
        "--ros2",
        choices=ROS2_MODES,
        help="the sim as a ROS 2 robot (rmw_zenoh, or zenoh-bridge-ros2dds' layout) and "
        "ros2_gateway between it and the services (docs/ros2.md)",
    )
    parser.add_argument(
        "--record",
        action="store_true",
        help=f"record every key into OUT/{BAG_DIR}, a rosbag2 bag with MCAP storage that "
        "ros2 bag, Foxglove and Lichtblick open (docs/recording.md)",
    )
    parser.add_argument(
        "--max-sim-s",
        type=float,
        metavar="S",
        help="end each run after S sim seconds if the scenario's timeout_s is "
        "longer (a quick check; the outcome is then timeout)",
    )
    parser.add_argument(
        "--log-level", default="WARNING", help="this process's log level (default WARNING)"
    )


def add_compose_arg(parser: argparse.ArgumentParser, help_text: str) -> None:
    """``--compose [all|controllers]`` (a bare ``--compose``: all), for run and suite."""
    parser.add_argument(
        "--compose", nargs="?", const="all", choices=tuple(COMPOSE_GROUPS), help=help_text
    )


def add_realism_arg(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--realism",
        action="store_true",
        help="the sensor and actuation errors of a real robot (sim_bridge/realism.toml: laser "
        "noise, dropped beams and a turned mount; image noise, motion blur, a miscalibrated "
        "focal length and a small print of the tag; a slipping wheel and a delayed command), "
        "as --set sim.NAME=VALUE before any --set given (docs/design.md#realism)",
    )


def with_realism(realism_on: bool, overrides: Sequence[str]) -> list[str]:
    """The run's ``--set`` overrides, the ``--realism`` set first when asked (a ``--set`` of
    the same name, coming later, wins)."""
    return [*(realism.overrides() if realism_on else []), *overrides]


def catalogue_text() -> str:
    """What there is to choose from, from the code: the scenes, criteria, clocks, profiles."""
    return "\n".join(
        [
            "scenes (--scenario NAME; or a scenario file, docs/scenarios.md):",
            *(f"  {name}" for name in catalogue()),
            f"criteria (--criterion): {', '.join(CRITERIA)}",
            f"clocks (--clock): {', '.join(CLOCK_MODES)}",
            f"profiles (--profile): {', '.join(PROFILES)}",
        ]
    )


def run_parser(command: str = "run") -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog=f"reactive-nav {command}",
        description=__doc__,
        epilog=catalogue_text(),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument(
        "--scenario",
        required=True,
        metavar="NAME|FILE",
        help="a catalogue scene (below) or a scenario file",
    )
    parser.add_argument(
        "--out",
        type=Path,
        default=None,
        metavar="DIR",
        help="where metrics.json, trace.csv, report.png and logs/ go (default: out/run/SCENARIO)",
    )
    add_run_args(parser)
    return parser


def outcome_line(result: dict[str, Any], out: Path) -> str:
    """The run's last line: its outcome and where its report is."""
    return (
        f"{result['scenario']}: {result['outcome']}"
        + (f" in {result['time_to_goal_s']} s" if result["time_to_goal_s"] else "")
        + (f" ({result['error']})" if result["error"] else "")
        + f"; report: {out / 'report.png'} (metrics.json, trace.csv and logs/ beside it)"
    )


def main(argv: Sequence[str], command: str = "run") -> int:
    args = run_parser(command).parse_args(list(argv))
    configure_logging(args.log_level, "run")
    out = args.out or Path("out") / "run" / Path(args.scenario).stem
    config = RunConfig(
        args.scenario,
        out,
        args.criterion,
        args.clock,
        args.profile,
        args.namespace,
        args.port,
        with_realism(args.realism, args.overrides),
        max_sim_s=args.max_sim_s,
        compose=args.compose,
        record=args.record,
        ros2=args.ros2,
    )
    try:
        result = run_scenario(config)
    except (ScenarioError, ValueError) as exc:
        print(f"reactive-nav {command}: {exc}", file=sys.stderr)
        return 2
    if "robots" in result:
        from deploy.robots import outcome_line as robots_outcome_line

        print(robots_outcome_line(result, out))
    else:
        print(outcome_line(result, out))
    return 0 if result["outcome"] == "arrived" else 1
