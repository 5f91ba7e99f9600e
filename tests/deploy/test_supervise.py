"""`reactive-nav up | status | down`: the generated supervisord configuration, and the real thing
(supervisord, the router and every service) started, checked on Zenoh, restarted and stopped."""

from __future__ import annotations

import os
import signal
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
import zenoh

from common.liveliness import Liveliness
from deploy import supervise
from deploy.launch import client_config, endpoint
from deploy.services import CONTROLLERS, SERVICE_MODULES
from sim_bridge.scenario import resolve

PROGRAMS = ("router", *SERVICE_MODULES)
# Real processes: with the other heavy tests in one xdist group (never two pipelines at once).
pytestmark = pytest.mark.xdist_group("pipeline")
ALIVE_TIMEOUT_S = 30.0  # a service's liveliness token back (restart, imports, MuJoCo)
GONE_TIMEOUT_S = 5.0  # a SIGKILLed service's token gone (docs/design.md#transport: ms)
RESTART_TIMEOUT_S = 60.0  # supervisord restarts it and it stays up for startsecs
POLL_S = 0.25


def alive(pid: int) -> bool:
    """Whether ``pid`` runs, by signal 0 and /proc (a zombie nobody reaped yet does not)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except FileNotFoundError:
        return False
    return stat.rpartition(")")[2].split()[0] != "Z"


def deployment(**changes: object) -> supervise.Deployment:
    return supervise.Deployment(resolve("empty").resolve(), namespace="ns", port=7000, **changes)


def wait_state(
    run_dir: supervise.RunDir, name: str, done: Callable[[supervise.ProgramState], bool]
) -> supervise.ProgramState:
    """Wait (bounded) until ``name``'s state satisfies ``done``."""
    deadline = time.monotonic() + RESTART_TIMEOUT_S
    while True:
        state = supervise.status(run_dir).programs.get(name)
        if state is not None and done(state):
            return state
        assert time.monotonic() < deadline, f"{name}: {state} after {RESTART_TIMEOUT_S} s"
        time.sleep(POLL_S)


# --- the configuration, without starting anything ---------------------------------------------


def test_one_host_commands_join_the_router_as_peers() -> None:
    commands = supervise.program_commands(
        deployment(overrides=("spiral.d_star_m=0.9", "mixer.criterion=fixed"))
    )
    assert list(commands) == ["router", *SERVICE_MODULES]
    assert commands["router"][-2:] == ["--listen", "tcp/0.0.0.0:7000"]
    scenario = str(resolve("empty").resolve())
    for name in SERVICE_MODULES:
        command = commands[name]
        assert command[command.index("--mode") + 1] == "peer"
        assert command[command.index("--connect") + 1] == "tcp/127.0.0.1:7000"
        assert command[command.index("--config") + 1] == str(supervise.ONE_HOST_CONFIG)
        assert command[command.index("--clock") + 1] == "realtime"
    sim = commands["sim"]
    assert sim[sim.index("--scenario") + 1] == scenario
    assert sim[sim.index("--await") + 1 :] == list(CONTROLLERS)
    for name in CONTROLLERS:
        command = commands[name]
        if name != "laser_processing":  # the one controller that needs no goal
            assert command[command.index("--target") + 1] == scenario
    mixer = commands["mixer"]
    assert mixer[mixer.index("--set") :][:2] == ["--set", "criterion=fixed"]
    assert mixer[mixer.index("--spiral-set") :][:2] == ["--spiral-set", "d_star_m=0.9"]
    assert "d_star_m=0.9" in commands["spiral"]


def test_another_hosts_router_is_joined_as_clients_without_a_router_here() -> None:
    commands = supervise.program_commands(
        deployment(connect="tcp/10.0.0.5:7447", services=tuple(CONTROLLERS))
    )
    assert list(commands) == list(CONTROLLERS)
    for command in commands.values():
        assert command[command.index("--mode") + 1] == "client"
        assert command[command.index("--connect") + 1] == "tcp/10.0.0.5:7447"
        assert command[command.index("--config") + 1] == str(supervise.MULTI_HOST_CONFIG)


def test_supervisord_conf_has_a_restarting_program_each_and_a_unix_socket_only(
    tmp_path: Path,
) -> None:
    run_dir = supervise.RunDir(tmp_path)
    text = supervise.supervisord_conf(run_dir, supervise.program_commands(deployment()))
    assert "[inet_http_server]" not in text
    assert f"file={run_dir.socket}" in text
    assert f"pidfile={run_dir.pidfile}" in text
    for name in PROGRAMS:
        section = text.split(f"[program:{name}]\n", 1)[1].split("\n\n", 1)[0]
        settings = dict(line.split("=", 1) for line in section.splitlines())
        assert settings["autorestart"] == "true"
        assert settings["stopsignal"] == "TERM"  # not INT: see deploy.launch.STOP_SIGNAL
        assert settings["startsecs"] == str(supervise.START_SECS)
        assert settings["stopwaitsecs"] == str(supervise.STOP_WAIT_S)
        assert settings["stdout_logfile"] == str(run_dir.program_log(name))
        assert settings["command"].split()[0] == sys.executable


