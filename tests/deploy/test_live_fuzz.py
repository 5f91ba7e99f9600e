"""The live fuzz (issue 13, item 2) on a real deployment: `up` in realtime, malformed payloads
on every key its services subscribe to; every service drops and counts them on each of those
keys (what `list` shows), none dies, and the robot goes on moving. The 10⁴-a-key run on
armchair, to arrival, is `reactive-nav fuzz --live` beside `up` (docs/reliability.md)."""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from typing import Any

import pytest
import zenoh

from common.messages import SimTruth
from common.node import query_infos
from common.topics import TOPICS
from deploy.fuzz import fuzz_live
from deploy.launch import client_config
from deploy.services import SERVICE_MODULES

pytestmark = pytest.mark.xdist_group("pipeline")  # real processes: one pipeline at a time
PER_KEY = 300
QUERY_TIMEOUT_S = 5.0
MOVING_TIMEOUT_S = 20.0
COUNTED_TIMEOUT_S = 20.0


def counted_drops(
    session: zenoh.Session, namespace: str
) -> tuple[dict[str, Any], set[tuple[str, str]]]:
    """The services' infos, asked again until each has counted drops on every key it subscribes
    to (or COUNTED_TIMEOUT_S has passed), and the (service, key) pairs still at none: a node
    counts a drop on its dispatch thread, which on a loaded machine may still be working through
    the fuzz when it answers."""
    deadline = time.monotonic() + COUNTED_TIMEOUT_S
    while True:
        infos = query_infos(session, namespace, QUERY_TIMEOUT_S)
        not_counted = {
            (name, key)
            for name, info in infos.items()
            for key in info["subscribes"]
            if info["dropped"].get(key, 0) == 0
        }
        if (set(infos) == set(SERVICE_MODULES) and not not_counted) or time.monotonic() > deadline:
            return infos, not_counted


def test_malformed_payloads_on_every_key_are_dropped_and_counted(
    up: Callable[..., Any],
) -> None:
    deployed = up()
    moving = threading.Event()

    def on_truth(sample: zenoh.Sample) -> None:
        if abs(SimTruth.decode(sample.payload.to_bytes()).velocity[0]) > 0.05:
            moving.set()

    with zenoh.open(client_config(deployed.router)) as session:
        before = deployed.pids()
        sent = fuzz_live(session, deployed.namespace, PER_KEY, seed=13, rate_hz=2000.0)
        infos, not_counted = counted_drops(session, deployed.namespace)
        session.declare_subscriber(TOPICS["truth"].key(deployed.namespace), on_truth)
        assert moving.wait(MOVING_TIMEOUT_S), "the robot stopped moving after the fuzz"
    assert set(infos) == set(SERVICE_MODULES)  # every service answered
    assert {n: deployed.pids()[n] for n in SERVICE_MODULES} == {
        n: before[n] for n in SERVICE_MODULES
    }  # none died (supervisord would have started another)
    assert not_counted == set()
    assert set(sent) == {key for info in infos.values() for key in info["subscribes"]}
