"""The pipeline split across hosts (issue 16, item 1): network namespaces as the robot (the router
and the sim), perception (detector, laser processing), control (spiral, IBVS, mixer) and a
laptop (``watch``, ``list``), joined by veths to one bridge. Each host runs ``up`` for its
share; every service but the sim, beside the router, is a client of the router's address;
multicast scouting is off. In lockstep the split run's trace is the one-host run's, row for
row; in realtime it arrives, and cutting the control host's link for 2 s stops the base."""

from __future__ import annotations

import csv
import json
import subprocess
import sys
import time
import uuid
from collections.abc import Iterator, Mapping, Sequence
from contextlib import ExitStack, contextmanager
from pathlib import Path

import pytest

from common.robot import load_robot
from deploy import netns, supervise
from deploy.faults import stale_since, still_after
from deploy.run import RECORDER
from deploy.services import SERVICE_MODULES
from deploy.watch import WATCHING

WHY_NOT = netns.unavailable()
pytestmark = [
    pytest.mark.xdist_group("pipeline"),  # real processes: one pipeline at a time
    pytest.mark.skipif(WHY_NOT is not None, reason=f"no network namespaces here: {WHY_NOT}"),
]
CLI = (sys.executable, "-m", "deploy.cli")
SCENARIO = "empty"
PORT = 7447  # each harness is its own network: the default port everywhere
SPLIT = {
    "robot": ("sim",),
    "perception": ("detector", "laser_processing"),
    "control": ("spiral", "ibvs", "mixer"),
}
ONE_HOST = {"robot": tuple(SERVICE_MODULES)}
WATCH_TIMEOUT_S = 300.0  # wall: a run of `empty` to its outcome on a loaded machine
CUT_AT_S, CUT_S = 4.0, 2.0  # sim s, wall s: the control host's link cut


@contextmanager
def deployed(
    hosts: netns.Hosts, layout: Mapping[str, Sequence[str]], clock: str, root: Path
) -> Iterator[tuple[subprocess.Popen[str], Path, str]]:
    """The router and the sim on ``robot``, the watcher on ``laptop`` (the sim's clock waits
    for it, so it has the run from its first tick), then each other host's share.
    Yields the watcher, its out directory and the namespace; everything down afterwards."""
    namespace = f"hosts_{uuid.uuid4().hex[:8]}"
    router = f"tcp/{hosts['robot'].address}:{PORT}"
    common = ["--scenario", SCENARIO, "--clock", clock, "--namespace", namespace]
    out = root / "watch"
    tail = ["--scenario", SCENARIO, "--out", str(out)]
    with ExitStack() as stack:
        for name, services in layout.items():
            run_dir = root / name
            # the sim's clock waits for the watcher too: both records from the first tick
            where = ["--port", str(PORT), "--await", RECORDER] if name == "robot" else []
            where = where or ["--connect", router]
            up = [*CLI, "up", *common, *where, "--services", *services, "--run-dir", str(run_dir)]
            stack.callback(supervise.down, supervise.RunDir(run_dir))
            started = subprocess.run(hosts[name].argv(up), capture_output=True, text=True)
            assert started.returncode == 0, f"{name}: {started.stdout}{started.stderr}"
            if name == "robot":
                watch = subprocess.Popen(
                    hosts["laptop"].argv(
                        [*CLI, "watch", "--connect", router, "--namespace", namespace, *tail]
                    ),
                    stdout=subprocess.PIPE,
                    stderr=subprocess.STDOUT,
                    text=True,
                )
                stack.callback(watch.kill)
                first = watch.stdout.readline() if watch.stdout else ""
                assert first.startswith(WATCHING), first
        yield watch, out, namespace


def truth_rows(out: Path) -> list[list[str]]:
    with (out / "trace.csv").open() as f:
        return list(csv.reader(f))[1:]


def arrival(out: Path) -> float:
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["outcome"] == "arrived", metrics
    return metrics["time_to_goal_s"]


def lockstep_trace(root: Path, layout: Mapping[str, Sequence[str]]) -> tuple[list, float]:
    with netns.Hosts(["robot", "perception", "control", "laptop"]) as hosts:
        with deployed(hosts, layout, "lockstep", root) as (watch, out, _):
            watch.communicate(timeout=WATCH_TIMEOUT_S)
        return truth_rows(out), arrival(out)


def test_the_split_lockstep_run_is_the_one_host_run(tmp_path_factory: pytest.TempPathFactory):
    one, one_goal = lockstep_trace(tmp_path_factory.mktemp("h1"), ONE_HOST)
    split, split_goal = lockstep_trace(tmp_path_factory.mktemp("h4"), SPLIT)
    assert split_goal == one_goal
    assert float(one[0][0]) == float(split[0][0]) == 0.0  # both from the first tick

    def upto(rows: list) -> list:  # rows past the arrival depend on when each was stopped
        return [row for row in rows if float(row[0]) <= one_goal]

    assert len(upto(split)) > 1000 and upto(split) == upto(one)


def test_the_split_realtime_run_arrives_and_a_cut_control_link_stops_the_base(
    tmp_path_factory: pytest.TempPathFactory,
) -> None:
    root = tmp_path_factory.mktemp("hr")
    robot = load_robot()
    router = f"tcp/{netns.SUBNET}.1:{PORT}"  # robot, the first host
    with netns.Hosts(["robot", "perception", "control", "laptop"]) as hosts:
        with deployed(hosts, SPLIT, "realtime", root) as (watch, out, namespace):
            listed = subprocess.run(
                hosts["laptop"].argv([*CLI, "list", "--connect", router, "--namespace", namespace]),
                capture_output=True,
                text=True,
                timeout=60,
            )
            assert all(name in listed.stdout for name in SERVICE_MODULES), listed
            assert watch.stdout is not None
            for line in watch.stdout:  # the progress lines: t=  4.00s ...
                if line.startswith("t=") and float(line[2:].split("s")[0]) >= CUT_AT_S:
                    break
            else:
                raise AssertionError("the watcher's progress never reached the cut's time")
            cut_wall = time.time()
            hosts.cut("control")
            time.sleep(CUT_S)  # the fault's own duration
            hosts.mend("control")
            rest, _ = watch.communicate(timeout=WATCH_TIMEOUT_S)
        sim_log = (root / "robot" / "logs" / "sim.log").read_text()
    assert arrival(out) > 0, rest
    # when the sim braked, by its own log's wall stamps (the watcher's view of the sim
    # time lags on a loaded machine, so its progress line cannot date the cut)
    stale_t = stale_since(sim_log, cut_wall)
    assert stale_t is not None, sim_log[-2000:]
    # braking from the stale command at the base's deceleration: still within that, by the
    # sim's own log of its truth (the laptop's watcher may lose truth rows while the router
    # drops the cut session: 6 s of them once, under load)
    braking_s = robot.max_linear_mps / robot.max_linear_accel_mps2
    still = still_after(sim_log, stale_t)
    assert still is not None and still <= braking_s + 0.5, (stale_t, still, sim_log[-2000:])
    metrics_latency = (out / "metrics.json").read_text()
    assert '"image_to_cmd": {' in metrics_latency  # the latency per stage, at the laptop