# --- the real thing ---------------------------------------------------------------------------


def test_up_runs_every_service_and_down_leaves_no_process(
    up: Callable[..., Any], capsys: pytest.CaptureFixture[str]
) -> None:
    deployed = up()
    capsys.readouterr()
    assert supervise.main(["--run-dir", str(deployed.run_dir.root)], "status") == 0
    lines = capsys.readouterr().out.splitlines()
    assert {line.split()[0]: line.split()[1] for line in lines} == dict.fromkeys(
        PROGRAMS, "RUNNING"
    )
    with zenoh.open(client_config(deployed.router)) as session:
        liveliness = Liveliness(session, deployed.namespace)
        try:
            assert liveliness.wait_for(SERVICE_MODULES, ALIVE_TIMEOUT_S) == set()
        finally:
            liveliness.close()
    pids = deployed.pids()
    assert set(pids) == {*PROGRAMS, "supervisord"}

    assert supervise.main(["--run-dir", str(deployed.run_dir.root)], "down") == 0
    assert [name for name, pid in pids.items() if alive(pid)] == []
    assert not deployed.run_dir.socket.exists()
    assert supervise.main(["--run-dir", str(deployed.run_dir.root)], "status") == 3


def test_a_killed_service_is_restarted(up: Callable[..., Any]) -> None:
    deployed = up()
    with zenoh.open(client_config(deployed.router)) as session:
        liveliness = Liveliness(session, deployed.namespace)
        try:
            assert liveliness.wait_for(["mixer"], ALIVE_TIMEOUT_S) == set()
            old_pid = deployed.pids()["mixer"]
            os.kill(old_pid, signal.SIGKILL)
            assert liveliness.wait_gone(["mixer"], GONE_TIMEOUT_S) == set()
            assert liveliness.wait_for(["mixer"], ALIVE_TIMEOUT_S) == set()
        finally:
            liveliness.close()
    state = wait_state(
        deployed.run_dir, "mixer", lambda s: s.state == "RUNNING" and s.pid != old_pid
    )
    assert state.pid is not None and alive(state.pid)
    assert not alive(old_pid)


def test_sim_and_controllers_under_two_supervisords(up: Callable[..., Any]) -> None:
    """The multi-host layout on one machine: router and sim in one run directory, the
    controllers as clients of that router in another."""
    sim_host = up("--services", "sim")
    controllers = up("--services", *CONTROLLERS, "--connect", endpoint(sim_host.port))
    assert set(supervise.status(sim_host.run_dir).programs) == {"router", "sim"}
    assert set(supervise.status(controllers.run_dir).programs) == set(CONTROLLERS)
    with zenoh.open(client_config(sim_host.router)) as session:
        liveliness = Liveliness(session, sim_host.namespace)
        try:
            assert liveliness.wait_for(SERVICE_MODULES, ALIVE_TIMEOUT_S) == set()
        finally:
            liveliness.close()


def test_up_with_a_missing_scenario_starts_nothing(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    run_dir = tmp_path / "run"
    argv = ["--scenario", "no_such_scene", "--run-dir", str(run_dir)]
    assert supervise.main(argv, "up") == 2
    error = capsys.readouterr().err
    assert "no_such_scene" in error and "neither a scenario file nor a catalogue name" in error
    assert not run_dir.exists()
    assert [cmdline for cmdline in _cmdlines() if str(run_dir) in cmdline] == []


def test_up_with_a_bad_parameter_starts_nothing(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    run_dir = tmp_path / "run"
    argv = ["--scenario", "empty", "--run-dir", str(run_dir), "--set", "spiral.no_such=1"]
    assert supervise.main(argv, "up") == 2
    assert "spiral: --set: unknown parameter 'no_such'" in capsys.readouterr().err
    assert not run_dir.exists()


def test_up_awaits_a_watcher_with_the_controllers(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    sim = supervise.program_commands(deployment(awaits=("recorder",)))["sim"]
    assert sim[sim.index("--await") + 1 :] == [*CONTROLLERS, "recorder"]
    run_dir = tmp_path / "run"
    argv = ["--scenario", "empty", "--run-dir", str(run_dir), "--await", "rec/*"]
    assert supervise.main(argv, "up") == 2
    assert "--await 'rec/*': expected a name of letters, digits and _" in capsys.readouterr().err
    assert not run_dir.exists()


def test_status_and_down_when_nothing_is_up(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert supervise.main(["--run-dir", str(tmp_path)], "status") == 3
    assert supervise.main(["--run-dir", str(tmp_path)], "down") == 0
    assert "nothing was up" in capsys.readouterr().out


def _cmdlines() -> list[str]:
    """Every process's command line."""
    lines = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                lines.append((entry / "cmdline").read_bytes().replace(b"\0", b" ").decode())
            except OSError:
                continue
    return lines
