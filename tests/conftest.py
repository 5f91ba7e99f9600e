"""Shared fixtures. Every test that touches Zenoh gets its own router on a free loopback port
and its own namespace, with multicast scouting off, so tests run in parallel without hearing
each other."""

from __future__ import annotations

import os
import uuid
from collections.abc import Iterator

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
