"""``list``, ``echo`` and ``hz`` run as commands against a real realtime pipeline: a router
hosted in the test process and every service as its own process, started once for the module
(six processes on a small machine), each on its own free port and namespace."""

from __future__ import annotations

import json
import re
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
import zenoh

from common.messages import Header, LaserScan, Time
from common.topics import TOPICS
from deploy.launch import client_config
from deploy.services import SERVICE_MODULES
from tests.conftest import running_pipeline

# Realtime: with the other heavy tests in one xdist group, so that no lockstep suite shares
# the 2 cores while the laser's rate is measured against the wall clock.
pytestmark = [pytest.mark.integration, pytest.mark.xdist_group("pipeline")]

REPO = Path(__file__).resolve().parents[2]
SCENARIO = REPO / "sim_bridge" / "scenarios" / "armchair.toml"
START_TIMEOUT_S = 60.0  # every service alive (imports, MuJoCo, EGL) on a loaded 2-core machine
COMMAND_TIMEOUT_S = 30.0
MATCH_TIMEOUT_S = 10.0
LASER_HZ = 15.0
LASER_HZ_TOLERANCE = 1.0  # jitter of one period over hz's 4 s window
HZ_AGREEMENT = 0.15  # the two windows differ by hz's start-up and exit
BEAMS = 666

# What each service publishes and (at least) subscribes, by topic name
# (docs/design.md#processes-and-keys).
PUBLISHES = {
    "sim": {"scan", "image", "depth", "joint_states", "clock", "truth"},  # depth: default profile
    "detector": {"vf", "tag"},
    "laser_processing": {"spiral_center", "nb_obst", "viz_obstacle", "scan_fused", "viz_depth"}
    | {"viz_leg_tops"}
    | {"viz_oc", "viz_ob", "viz_op", "viz_os"},
    "spiral": {"spiral_cmd"},
    "ibvs": {"ibvs_cmd"},
    "mixer": {"cmd_vel", "head_command", "mix_mode", "mix_status"},
}
SUBSCRIBES = {
    "sim": {"cmd_vel", "head_command"},
    "detector": {"image"},
    "laser_processing": {"scan"},
    "spiral": {"spiral_center", "vf", "joint_states", "mix_mode"},
    "ibvs": {"vf", "joint_states"},
    "mixer": {"ibvs_cmd", "spiral_cmd", "joint_states", "spiral_center", "nb_obst", "scan_fused"},
}


@dataclass(frozen=True)
class Pipeline:
    connect: str
    namespace: str

    def keys(self, topics: set[str]) -> set[str]:
        return {TOPICS[t].key(self.namespace) for t in topics}


def inspect_command(connect: str, namespace: str, *args: str) -> list[str]:
    return [
        sys.executable,
        "-m",
        "deploy.cli",
        *args,
        "--connect",
        connect,
        "--namespace",
        namespace,
    ]


def run_inspect(connect: str, namespace: str, *args: str) -> subprocess.CompletedProcess[str]:
    """Run ``reactive-nav ARGS`` to its end (killed after COMMAND_TIMEOUT_S)."""
    return subprocess.run(
        inspect_command(connect, namespace, *args),
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=COMMAND_TIMEOUT_S,
    )


@pytest.fixture(scope="module")
def pipeline(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Pipeline]:
    with running_pipeline(SCENARIO, "realtime", tmp_path_factory.mktemp("inspect")) as running:
        yield Pipeline(running.connect, running.namespace)


def test_list_shows_every_service_with_its_keys(pipeline: Pipeline) -> None:
    listed = run_inspect(pipeline.connect, pipeline.namespace, "list", "--json")
    assert listed.returncode == 0, listed.stderr
    document = json.loads(listed.stdout)
    services = {s["name"]: s for s in document["services"]}
    assert set(services) == set(SERVICE_MODULES)
    for name, service in services.items():
        info = service["info"]
        assert service["alive"] and info is not None, name
        assert isinstance(info["pid"], int) and info["host"]
        assert (info["clock"], info["profile"]) == ("realtime", "default")
        assert set(info["publishes"]) == pipeline.keys(PUBLISHES[name])
        assert set(info["subscribes"]) >= pipeline.keys(SUBSCRIBES[name])
        assert sum(info["dropped"].values()) == 0

    table = run_inspect(pipeline.connect, pipeline.namespace, "list")
    assert table.returncode == 0, table.stderr
    assert f"namespace {pipeline.namespace}: 6 live services" in table.stdout
    for name in SERVICE_MODULES:
        (row,) = [line for line in table.stdout.splitlines() if line.startswith(f"{name} ")]
        assert "realtime" in row and "default" in row
    for key in pipeline.keys(set().union(*PUBLISHES.values())):
        assert key in table.stdout


