"""``reactive-nav faults``: a fault injected into the supervised deployment (``up``, realtime) at
a sim time, and what the robot did (docs/reliability.md).

``--fault KIND:SERVICE@T[+D]``: at sim time T (s), ``kill`` SIGKILLs the service's process (the
supervisor starts it again), ``hang`` SIGSTOPs it and SIGCONTs it D s later (default
:data:`HANG_S`). Each fault is its own run of the scenario, from ``up`` to ``down``; without
``--fault``, the table: every service killed, then every service hung.

For each: when the fault happened (sim time), when the mixer first commanded zero after it and
when the base stood still (from the truth: |v| < :data:`STILL_MPS`, |ω| < :data:`STILL_RADPS`),
when the service was back (its liveliness token held again, by a new process after a kill),
and the outcome (arrived, collision, timeout, target lost). A killed or hung sim is the robot
itself: its base stops with it, and a killed one starts a new episode, which the controllers
must drive. Written to ``OUT/faults.json`` and printed as a table.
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
from pathlib import Path
from typing import Any

import zenoh

from common.topics import liveliness_key
from deploy import supervise
from deploy.launch import LOOPBACK, client_config, free_port
from deploy.record import Recorder, contact_episodes
from deploy.run import outcome_of
from deploy.services import SERVICE_MODULES
from sim_bridge.scenario import load_scenario, resolve

KINDS = ("kill", "hang")
HANG_S = 3.0  # a hang longer than the services' lease (2 s): their tokens go, then come back
STILL_MPS, STILL_RADPS = 0.02, 0.05  # the base stands still below these
REACH_TIMEOUT_S = 120.0  # wall: the sim reaching the fault's time (startup, a slow machine)
BACK_TIMEOUT_S = 60.0  # wall: the service back after the fault
POLL_S = 0.05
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
            raise ValueError(f"--fault {text!r}: expected KIND:SERVICE@T[+D], e.g. kill:mixer@20")
        kind, target = match["kind"], match["target"]
        if kind not in KINDS:
            raise ValueError(f"--fault {text!r}: kind {kind!r}: expected one of {KINDS}")
        if target not in SERVICE_MODULES:
            raise ValueError(f"--fault {text!r}: {target!r} is not one of {SERVICE_MODULES}")
        if kind == "kill" and match["dur"] is not None:
            raise ValueError(f"--fault {text!r}: a kill has no duration")
        duration = float(match["dur"]) if match["dur"] is not None else HANG_S
        return cls(kind, target, float(match["at"]), duration if kind == "hang" else 0.0)

    def __str__(self) -> str:
        tail = f"+{self.duration_s:g}" if self.kind == "hang" else ""
        return f"{self.kind}:{self.target}@{self.at_s:g}{tail}"


def table_faults(at_s: float = DEFAULT_AT_S) -> list[Fault]:
    return [
        Fault(kind, name, at_s, HANG_S if kind == "hang" else 0.0)
        for kind in KINDS
        for name in SERVICE_MODULES
    ]


@dataclass
class FaultResult:
    fault: str
    fault_t_s: float | None  # sim time it was injected at
    zero_command_after_s: float | None  # the mixer's first zero cmd_vel after it (sim s)
    still_after_s: float | None  # the base stood still (sim s after the fault)
    back_after_s: float | None  # the service held its token again (wall s after the fault)
    outcome: str
    collisions: int
    t_goal_s: float | None
    error: str | None = None


def first_zero_command(commands: Sequence[tuple], t0: float) -> float | None:
    """Sim seconds from ``t0`` to the first (t, v, ω) command at or after it that is zero."""
    return next((round(t - t0, 3) for t, v, w in commands if t >= t0 and v == w == 0), None)


def first_still(truth: Sequence[tuple], t0: float) -> float | None:
    """Sim seconds from ``t0`` to the first truth row at or after it with the base still
    (its velocity, the row's 6th and 7th values, below the still thresholds)."""
    for t, *_, v, omega, _clearance, _contacts in truth:
        if t >= t0 and abs(v) < STILL_MPS and abs(omega) < STILL_RADPS:
            return round(t - t0, 3)
    return None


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


def wait_back(
    fault: Fault,
    run_dir: supervise.RunDir,
    session: zenoh.Session,
    namespace: str,
    old_pid: int,
    since: float,
) -> float | None:
    """Wall seconds from ``since`` until the service holds its token again (after a kill, in a
    new process; after a hang, once continued); None after :data:`BACK_TIMEOUT_S`."""
    deadline = since + BACK_TIMEOUT_S
    if fault.kind == "hang":
        time.sleep(max(0.0, since + fault.duration_s - time.monotonic()))
    restarted = fault.kind == "hang"
    while time.monotonic() < deadline:
        if not restarted:
            state = supervise.status(run_dir).programs.get(fault.target)
            restarted = state is not None and state.pid not in (None, old_pid)
        if restarted and holds_token(session, namespace, fault.target):
            return round(time.monotonic() - since, 3)
        time.sleep(POLL_S)
    return None


def run_fault(scenario: str, fault: Fault, out: Path) -> FaultResult:
    """One realtime run of ``scenario`` under ``up`` with ``fault`` in it."""
    scenario_file = resolve(scenario).resolve()
    timeout_s = load_scenario(scenario_file).timeout_s
    namespace = f"fault_{uuid.uuid4().hex[:8]}"
    deployment = supervise.Deployment(
        scenario_file, namespace=namespace, port=free_port(), host=LOOPBACK, clock="realtime"
    )
    run_dir = supervise.RunDir(out / str(fault).replace(":", "_").replace("@", "_at_"))
    supervise.up(deployment, run_dir)
    timer = None
    fault_t, back = None, None
    try:
        with zenoh.open(client_config(deployment.join)) as session:
            wake = threading.Event()
            recorder = Recorder(session, namespace, on_change=wake.set)
            pid = _pid(run_dir, fault.target)  # now: supervisorctl takes ~0.3 s to answer
            deadline = time.monotonic() + REACH_TIMEOUT_S
            while recorder.snapshot()["t"] < fault.at_s:
                if time.monotonic() > deadline:
                    raise RuntimeError(f"the sim did not reach t = {fault.at_s} s")
                wake.wait(POLL_S)
                wake.clear()
            since = time.monotonic()
            timer = inject(fault, pid)
            fault_t = recorder.snapshot()["t"]
            back = wait_back(fault, run_dir, session, namespace, pid, since)
            outcome = None
            while outcome is None:
                wake.wait(0.5)
                wake.clear()
                outcome = outcome_of(recorder.snapshot(), timeout_s)
            recorder.close()
        record = recorder.record
        sim_dies = fault.target == "sim"  # the robot itself: its record after is another's
        return FaultResult(
            str(fault),
            fault_t,
            None if sim_dies else first_zero_command(record.commands, fault_t),
            None if sim_dies else first_still(record.truth, fault_t),
            back,
            outcome,
            contact_episodes(record.truth),
            record.arrived_t,
        )
    except (RuntimeError, supervise.DeployError) as exc:
        return FaultResult(str(fault), fault_t, None, None, back, "error", 0, None, str(exc))
    finally:
        if timer is not None:
            timer.join()
        supervise.down(run_dir)


def table(results: Sequence[FaultResult]) -> str:
    def show(value: Any) -> str:
        return "-" if value is None else f"{value:g}" if isinstance(value, float) else str(value)

    header = "fault                   t (s)  zero cmd  still   back   outcome   collisions  t_goal"
    rows = [header]
    for r in results:
        rows.append(
            f"{r.fault:<22} {show(r.fault_t_s):>6} {show(r.zero_command_after_s):>9} "
            f"{show(r.still_after_s):>6} {show(r.back_after_s):>6}   {r.outcome:<9} "
            f"{r.collisions:>10}  {show(r.t_goal_s):>6}" + (f"  ({r.error})" if r.error else "")
        )
    return "\n".join(rows)


def main(argv: Sequence[str], command: str = "faults") -> int:
    p = argparse.ArgumentParser(
        prog=f"reactive-nav {command}",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--scenario", default=SCENARIO, metavar="NAME|FILE")
    p.add_argument("--fault", action="append", default=[], metavar="KIND:SERVICE@T[+D]")
    p.add_argument("--out", type=Path, default=Path("out") / "faults")
    args = p.parse_args(argv)
    try:
        faults = [Fault.parse(f) for f in args.fault] or table_faults()
    except ValueError as exc:
        print(f"reactive-nav {command}: {exc}", file=sys.stderr)
        return 2
    args.out.mkdir(parents=True, exist_ok=True)
    results = []
    for fault in faults:
        results.append(run_fault(args.scenario, fault, args.out))
        print(table(results[-1:]).splitlines()[-1], flush=True)
    (args.out / "faults.json").write_text(json.dumps([asdict(r) for r in results], indent=2))
    print(table(results))
    ok = all(r.outcome == "arrived" and r.collisions == 0 for r in results)
    return 0 if ok else 1
