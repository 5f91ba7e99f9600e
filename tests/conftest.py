"""Shared fixtures. Every test that touches Zenoh gets its own router on a free loopback port
and its own namespace, with multicast scouting off, so tests run in parallel without hearing
each other."""

from __future__ import annotations

import contextlib
import os
import uuid
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import pytest
import zenoh

from common.liveliness import Liveliness
from deploy.launch import (
    Processes,
    client_config,
    endpoint,
    free_port,
    pipeline_flags,
    router_config,
    service_command,
)
from deploy.services import SERVICE_MODULES

os.environ.setdefault("MUJOCO_GL", "egl")


@pytest.fixture
def router() -> Iterator[str]:
    """The endpoint of a Zenoh router hosted in the test process."""
    connect = endpoint(free_port())
    with zenoh.open(router_config(connect)):
        yield connect


@pytest.fixture
def namespace() -> str:
    return f"test_{uuid.uuid4().hex[:10]}"


@pytest.fixture
def client(router: str) -> Iterator[zenoh.Session]:
    with zenoh.open(client_config(router)) as session:
        yield session


def live_processes(namespace: str) -> list[str]:
    """Command lines of live processes started for ``namespace`` (a prefix): none may be left
    behind by a run."""
    found = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit() or entry.name == str(os.getpid()):
            continue
        try:
            cmdline = (entry / "cmdline").read_bytes().replace(b"\0", b" ").decode()
        except OSError:
            continue
        if f"--namespace {namespace}" in cmdline:
            found.append(cmdline)
    return found


@pytest.fixture
def processes_of():
    return live_processes


PIPELINE_START_TIMEOUT_S = 90.0


@dataclass
class Pipeline:
    """A running pipeline: the router's endpoint, the namespace, the services' processes and
    the test's own session (the router's)."""

    connect: str
    namespace: str
    processes: Processes
    session: zenoh.Session


@contextlib.contextmanager
def running_pipeline(
    scenario_file: Path, clock: str, log_dir: Path, profile: str = "default"
) -> Iterator[Pipeline]:
    """A router hosted here and every service as its own process, as ``reactive-nav run``
    starts them, until every liveliness token is up; all stopped on exit."""
    connect = endpoint(free_port())
    namespace = f"test_{uuid.uuid4().hex[:10]}"
    processes = Processes(log_dir)
    extra = pipeline_flags(str(scenario_file), {})
    with zenoh.open(router_config(connect)) as session:
        liveliness = Liveliness(session, namespace)
        try:
            for name in SERVICE_MODULES:
                processes.start(
                    name, service_command(name, connect, namespace, clock, profile, (), extra[name])
                )
            missing = liveliness.wait_for(
                SERVICE_MODULES, PIPELINE_START_TIMEOUT_S, give_up=lambda: bool(processes.exited())
            )
            if missing:
                logs = "\n".join(f"{n}:\n{processes.log_tail(n)}" for n in sorted(missing))
                pytest.fail(f"not alive: {', '.join(sorted(missing))}\n{logs}")
            yield Pipeline(connect, namespace, processes, session)
        finally:
            processes.stop()
            liveliness.close()
