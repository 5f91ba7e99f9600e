"""``--exit-with-parent PID`` (issue 18, item 6): a service exits with the launcher that
started it, even one killed before the service got as far as looking for it."""

from __future__ import annotations

import json
import os
import select
import signal
import subprocess
import sys
import textwrap

import pytest

from common.node import run_service
from deploy.launch import service_command
from services.ibvs.node import SERVICE as IBVS
from sim_bridge.scenario import resolve

WAIT_S = 60.0  # a service's start (imports) on a loaded 2-core machine


def gone_pid() -> int:
    """The pid of a process that has exited (and is not this one's parent)."""
    proc = subprocess.Popen([sys.executable, "-c", ""])
    proc.wait()
    return proc.pid


def test_a_service_whose_launcher_is_already_gone_stops_at_once(router, namespace) -> None:
    previous = {sig: signal.getsignal(sig) for sig in (signal.SIGINT, signal.SIGTERM)}
    argv = ["--target", str(resolve("empty")), "--namespace", namespace]
    argv += ["--mode", "client", "--connect", router, "--exit-with-parent", str(gone_pid())]
    try:
        assert run_service(IBVS, argv) == 0
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)


LAUNCHER = """
import json, os, subprocess, sys
from deploy.launch import service_command
command = service_command(*json.loads(sys.argv[1]), parent_pid=os.getpid())
proc = subprocess.Popen(command, start_new_session=True, stdout=subprocess.DEVNULL,
                        stderr=subprocess.DEVNULL)
print(proc.pid, flush=True)
if sys.argv[2] == "after":  # the service holds its token: the launcher dies after its start
    from common.liveliness import Liveliness
    import zenoh
    from deploy.launch import client_config
    with zenoh.open(client_config(json.loads(sys.argv[1])[1])) as session:
        assert not Liveliness(session, json.loads(sys.argv[1])[2]).wait_for(["ibvs"], 60.0)
os._exit(0)  # killed: no cleanup of any kind
"""


def wait_exit(pid: int, timeout_s: float) -> bool:
    """Whether the process ``pid`` (not a child of this one) exits within ``timeout_s``."""
    try:
        fd = os.pidfd_open(pid)
    except ProcessLookupError:
        return True
    try:
        readable, _, _ = select.select([fd], [], [], timeout_s)
        return bool(readable)
    finally:
        os.close(fd)


@pytest.mark.parametrize("when", ["before", "after"])
def test_a_service_exits_when_its_launcher_dies(router, namespace, when) -> None:
    """``before``: the launcher is gone before the service's imports are done (the service is
    re-parented before it could read its parent); ``after``: once the service is alive."""
    args = ["ibvs", router, namespace, "realtime", "default", [], ["--target", resolve("empty")]]
    launcher = subprocess.run(
        [sys.executable, "-c", textwrap.dedent(LAUNCHER), json.dumps(args, default=str), when],
        capture_output=True,
        text=True,
        timeout=WAIT_S,
        check=True,
    )
    pid = int(launcher.stdout.split()[0])
    try:
        assert wait_exit(pid, WAIT_S), "the service outlived its launcher"
    finally:
        if not wait_exit(pid, 0):
            os.kill(pid, signal.SIGKILL)


def flag_value(command: list[str]) -> str | None:
    """What follows ``--exit-with-parent`` (None: the bare flag)."""
    after = command[command.index("--exit-with-parent") + 1 :]
    return after[0] if after and not after[0].startswith("-") else None


def test_a_launcher_names_its_pid_and_supervisord_the_parent_at_start() -> None:
    """supervisord's pid is not known when its config is written: the bare flag, the parent
    at start."""
    common = ("ibvs", "tcp/127.0.0.1:1", "tiago", "lockstep", "default")
    assert flag_value(service_command(*common, parent_pid=os.getpid())) == str(os.getpid())
    assert flag_value(service_command(*common)) is None
