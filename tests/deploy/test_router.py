"""`reactive-nav router`: a standalone router process that routes between its clients and stops
cleanly on SIGINT and SIGTERM."""

from __future__ import annotations

import selectors
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager

import pytest
import zenoh

from common.liveliness import Liveliness
from common.topics import liveliness_key
from deploy.launch import client_config, endpoint, free_port

READY_TIMEOUT_S = 20.0  # the router's "listening" line (Python and Zenoh start)
ALIVE_TIMEOUT_S = 5.0
STOP_TIMEOUT_S = 10.0


def wait_for_line(proc: subprocess.Popen[str], text: str, timeout_s: float) -> str:
    """The first line of ``proc``'s stderr holding ``text``, read until a deadline."""
    deadline = time.monotonic() + timeout_s
    assert proc.stderr is not None
    with selectors.DefaultSelector() as selector:
        selector.register(proc.stderr, selectors.EVENT_READ)
        while (remaining := deadline - time.monotonic()) > 0:
            if not selector.select(remaining):
                break
            line = proc.stderr.readline()
            if not line:
                break
            if text in line:
                return line
    raise AssertionError(f"no {text!r} from the router within {timeout_s} s")


@contextmanager
def router_process(connect: str) -> Iterator[subprocess.Popen[str]]:
    """`reactive-nav router` listening on ``connect``; killed at the end if still running."""
    proc = subprocess.Popen(
        [sys.executable, "-m", "deploy.cli", "router", "--listen", connect],
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        yield proc
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        assert proc.stderr is not None
        proc.stderr.close()


@pytest.mark.parametrize("stop", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_router_routes_between_clients_until_signalled(namespace: str, stop: int) -> None:
    connect = endpoint(free_port())
    with router_process(connect) as proc:
        assert connect in wait_for_line(proc, "listening on", READY_TIMEOUT_S)
        with zenoh.open(client_config(connect)) as a, zenoh.open(client_config(connect)) as b:
            token = a.liveliness().declare_token(liveliness_key(namespace, "a"))
            liveliness = Liveliness(b, namespace)
            try:
                assert liveliness.wait_for(["a"], ALIVE_TIMEOUT_S) == set()
            finally:
                liveliness.close()
                token.undeclare()
        proc.send_signal(stop)
        assert proc.wait(timeout=STOP_TIMEOUT_S) == 0


def test_the_router_logs_tokens_coming_going_and_still_gone(namespace: str) -> None:
    """A token's put and delete are said at once, and the delete again RECHECK_S later if no
    put came (the line that wakes supervisord after it has reaped a dead child)."""
    connect = endpoint(free_port())
    key = liveliness_key(namespace, "a")
    with router_process(connect) as proc:
        wait_for_line(proc, "listening on", READY_TIMEOUT_S)
        with zenoh.open(client_config(connect)) as session:
            token = session.liveliness().declare_token(key)
            assert f"{key}: alive" in wait_for_line(proc, key, ALIVE_TIMEOUT_S)
            token.undeclare()
            assert f"{key}: gone" in wait_for_line(proc, key, ALIVE_TIMEOUT_S)
            assert "still gone after" in wait_for_line(proc, key, ALIVE_TIMEOUT_S)
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=STOP_TIMEOUT_S) == 0
