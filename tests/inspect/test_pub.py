"""``reactive-nav pub`` and ``topics``, wildcards in ``echo``, and the services' process titles,
on real processes: the sim alone in realtime (no mixer), driven by ``pub`` on its cmd_vel."""

from __future__ import annotations

import subprocess
import sys
import threading
from pathlib import Path

import pytest
import zenoh

from common.liveliness import Liveliness
from common.topics import TOPICS
from deploy.launch import Processes, endpoint, free_port, router_config, service_command
from sim_bridge.scenario import resolve

pytestmark = pytest.mark.integration

REPO = Path(__file__).resolve().parents[2]
START_TIMEOUT_S = 60.0
MOVE_TIMEOUT_S = 30.0
DRIVE_M = 0.2  # the base must have moved this far forward on pub's commands


def reactive_nav(*args: str, timeout_s: float = 60.0) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "deploy.cli", *args],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=timeout_s,
    )


def test_topics_lists_every_key_with_its_type_and_rate() -> None:
    out = reactive_nav("topics", "--namespace", "robot7")
    assert out.returncode == 0, out.stderr
    for topic in TOPICS.values():
        line = next(row for row in out.stdout.splitlines() if row.startswith(topic.name + " "))
        assert topic.key("robot7") in line and topic.type.__name__ in line and topic.rate in line


def test_pub_refuses_a_value_that_is_not_the_keys_message() -> None:
    out = reactive_nav("pub", "cmd_vel", '{"linear": {"x": "fast"}}')
    assert out.returncode == 2
    assert "Twist.linear.x: expected a number" in out.stderr


def test_pub_drives_the_simulated_robot(tmp_path) -> None:
    """The sim alone, realtime: pub's cmd_vel at 20 Hz moves the base forward (its truth),
    and an echo of ``sim/*`` decodes the truth by its key."""
    connect = endpoint(free_port())
    namespace = "test_pub"
    processes = Processes(tmp_path)
    moved = threading.Event()
    start_x: list[float] = []

    def on_truth(sample: zenoh.Sample) -> None:
        x = TOPICS["truth"].decode(sample.payload.to_bytes()).pose[0]
        start_x[:] = start_x or [x]
        if x - start_x[0] > DRIVE_M:
            moved.set()

    with zenoh.open(router_config(connect)) as session:
        liveliness = Liveliness(session, namespace)
        truth = session.declare_subscriber(TOPICS["truth"].key(namespace), on_truth)
        try:
            flags = ["--scenario", str(resolve("empty"))]
            processes.start(
                "sim", service_command("sim", connect, namespace, "realtime", "default", (), flags)
            )
            assert not liveliness.wait_for(("sim",), START_TIMEOUT_S), processes.log_tail("sim")
            cmdline = Path(f"/proc/{processes.procs['sim'].pid}/cmdline").read_bytes()
            assert cmdline.startswith(b"reactive-nav-sim "), cmdline  # as ps shows it
            assert f"--namespace {namespace}".encode() in cmdline
            echo = reactive_nav(
                "echo", "sim/*", "--count", "1", "--connect", connect, "--namespace", namespace
            )
            assert echo.returncode == 0, echo.stderr
            assert f"# {namespace}/sim/truth" in echo.stdout and "pose:" in echo.stdout
            forward = '{"linear": {"x": 0.5}}'
            command = [sys.executable, "-m", "deploy.cli", "pub", "cmd_vel", forward]
            command += ["--rate", "20", "--connect", connect, "--namespace", namespace]
            pub = subprocess.Popen(
                command,
                cwd=REPO,
                stdout=subprocess.DEVNULL,
            )
            try:
                assert moved.wait(MOVE_TIMEOUT_S), "the base did not move on pub's cmd_vel"
            finally:
                pub.terminate()
                pub.wait(timeout=10)
        finally:
            truth.undeclare()
            processes.stop()
            liveliness.close()
