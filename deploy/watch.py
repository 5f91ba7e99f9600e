"""``reactive-nav watch``: join a running deployment (``up``, here or on another host: a laptop
on the robot's network), record its run to the outcome and write ``metrics.json`` and
``trace.csv`` as ``run`` does (docs/record.md), the latency per stage measured where the
watcher is. It declares the ``recorder`` liveliness token once subscribed, so a launcher can
start the rest after it and miss nothing (it prints ``watching NAMESPACE at ENDPOINT`` then).
Exit status 0 iff the robot arrived.

The record starts when the watcher joins; a run under way is recorded from there. The clock
and the profile in metrics.json are the mixer's own (its info queryable)."""

from __future__ import annotations

import argparse
import json
import logging
import sys
import threading
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import zenoh

from common.node import configure_logging
from common.robot import load_robot
from common.topics import DEFAULT_NAMESPACE, check_namespace, info_key, liveliness_key
from deploy.launch import client_config
from deploy.record import Recorder, metrics, write_trace
from deploy.run import RECORDER, STALL_TIMEOUT_S, outcome_of, progress_line, query_counts
from sim_bridge.scenario import ScenarioError, load_scenario, resolve

log = logging.getLogger(__name__)

DEFAULT_CONNECT = "tcp/127.0.0.1:7447"
START_TIMEOUT_S = 180.0  # wall: the sim's clock started (the other hosts still starting)
INFO_TIMEOUT_S = 2.0
WAKE_S = 0.5
WATCHING = "watching"  # the first line, once subscribed: what comes after is recorded


def mixer_info(session: zenoh.Session, namespace: str) -> dict[str, Any]:
    """The mixer's info (clock, profile, parameters), or {} if it does not answer."""
    for reply in session.get(info_key(namespace, "mixer"), timeout=INFO_TIMEOUT_S):
        if reply.ok is not None:
            return json.loads(reply.ok.payload.to_bytes())
    return {}


def wait_outcome(
    recorder: Recorder, wake: threading.Event, timeout_s: float, progress: bool
) -> str:
    """The run's outcome; RuntimeError if the sim's clock never starts (a lockstep sim
    publishes its first truth, then waits for the controllers, which may be minutes away on
    other hosts) or stops advancing once started."""
    started = time.monotonic()
    first_t, last_t, last_advance = None, -1.0, started
    while True:
        wake.wait(WAKE_S)
        wake.clear()
        snapshot = recorder.snapshot()
        outcome = outcome_of(snapshot, timeout_s)
        if outcome is not None:
            return outcome
        now = time.monotonic()
        if first_t is None and snapshot["truth"] is not None:
            first_t = snapshot["t"]
        if snapshot["t"] > last_t:
            if progress and int(snapshot["t"]) != int(last_t):
                print(progress_line(snapshot), flush=True)
            last_t, last_advance = snapshot["t"], now
        running = first_t is not None and last_t > first_t
        if not running and now - started > START_TIMEOUT_S:
            raise RuntimeError(f"the sim's clock did not start in {START_TIMEOUT_S:.0f} s")
        if running and now - last_advance > STALL_TIMEOUT_S:
            raise RuntimeError(f"no progress of the sim for {STALL_TIMEOUT_S:.0f} s")


def watch_run(connect: str, namespace: str, scenario_name: str, out: Path, progress: bool) -> dict:
    """Record the namespace's run to its outcome; metrics.json and trace.csv into ``out``."""
    scenario = load_scenario(resolve(scenario_name))
    out.mkdir(parents=True, exist_ok=True)
    started = time.monotonic()
    outcome, error, info = "error", None, {}
    dropped: dict[str, int] = {}
    failed: dict[str, int] = {}
    with zenoh.open(client_config(connect)) as session:
        wake = threading.Event()
        recorder = Recorder(session, namespace, on_end=wake.set, end_s=scenario.timeout_s)
        token = session.liveliness().declare_token(liveliness_key(namespace, RECORDER))
        print(f"{WATCHING} {namespace} at {connect}", flush=True)
        try:
            outcome = wait_outcome(recorder, wake, scenario.timeout_s, progress)
            info = mixer_info(session, namespace)
            dropped, failed = query_counts(session, namespace)
        except RuntimeError as exc:
            error = str(exc)
            log.error("%s", exc)
        finally:
            token.undeclare()
            recorder.close()
    result = metrics(
        recorder.record,
        scenario=scenario.name,
        criterion=info.get("params", {}).get("criterion", "unknown"),
        clock=info.get("clock", "unknown"),
        profile=info.get("profile", "unknown"),
        outcome=outcome,
        goal_pose=scenario.target.goal_base_pose(load_robot()),
        dropped=dropped,
        wall_s=time.monotonic() - started,
        error=error,
        failed=failed,
    )
    (out / "metrics.json").write_text(json.dumps(result, indent=2) + "\n")
    write_trace(out / "trace.csv", recorder.record)
    return result


def main(argv: Sequence[str], command: str = "watch") -> int:
    p = argparse.ArgumentParser(prog=f"reactive-nav {command}", description=__doc__)
    p.add_argument("--connect", default=DEFAULT_CONNECT, metavar="ENDPOINT", help="the router")
    p.add_argument("--namespace", default=DEFAULT_NAMESPACE)
    p.add_argument(
        "--scenario", required=True, metavar="NAME|FILE", help="what runs: its timeout, its goal"
    )
    p.add_argument("--out", type=Path, default=Path("out") / "watch")
    p.add_argument("--quiet", action="store_true", help="no progress lines")
    p.add_argument("--log-level", default="WARNING")
    args = p.parse_args(list(argv))
    configure_logging(args.log_level, command)
    try:
        result = watch_run(
            args.connect, check_namespace(args.namespace), args.scenario, args.out, not args.quiet
        )
    except (ScenarioError, ValueError) as exc:
        print(f"reactive-nav {command}: {exc}", file=sys.stderr)
        return 2
    print(
        f"{result['scenario']}: {result['outcome']}"
        + (f" in {result['time_to_goal_s']} s" if result["time_to_goal_s"] else "")
        + (f" ({result['error']})" if result["error"] else "")
        + f"; metrics.json and trace.csv in {args.out}"
    )
    return 0 if result["outcome"] == "arrived" else 1