def test_echo_decodes_a_laser_scan(pipeline: Pipeline) -> None:
    echo = run_inspect(pipeline.connect, pipeline.namespace, "echo", "scan_raw", "--count", "1")
    assert echo.returncode == 0, echo.stderr
    lines = echo.stdout.splitlines()
    assert lines[:3] == ["header:", "  stamp:", lines[2]] and lines[2].startswith("    sec: ")
    assert lines[3].startswith("    nanosec: ")
    assert "  frame_id: base_laser_link" in lines
    (ranges,) = [line for line in lines if line.startswith("ranges: [")]
    assert f"# {BEAMS} values, min " in ranges  # the armchair is in view: finite ranges
    assert lines[-1] == "---" and lines.count("---") == 1


def test_echo_shows_an_image_by_its_size(pipeline: Pipeline) -> None:
    echo = run_inspect(pipeline.connect, pipeline.namespace, "echo", "image", "--count", "1")
    assert echo.returncode == 0, echo.stderr
    lines = echo.stdout.splitlines()
    for field in ("height: 480", "width: 640", "encoding: rgb8", "data: <921600 bytes>"):
        assert field in lines


def test_hz_reports_the_rate_the_laser_arrives_at(pipeline: Pipeline) -> None:
    """``hz``'s rate is the one an independent subscriber measures on the same stream over the
    same seconds. The sim publishes the laser at 15 Hz of sim time; in realtime on a loaded
    machine it may fall behind the wall clock, so the truth is the measured arrival rate, never
    the nominal 15 Hz (which only bounds it from above)."""
    arrivals: list[float] = []
    key = TOPICS["scan"].key(pipeline.namespace)
    with zenoh.open(client_config(pipeline.connect)) as session:
        subscriber = session.declare_subscriber(key, lambda _: arrivals.append(time.monotonic()))
        hz = run_inspect(pipeline.connect, pipeline.namespace, "hz", "scan_raw", "--duration", "4")
        subscriber.undeclare()
    assert hz.returncode == 0, hz.stderr
    lines = hz.stdout.splitlines()
    assert sum(line.startswith("average rate: ") for line in lines) >= 2
    summary = re.search(r"^summary: (\d+) messages .* average rate ([\d.]+) Hz", hz.stdout, re.M)
    assert summary is not None, hz.stdout
    reported = float(summary[2])
    assert len(arrivals) > int(summary[1]) >= 2  # the subscriber outlives hz's window
    measured = (len(arrivals) - 1) / (arrivals[-1] - arrivals[0])
    assert reported == pytest.approx(measured, rel=HZ_AGREEMENT), lines[-1]
    assert reported <= LASER_HZ + LASER_HZ_TOLERANCE, lines[-1]


def laser_scan(beams: int) -> LaserScan:
    angle_max = 1.9198
    return LaserScan(
        header=Header(Time(1, 0), "base_laser_link"),
        angle_min=-angle_max,
        angle_max=angle_max,
        angle_increment=2 * angle_max / (BEAMS - 1),
        range_min=0.05,
        range_max=10.0,
        ranges=np.full(beams, 2.0, np.float32),
    )


def test_echo_reports_a_malformed_payload_and_keeps_going(
    router: str, namespace: str, client: zenoh.Session
) -> None:
    key = TOPICS["scan"].key(namespace)
    publisher = client.declare_publisher(key)
    matched = threading.Event()
    listener = publisher.declare_matching_listener(
        lambda status: matched.set() if status.matching else None
    )
    echo = subprocess.Popen(
        inspect_command(router, namespace, "echo", "scan", "--count", "1"),
        cwd=REPO,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        assert matched.wait(MATCH_TIMEOUT_S), "echo never subscribed"
        publisher.put(b"\x00\xc1garbage")
        publisher.put(laser_scan(3).encode())
        publisher.put(laser_scan(BEAMS).encode())
        stdout, stderr = echo.communicate(timeout=COMMAND_TIMEOUT_S)
    finally:
        echo.kill()
        echo.wait()
        listener.undeclare()
        publisher.undeclare()
    assert echo.returncode == 0, stderr
    lines = stdout.splitlines()
    errors = [line for line in lines if line.startswith(f"# error: malformed payload on {key}")]
    assert len(errors) == 2, stdout
    assert "not a msgpack payload" in errors[0]
    assert "LaserScan.ranges: expected 666 values, got 3" in errors[1]
    assert lines[:2] == errors and lines[2] == "header:"
    assert f"ranges: [2.0, 2.0, 2.0, 2.0, 2.0, ...]  # {BEAMS} values" in stdout


def test_hz_without_messages_exits_1(router: str, namespace: str) -> None:
    hz = run_inspect(router, namespace, "hz", "scan", "--duration", "1")
    assert hz.returncode == 1
    assert hz.stdout.splitlines()[-1] == f"summary: 0 messages on {namespace}/scan_raw in 1.0 s"
