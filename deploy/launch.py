"""Starting the pipeline on this machine: a Zenoh router hosted in this Python process, and every
service as its own OS process connected to it as a client; stopping them all, on any exit.

The router and the clients set their endpoints explicitly and turn multicast scouting off, so
parallel pipelines (tests, suites) on one machine never hear each other (docs/design.md#transport).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import logging
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

import zenoh

from common.params import ParamError, parse_override
from deploy.services import CONTROLLERS, OPTIONAL_MODULES, SERVICE_MODULES, service

log = logging.getLogger(__name__)

STOP_GRACE_S = 5.0
# What a launcher stops a service with. Not SIGINT: until a service has put its own handlers in
# place (it is still importing, say MuJoCo) Python's default SIGINT handler raises
# KeyboardInterrupt and leaves a traceback in its log; SIGTERM's default then ends the process
# quietly, and once the handlers are in place either stops it cleanly (common.node).
STOP_SIGNAL = signal.SIGTERM
SERVICE_ENTRY = (sys.executable, "-m", "deploy.services")  # then the service's name and flags
COMPOSE_ENTRY = (sys.executable, "-m", "deploy.compose")
LINK_FLAGS = {
    "client": ["--mode", "client"],
    "peer": ["--mode", "peer", "--listen", "tcp/127.0.0.1:0"],
}
LOOPBACK = "127.0.0.1"
# /proc/PID/stat after the command's name: utime is field 14 of proc(5), the name's field 2, so
# index 11 of what follows it; stime comes next; both in clock ticks
STAT_UTIME = 11
CLOCK_TICKS_PER_S = os.sysconf("SC_CLK_TCK")


def free_port() -> int:
    """A TCP port free on loopback now (the OS picks it)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind((LOOPBACK, 0))
        return s.getsockname()[1]


def endpoint(port: int, host: str = LOOPBACK) -> str:
    return f"tcp/{host}:{port}"


def router_config(listen: str) -> zenoh.Config:
    """A router listening only on ``listen``, without multicast scouting."""
    conf = zenoh.Config()
    conf.insert_json5("mode", json.dumps("router"))
    conf.insert_json5("listen/endpoints", json.dumps([listen]))
    conf.insert_json5("scouting/multicast/enabled", "false")
    return conf


def client_config(connect: str) -> zenoh.Config:
    conf = zenoh.Config()
    conf.insert_json5("mode", json.dumps("client"))
    conf.insert_json5("connect/endpoints", json.dumps([connect]))
    conf.insert_json5("scouting/multicast/enabled", "false")
    return conf


def service_command(
    name: str,
    connect: str,
    namespace: str,
    clock: str,
    profile: str,
    overrides: Sequence[str] = (),
    extra: Sequence[str] = (),
    link: str = "peer",
    parent_pid: int | None = None,
) -> list[str]:
    """The command line of service ``name``, joining the router at ``connect``: as a client
    (every message through the router) or as a peer (the router introduces the peers, which
    then talk directly over loopback: half the hops). The service exits with the launcher
    ``parent_pid`` (pass your own pid: it is then caught even if it dies before the service
    has started), or with None with whichever process is its parent at start (supervisord,
    whose pid is not known when its config is written)."""
    command = [
        *SERVICE_ENTRY,
        name,
        "--namespace",
        namespace,
        "--clock",
        clock,
        "--profile",
        profile,
        *LINK_FLAGS[link],
        "--connect",
        connect,
        "--exit-with-parent",
        *([] if parent_pid is None else [str(parent_pid)]),
    ]
    for override in overrides:
        command += ["--set", override]
    return command + list(extra)


def split_overrides(overrides: Sequence[str]) -> dict[str, list[str]]:
    """``SERVICE.NAME=VALUE`` → {SERVICE: [NAME=VALUE]}; ValueError names a bad one."""
    by_service: dict[str, list[str]] = {name: [] for name in (*SERVICE_MODULES, *OPTIONAL_MODULES)}
    for item in overrides:
        service, dot, rest = item.partition(".")
        if not dot or service not in by_service or "=" not in rest:
            raise ValueError(
                f"--set {item!r}: expected SERVICE.NAME=VALUE with SERVICE one of "
                f"{', '.join(by_service)}"
            )
        by_service[service].append(rest)
    return by_service


def setting(overrides: Sequence[str], service_name: str, name: str) -> Any | None:
    """The value ``--set SERVICE.NAME=VALUE`` gives parameter ``name`` of ``service_name`` (the
    last one, as the service reads them), or None when none does."""
    value = None
    for item in split_overrides(overrides)[service_name]:
        key, parsed = parse_override(item)
        if key == name:
            value = parsed
    return value


def check_parameters(
    overrides: Sequence[str], profile: str, services: Sequence[str] = tuple(SERVICE_MODULES)
) -> dict[str, Any]:
    """Every service's parameters, loaded with the profile and ``--set SERVICE.NAME=VALUE``
    overrides as the service will load them, so that a bad one is reported before anything
    starts (ParamError naming the service, the parameter and what was expected; ValueError for
    a malformed ``--set``). ``run``, ``suite`` and ``up`` all check with this."""
    by_service = split_overrides(overrides)
    loaded = {}
    for name in services:
        args = argparse.Namespace(overrides=by_service[name], profile=profile)
        try:
            loaded[name] = service(name).load_params(args)
        except ParamError as exc:
            raise ParamError(f"{name}: {exc}") from None
    return loaded


