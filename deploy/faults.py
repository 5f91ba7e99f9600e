"""``reactive-nav faults``: a fault injected into the supervised deployment (``up``, realtime) at
a sim time, and what the robot did (docs/reliability.md).

``--fault KIND:TARGET@T[+D]``: at sim time T (s), ``kill:SERVICE`` SIGKILLs the service's
process (the supervisor starts it again), ``hang:SERVICE`` SIGSTOPs it and SIGCONTs it D s later
(default :data:`HANG_S`), ``break:network`` cuts every link for D s (default :data:`BREAK_S`):
the services are then the router's clients, every message through it, and the router is
SIGSTOPped and SIGCONTed. Each fault is its own run of the scenario, from ``up`` to ``down``;
without ``--fault``, the table: every service killed, every service hung, one break.

For each: when the fault happened (sim time), when the mixer first commanded zero after it,
when the sim found its command stale and began to brake (its log), when the base stood still
(from the truth: |v| < :data:`STILL_MPS`, |ω| < :data:`STILL_RADPS`), when supervisord spawned
a killed service again (its log), when the service was back (its liveliness token put again,
by a new process after a kill; every service's after a break), and the outcome (arrived,
collision, timeout, target lost). A killed or hung sim is the robot itself: its base stops
with it, and a killed one starts a new episode, which the controllers must drive. Written to
``OUT/faults.json`` and printed as a table; each run's trace.csv beside its logs.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import signal
import sys
import threading
import time
import uuid
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from datetime import datetime
from pathlib import Path
from typing import Any

import zenoh

from common.messages import NS_PER_S
from common.topics import liveliness_key
from deploy import supervise
from deploy.launch import LOOPBACK, client_config, free_port
from deploy.record import Record, Recorder, contact_episodes, write_trace
from deploy.run import outcome_of
from deploy.services import SERVICE_MODULES
from sim_bridge.scenario import load_scenario, resolve
from sim_bridge.truth import STILL_MPS, STILL_RADPS

KINDS = ("kill", "hang", "break")
HANG_S = 3.0  # a hang longer than the services' lease (2 s): their tokens go, then come back
BREAK_S = 2.0  # the network break
NETWORK = "network"  # break's target: the router stopped, every service its client
REACH_TIMEOUT_S = 120.0  # wall: the sim reaching the fault's time (startup, a slow machine)
BACK_TIMEOUT_S = 60.0  # wall: the service back after the fault
POLL_S = 0.05
STALE_WINDOW_S = 1.0  # sim s past the fault's end in which a stale command is its doing
TRUTH_GAP_S = 0.1  # truth rows further apart than this (sim s): some were lost
# sim s: a faulted publisher's outputs stop this long at least (a killed stage is back in
# ~1.1 s, a hang lasts 3 s, a break 2 s), a healthy one's never (it skips a few frames)
SILENCE_S = 0.8
SPAWNED_LINE = re.compile(
    r"^(?P<stamp>\S+ \S+) INFO spawned: '(?P<name>\w+)' with pid", re.MULTILINE
)
READY_LINE = re.compile(
    r"^(?P<stamp>\S+ \S+) (?P<name>\w+)\[\d+\] INFO (?P=name) ready on", re.MULTILINE
)
LOG_TIME = "%Y-%m-%d %H:%M:%S,%f"
STALE_LINE = re.compile(r"cmd_vel stale at t=(?P<t>[0-9.]+) s")
FOLLOWS_LINE = re.compile(r"cmd_vel at t=(?P<t>[0-9.]+) s: the base follows it")
STILL_LINE = re.compile(r"base still at t=(?P<t>[0-9.]+) s")
STAMPED_STALE_LINE = re.compile(r"^(?P<stamp>\S+ \S+) .*" + STALE_LINE.pattern, re.MULTILINE)
STAMPED_FOLLOWS_LINE = re.compile(r"^(?P<stamp>\S+ \S+) .*" + FOLLOWS_LINE.pattern, re.MULTILINE)
TOKEN_QUERY_S = 1.0
FAULT = re.compile(r"^(?P<kind>\w+):(?P<target>\w+)@(?P<at>[0-9.]+)(?:\+(?P<dur>[0-9.]+))?$")
DEFAULT_AT_S = 15.0  # armchair: the robot is driving (its spiral starts near 10 s)
SCENARIO = "armchair"


@dataclass(frozen=True)
class Fault:
    kind: str
    target: str
    at_s: float
    duration_s: float = 0.0

    @classmethod
    def parse(cls, text: str) -> Fault:
        """``KIND:SERVICE@T[+D]``; ValueError naming what is wrong."""
        match = FAULT.match(text)
        if match is None:
            raise ValueError(f"--fault {text!r}: expected KIND:TARGET@T[+D], e.g. kill:mixer@20")
        kind, target = match["kind"], match["target"]
        if kind not in KINDS:
            raise ValueError(f"--fault {text!r}: kind {kind!r}: expected one of {KINDS}")
        targets = (NETWORK,) if kind == "break" else SERVICE_MODULES
        if target not in targets:
            raise ValueError(f"--fault {text!r}: {kind} takes one of {targets}, not {target!r}")
        if kind == "kill" and match["dur"] is not None:
            raise ValueError(f"--fault {text!r}: a kill has no duration")
        duration = float(match["dur"]) if match["dur"] is not None else DURATION_S[kind]
        return cls(kind, target, float(match["at"]), duration)

    def __str__(self) -> str:
        tail = f"+{self.duration_s:g}" if self.lasts else ""
        return f"{self.kind}:{self.target}@{self.at_s:g}{tail}"

    @property
    def lasts(self) -> bool:
        """Whether it ends by itself (SIGCONT after its duration), not by a restart."""
        return self.kind != "kill"


DURATION_S = {"kill": 0.0, "hang": HANG_S, "break": BREAK_S}


def table_faults(at_s: float = DEFAULT_AT_S) -> list[Fault]:
    """Every service killed, every service hung, and one network break."""
    faults = [
        Fault(kind, name, at_s, DURATION_S[kind])
        for kind in ("kill", "hang")
        for name in SERVICE_MODULES
    ]
    return [*faults, Fault("break", NETWORK, at_s, BREAK_S)]


@dataclass
class FaultResult:
    fault: str
    fault_t_s: float | None  # sim time it was injected at
    zero_command_after_s: float | None  # the mixer's first zero cmd_vel after it (sim s)
    stale_after_s: float | None  # the sim's cmd_vel timeout began to brake (sim s; its log)
    still_after_s: float | None  # the base stood still (sim s after the fault)
    restarted_after_s: float | None  # a kill: supervisord spawned it again (wall s after)
    back_after_s: float | None  # the service held its token again (wall s after the fault)
    outcome: str
    collisions: int
    t_goal_s: float | None
    error: str | None = None
    run_dir: str | None = None  # its logs, supervisord.conf and trace.csv


def output_stamps(record: Record, target: str) -> list[float]:
    """The sim stamps (s) of what ``target`` publishes that the record holds: a stage's
    outputs, the mixer's commands, the sim's truth (for a network break, the truth, which
    the cut loses)."""
    if target in record.stage_wall:
        return sorted(ns / NS_PER_S for ns in record.stage_wall[target])
    if target == "mixer":
        return [t for t, _v, _w in record.commands]
    return [row[0] for row in record.truth]


def silence_start(stamps: Sequence[float], since_s: float, silence_s: float) -> float | None:
    """The last stamp at or after ``since_s`` before the first gap of ``silence_s`` or more:
    when a publisher fell silent, in its own stamps (no receiver's lag in them)."""
    last = None
    for t in stamps:
        if t < since_s:
            continue
        if last is not None and t - last >= silence_s:
            return last
        last = t
    return None


def fault_time(record: Record, fault: Fault, heard_t: float) -> float:
    """The sim time of the fault: when its target fell silent, by the stamps of what it
    publishes, searched from :data:`SILENCE_S` before ``heard_t``, the sim time the
    recorder had heard when the fault went in. On a loaded machine the recorder hears the
    sim seconds late, so ``heard_t`` alone reads early (by 5 s in a busy make test). A
    target that never fell silent (a hang shorter than the search): ``heard_t``."""
    if fault.kind == "kill" and fault.target == "sim":
        return heard_t  # a new episode's stamps start again at 0
    stamps = output_stamps(record, fault.target)
    silent = silence_start(stamps, heard_t - SILENCE_S, SILENCE_S)
    return heard_t if silent is None else max(heard_t, silent)


def first_zero_command(commands: Sequence[tuple], t0: float) -> float | None:
    """Sim seconds from ``t0`` to the first (t, v, ω) command at or after it that is zero."""
    return next((round(t - t0, 3) for t, v, w in commands if t >= t0 and v == w == 0), None)


def first_still(truth: Sequence[tuple], t0: float) -> float | None:
    """Sim seconds from ``t0`` to the first truth row at or after it with the base still
    (its velocity, the row's 6th and 7th values, below the still thresholds); None if it
    never was, or if rows are missing before it (a cut network drops the sim's truth: the
    first row after the gap would overstate the time)."""
    last = None
    for t, *_, v, omega, _clearance, _contacts in truth:
        if t < t0:
            last = t
            continue
        if last is not None and t - last > TRUTH_GAP_S:
            return None
        last = t
        if abs(v) < STILL_MPS and abs(omega) < STILL_RADPS:
            return round(t - t0, 3)
    return None


def log_time(stamp: str) -> float:
    """A log line's time (supervisord's and the services' format) as time.time() counts."""
    return datetime.strptime(stamp, LOG_TIME).timestamp()


def first_line_after(
    line: re.Pattern[str], log_text: str, name: str, since_epoch_s: float
) -> float | None:
    """Wall seconds from ``since_epoch_s`` (time.time()) to the first ``line`` match for
    ``name`` (its ``stamp`` and ``name`` groups) at or after it."""
    for match in line.finditer(log_text):
        if match["name"] != name:
            continue
        stamp = log_time(match["stamp"])
        if stamp >= since_epoch_s:
            return round(stamp - since_epoch_s, 3)
    return None


def first_spawn(supervisord_log: str, name: str, since_epoch_s: float) -> float | None:
    """Supervisord's first "spawned" line for ``name`` at or after ``since_epoch_s``: when the
    supervisor started the service again (wall seconds after)."""
    return first_line_after(SPAWNED_LINE, supervisord_log, name, since_epoch_s)


def first_ready(service_log: str, name: str, since_epoch_s: float) -> float | None:
    """The first "NAME ready" line of the service's log at or after ``since_epoch_s``: a
    restarted process serving (common/node.py logs it, then declares its token)."""
    return first_line_after(READY_LINE, service_log, name, since_epoch_s)


def first_stale(sim_log: str, t0: float, within_s: float) -> float | None:
    """Sim seconds from ``t0`` to the first time within ``within_s`` of it that the sim found
    its cmd_vel stale and began to brake, by its own log (sim_bridge/node.py
    ``CommandWatch``), which no network cut loses. (Later ones are not the fault's doing.) If
    the command was already stale at ``t0`` (its last line before then says so: on a loaded
    machine the mixer's commands may lag past the timeout just before the fault), the time
    of that line, if within ``within_s`` before: negative, the base braking already."""
    events = sorted(
        [(float(m["t"]), True) for m in STALE_LINE.finditer(sim_log)]
        + [(float(m["t"]), False) for m in FOLLOWS_LINE.finditer(sim_log)]
    )
    before = [(t, stale) for t, stale in events if t < t0]
    if before and before[-1][1] and before[-1][0] >= t0 - within_s:
        return round(before[-1][0] - t0, 3)
    for t, stale in events:
        if stale and t0 <= t <= t0 + within_s:
            return round(t - t0, 3)
    return None


def stale_since(sim_log: str, since_epoch_s: float) -> float | None:
    """The sim time at which the base began to brake for a fault that began at the wall time
    ``since_epoch_s`` (time.time()), by the sim's own log lines and their wall stamps: its
    first stale line at or after that instant, or, where its command was already stale then
    (the last line before says so), that line's. Wall stamps, not a watcher's view of the sim
    time, which lags on a loaded machine. None if no stale line came after."""
    events = sorted(
        [(log_time(m["stamp"]), float(m["t"]), True) for m in STAMPED_STALE_LINE.finditer(sim_log)]
        + [
            (log_time(m["stamp"]), float(m["t"]), False)
            for m in STAMPED_FOLLOWS_LINE.finditer(sim_log)
        ]
    )
    before = [(t, stale) for stamp, t, stale in events if stamp < since_epoch_s]
    if before and before[-1][1]:
        return before[-1][0]
    return next((t for stamp, t, stale in events if stale and stamp >= since_epoch_s), None)


def still_after(sim_log: str, t0: float) -> float | None:
    """Sim seconds from ``t0`` to the sim's first "base still" line at or after it (its
    CommandWatch: the truth's velocity under the still thresholds with the command stale),
    which no lost truth row can hide from a watcher on another host; None if none came."""
    times = [float(m["t"]) for m in STILL_LINE.finditer(sim_log)]
    return next((round(t - t0, 3) for t in times if t >= t0), None)


def _pid(run_dir: supervise.RunDir, name: str) -> int:
    state = supervise.status(run_dir).programs.get(name)
    if state is None or not state.pid:
        raise RuntimeError(f"{name} has no process to fault")
    return state.pid


def inject(fault: Fault, pid: int) -> threading.Timer | None:
    """Do it: SIGKILL, or SIGSTOP with a timer that sends SIGCONT."""
    if fault.kind == "kill":
        os.kill(pid, signal.SIGKILL)
        return None
    os.kill(pid, signal.SIGSTOP)
    timer = threading.Timer(fault.duration_s, lambda: os.kill(pid, signal.SIGCONT))
    timer.start()
    return timer


def holds_token(session: zenoh.Session, namespace: str, name: str) -> bool:
    """Whether ``name``'s liveliness token is held now, by a query: a subscriber's view can
    take a dead process's late DELETE for the restarted one's (the same key)."""
    replies = session.liveliness().get(liveliness_key(namespace, name), timeout=TOKEN_QUERY_S)
    return any(reply.ok is not None for reply in replies)


class TokenPuts:
    """When each service's liveliness token was put (wall, monotonic): after a fault, the
    first put is the restarted or continued process's, whatever DELETE comes late."""

    def __init__(self, session: zenoh.Session, namespace: str) -> None:
        self._prefix = liveliness_key(namespace, "")
        self._puts: dict[str, list[float]] = {}
        self._lock = threading.Lock()
        self._sub = session.liveliness().declare_subscriber(
            liveliness_key(namespace, "*"), self._on_token
        )

    def _on_token(self, sample: zenoh.Sample) -> None:
        if sample.kind == zenoh.SampleKind.PUT:
            with self._lock:
                self._puts.setdefault(str(sample.key_expr)[len(self._prefix) :], []).append(
                    time.monotonic()
                )

    def first_after(self, name: str, since: float) -> float | None:
        with self._lock:
            return next((t for t in self._puts.get(name, ()) if t >= since), None)

    def close(self) -> None:
        self._sub.undeclare()


def wait_back(
    fault: Fault,
    run_dir: supervise.RunDir,
    session: zenoh.Session,
    puts: TokenPuts,
    namespace: str,
    since: float,
    since_epoch: float,
) -> float | None:
    """Wall seconds from ``since`` (monotonic; ``since_epoch`` the same instant by
    time.time()) until the service serves again: after a kill, the new process's "ready" line
    in its log (it declares its token next); after a hang, once continued, and after a break,
    every service once the router is continued, the first put of its token after that, or,
    if the token never went (within the lease), the query that finds it held. None after
    :data:`BACK_TIMEOUT_S`."""
    deadline = since + BACK_TIMEOUT_S
    if fault.kind == "kill":
        log = run_dir.program_log(fault.target)
        while time.monotonic() < deadline:
            ready = first_ready(log.read_text(), fault.target, since_epoch)
            if ready is not None:
                return ready
            time.sleep(POLL_S)
        return None
    resumed = since + fault.duration_s
    time.sleep(max(0.0, resumed - time.monotonic()))
    names = SERVICE_MODULES if fault.target == NETWORK else (fault.target,)
    back: dict[str, float] = {}
    while time.monotonic() < deadline:
        for name in set(names) - set(back):
            put = puts.first_after(name, resumed)
            if put is None and holds_token(session, namespace, name):
                put = time.monotonic()
            if put is not None:
                back[name] = put
        if len(back) == len(names):
            return round(max(back.values()) - since, 3)
        time.sleep(POLL_S)
    return None


def run_fault(scenario: str, fault: Fault, out: Path) -> FaultResult:
    """One realtime run of ``scenario`` under ``up`` with ``fault`` in it."""
    scenario_file = resolve(scenario).resolve()
    timeout_s = load_scenario(scenario_file).timeout_s
    namespace = f"fault_{uuid.uuid4().hex[:8]}"
    deployment = supervise.Deployment(
        scenario_file,
        namespace=namespace,
        port=free_port(),
        host=LOOPBACK,
        clock="realtime",
        clients=fault.target == NETWORK,  # the router then carries every message: stop it
    )
    run_dir = supervise.RunDir(out / str(fault).replace(":", "_").replace("@", "_at_"))
    supervise.up(deployment, run_dir)
    timer = None
    fault_t, back = None, None
    try:
        with zenoh.open(client_config(deployment.join)) as session:
            wake = threading.Event()
            recorder = Recorder(session, namespace, on_end=wake.set, end_s=timeout_s)
            puts = TokenPuts(session, namespace)
            target = supervise.ROUTER if fault.target == NETWORK else fault.target
            pid = _pid(run_dir, target)  # now: supervisorctl takes ~0.3 s to answer
            deadline = time.monotonic() + REACH_TIMEOUT_S
            while recorder.snapshot()["t"] < fault.at_s:
                if time.monotonic() > deadline:
                    raise RuntimeError(f"the sim did not reach t = {fault.at_s} s")
                wake.wait(POLL_S)
                wake.clear()
            since, since_epoch = time.monotonic(), time.time()
            timer = inject(fault, pid)
            fault_t = recorder.snapshot()["t"]
            back = wait_back(fault, run_dir, session, puts, namespace, since, since_epoch)
            puts.close()
            outcome = None
            while outcome is None:
                wake.wait(0.5)
                wake.clear()
                outcome = outcome_of(recorder.snapshot(), timeout_s)
            recorder.close()
        restarted = (
            first_spawn(run_dir.log.read_text(), fault.target, since_epoch)
            if fault.kind == "kill"
            else None
        )
        record = recorder.record
        write_trace(run_dir.root / "trace.csv", record)
        fault_t = fault_time(record, fault, fault_t)
        sim_dies = fault.target == "sim"  # the robot itself: its record after is another's
        return FaultResult(
            str(fault),
            fault_t,
            None if sim_dies else first_zero_command(record.commands, fault_t),
            None
            if sim_dies
            else first_stale(
                run_dir.program_log("sim").read_text(),
                fault_t,
                fault.duration_s + STALE_WINDOW_S,
            ),
            None if sim_dies else first_still(record.truth, fault_t),
            restarted,
            back,
            outcome,
            contact_episodes(record.truth),
            record.arrived_t,
            run_dir=str(run_dir.root),
        )
    except (RuntimeError, supervise.DeployError) as exc:
        return FaultResult(
            str(fault),
            fault_t,
            None,
            None,
            None,
            None,
            back,
            "error",
            0,
            None,
            error=str(exc),
            run_dir=str(run_dir.root),
        )
    finally:
        if timer is not None:
            timer.join()
        supervise.down(run_dir)


def table(results: Sequence[FaultResult]) -> str:
    def show(value: Any) -> str:
        return "-" if value is None else f"{value:g}" if isinstance(value, float) else str(value)

    header = (
        "fault                   t (s)  zero cmd  stale  still  spawned   back   outcome   "
        "collisions  t_goal"
    )
    rows = [header]
    for r in results:
        rows.append(
            f"{r.fault:<22} {show(r.fault_t_s):>6} {show(r.zero_command_after_s):>9} "
            f"{show(r.stale_after_s):>6} {show(r.still_after_s):>6} "
            f"{show(r.restarted_after_s):>8} {show(r.back_after_s):>6}"
            f"   {r.outcome:<9} "
            f"{r.collisions:>10}  {show(r.t_goal_s):>6}" + (f"  ({r.error})" if r.error else "")
        )
    return "\n".join(rows)


def _interrupt(_signum: int, _frame: Any) -> None:
    raise KeyboardInterrupt


def main(argv: Sequence[str], command: str = "faults") -> int:
    p = argparse.ArgumentParser(
        prog=f"reactive-nav {command}",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--scenario", default=SCENARIO, metavar="NAME|FILE")
    p.add_argument("--fault", action="append", default=[], metavar="KIND:TARGET@T[+D]")
    p.add_argument("--out", type=Path, default=Path("out") / "faults")
    args = p.parse_args(argv)
    try:
        faults = [Fault.parse(f) for f in args.fault] or table_faults()
    except ValueError as exc:
        print(f"reactive-nav {command}: {exc}", file=sys.stderr)
        return 2
    args.out.mkdir(parents=True, exist_ok=True)
    # as Ctrl-C: the run's `finally` brings its deployment down (it outlived a killed `faults`)
    signal.signal(signal.SIGTERM, _interrupt)
    results = []
    try:
        for fault in faults:
            results.append(run_fault(args.scenario, fault, args.out))
            print(table(results[-1:]).splitlines()[-1], flush=True)
    except KeyboardInterrupt:
        print(f"reactive-nav {command}: interrupted; the deployment is down", file=sys.stderr)
        return 130
    (args.out / "faults.json").write_text(json.dumps([asdict(r) for r in results], indent=2))
    print(table(results))
    ok = all(r.outcome == "arrived" and r.collisions == 0 for r in results)
    return 0 if ok else 1
