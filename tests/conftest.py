"""Shared fixtures. Every test that touches Zenoh gets its own router on a free loopback port
and its own namespace, with multicast scouting off, so tests run in parallel without hearing
each other."""

from __future__ import annotations

import os
import uuid
from collections.abc import Iterator
from pathlib import Path

import pytest
import zenoh

from deploy.launch import client_config, endpoint, free_port, router_config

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