def takes_target(name: str) -> bool:
    """Whether service ``name`` reads the goal from ``--target SCENARIO``, as its own flags say
    (so the list cannot drift from the services)."""
    return any("--target" in action.option_strings for action in service(name).parser()._actions)


def pipeline_flags(
    scenario_file: str, overrides: Mapping[str, Sequence[str]], awaits: Sequence[str] = ()
) -> dict[str, list[str]]:
    """The flags each service needs for one scenario beyond the common ones: the goal for the
    controllers, the spiral's overrides for the mixer (it reads the spiral's α*), and for the sim
    its scenario and the services (the controllers and ``awaits``) its clock waits for."""
    extra = {
        name: ["--target", scenario_file] if takes_target(name) else []
        for name in (*SERVICE_MODULES, *OPTIONAL_MODULES)
    }
    extra["mixer"] += [arg for o in overrides.get("spiral", ()) for arg in ("--spiral-set", o)]
    extra["sim"] += ["--scenario", scenario_file, "--await", *CONTROLLERS, *awaits]
    return extra


@dataclass
class Processes:
    """The services' OS processes, each logging to ``log_dir/NAME.log``."""

    log_dir: Path
    procs: dict[str, subprocess.Popen] = field(default_factory=dict)
    _logs: list[IO[bytes]] = field(default_factory=list)

    def start(
        self, name: str, command: Sequence[str], env: Mapping[str, str] | None = None
    ) -> None:
        self.log_dir.mkdir(parents=True, exist_ok=True)
        log_file = (self.log_dir / f"{name}.log").open("wb")
        self._logs.append(log_file)
        self.procs[name] = subprocess.Popen(
            list(command),
            stdout=log_file,
            stderr=subprocess.STDOUT,
            env={**os.environ, **(env or {})},
            start_new_session=True,
        )

    def exited(self) -> dict[str, int]:
        """The services that have exited, with their exit status."""
        return {n: p.returncode for n, p in self.procs.items() if p.poll() is not None}

    def log_tail(self, name: str, lines: int = 15) -> str:
        path = self.log_dir / f"{name}.log"
        if not path.exists():
            return ""
        return "\n".join(path.read_text(errors="replace").splitlines()[-lines:])

    def stop(self, grace_s: float = STOP_GRACE_S) -> None:
        """:data:`STOP_SIGNAL` to every process (a clean shutdown), SIGKILL any left after
        ``grace_s``; no process is left behind, even if this process is interrupted meanwhile
        (the signals are held off until every process is gone)."""
        with _signals_held():
            self._stop(grace_s)

    def _stop(self, grace_s: float) -> None:
        for proc in self.procs.values():
            if proc.poll() is None:
                _signal_group(proc, STOP_SIGNAL)
        deadline = time.monotonic() + grace_s
        for proc in self.procs.values():
            try:
                proc.wait(timeout=max(0.0, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                _signal_group(proc, signal.SIGKILL)
                proc.wait()
        for log_file in self._logs:
            log_file.close()
        self._logs.clear()

    def peak_rss_mb(self) -> dict[str, float]:
        """Each live process's peak resident memory (MiB, Linux's VmHWM)."""
        peaks = {}
        for name, status in self._proc_files("status"):
            for line in status.splitlines():
                if line.startswith("VmHWM:"):
                    peaks[name] = round(int(line.split()[1]) / 1024, 1)
        return peaks

    def cpu_s(self) -> dict[str, float]:
        """Each live process's CPU time so far (s, user and system, every thread's: Linux's
        /proc/PID/stat), a figure of the work done that the machine's load hardly changes."""
        used = {}
        for name, stat in self._proc_files("stat"):
            # after the command's name, which is in parentheses and may hold spaces
            fields = stat.rsplit(")", 1)[1].split()
            user, system = int(fields[STAT_UTIME]), int(fields[STAT_UTIME + 1])
            used[name] = round((user + system) / CLOCK_TICKS_PER_S, 2)
        return used

    def _proc_files(self, file: str) -> Iterator[tuple[str, str]]:
        """(name, text of /proc/PID/FILE) for each process still there to read."""
        for name, proc in self.procs.items():
            try:
                yield name, Path(f"/proc/{proc.pid}/{file}").read_text()
            except OSError:
                continue

    @property
    def pids(self) -> list[int]:
        return [p.pid for p in self.procs.values()]


@contextlib.contextmanager
def _signals_held() -> Iterator[None]:
    """SIGINT and SIGTERM ignored meanwhile (main thread only: others cannot set handlers)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = {sig: signal.signal(sig, signal.SIG_IGN) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)


def _signal_group(proc: subprocess.Popen, sig: int) -> None:
    with contextlib.suppress(ProcessLookupError):
        os.killpg(proc.pid, sig)
