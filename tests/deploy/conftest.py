"""Fixtures for the deployment tests: `reactive-nav up` in a run directory of its own, on a free
loopback port and a namespace of its own, always brought down again (and, should `down` fail,
every process it started killed) so a failing test leaves no supervisord behind."""

from __future__ import annotations

import contextlib
import os
import signal
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

import pytest

from deploy import supervise
from deploy.launch import LOOPBACK, endpoint, free_port

SCENARIO = "empty"  # the lightest scene: the tag alone


@dataclass(frozen=True)
class Deployed:
    run_dir: supervise.RunDir
    port: int
    namespace: str

    @property
    def router(self) -> str:
        return endpoint(self.port)

    def pids(self) -> dict[str, int]:
        return program_pids(self.run_dir)


def program_pids(run_dir: supervise.RunDir) -> dict[str, int]:
    """Each program's pid, and supervisord's under ``supervisord``."""
    pids = {n: p.pid for n, p in supervise.status(run_dir).programs.items() if p.pid}
    supervisord = run_dir.supervisord_pid()
    return pids | ({"supervisord": supervisord} if supervisord else {})


def _tear_down(run_dir: supervise.RunDir) -> None:
    pids = []
    with contextlib.suppress(Exception):
        pids = list(program_pids(run_dir).values())
    with contextlib.suppress(Exception):
        supervise.down(run_dir)
    for pid in pids:
        if supervise.pid_alive(pid):
            with contextlib.suppress(ProcessLookupError):
                os.kill(pid, signal.SIGKILL)


@pytest.fixture
def up(tmp_path: Path, namespace: str) -> Iterator[Callable[..., Deployed]]:
    """``up(*flags)``: `reactive-nav up` on the empty scene; asserts that it succeeded."""
    started: list[supervise.RunDir] = []

    def start(*flags: str) -> Deployed:
        deployed = Deployed(
            supervise.RunDir(tmp_path / f"run{len(started)}"), free_port(), namespace
        )
        started.append(deployed.run_dir)
        argv = [
            "--scenario",
            SCENARIO,
            "--run-dir",
            str(deployed.run_dir.root),
            "--port",
            str(deployed.port),
            "--host",
            LOOPBACK,
            "--namespace",
            namespace,
            *flags,
        ]
        assert supervise.main(argv, "up") == 0
        return deployed

    try:
        yield start
    finally:
        for run_dir in reversed(started):
            _tear_down(run_dir)
