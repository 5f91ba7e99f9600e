"""The node runtime on real Zenoh: typed delivery, malformed payloads dropped, counted and
logged once per burst, liveliness, the info queryable, and lockstep gating."""

from __future__ import annotations

import json
import logging
import math
import threading
from collections.abc import Callable

import msgpack
import numpy as np
import pytest
import zenoh

from common.liveliness import Liveliness
from common.lockstep import EVERY_TICK, IMAGE, every_tick, on_image
from common.messages import Clock, Float32MultiArray, Header, Time, Twist
from common.node import FailureCounter, Node
from common.topics import TOPICS, info_key
from deploy.launch import client_config

WAIT_S = 10.0
LOST = [math.nan] * 8  # the features of a lost tag: a valid vf whatever its content checks


def spin_in_thread(node: Node) -> tuple[threading.Thread, threading.Event]:
    stop = threading.Event()
    thread = threading.Thread(target=node.spin, args=(stop,), daemon=True)
    thread.start()
    return thread, stop


def wait_alive(session: zenoh.Session, namespace: str, name: str) -> None:
    liveliness = Liveliness(session, namespace)
    assert not liveliness.wait_for([name], WAIT_S)
    liveliness.close()


def test_malformed_payloads_are_dropped_counted_and_logged_once_per_burst(
    router, namespace, client, caplog
) -> None:
    received: list[Twist] = []
    got_valid = threading.Event()
    with zenoh.open(client_config(router)) as session:
        node = Node("probe", session, namespace)
        node.on("cmd_vel", lambda msg: (received.append(msg), got_valid.set()))
        thread, stop = spin_in_thread(node)
        wait_alive(client, namespace, "probe")
        key = TOPICS["cmd_vel"].key(namespace)
        publisher = client.declare_publisher(key, congestion_control=zenoh.CongestionControl.BLOCK)
        bad_twist = msgpack.unpackb(Twist.planar(Header(), 0.1, 0.0).encode())
        bad_twist["linear"]["x"] = float("nan")
        with caplog.at_level(logging.WARNING, logger="common.node"):
            for payload in (b"\xc1garbage", b"", msgpack.packb(bad_twist), b"\x01"):
                publisher.put(payload)
            publisher.put(Twist.planar(Header(Time(1, 0)), 0.25, -0.5).encode())
            assert got_valid.wait(WAIT_S)
        stop.set()
        thread.join(WAIT_S)
        assert [(m.linear.x, m.angular.z) for m in received] == [(0.25, -0.5)]
        assert node.drops.counts == {key: 4}
        warnings = [r for r in caplog.records if "malformed" in r.getMessage()]
        assert len(warnings) == 1 and key in warnings[0].getMessage()
        node.close()


def test_info_queryable_and_liveliness(router, namespace, client) -> None:
    with zenoh.open(client_config(router)) as session:
        node = Node("probe", session, namespace, info={"profile": "thesis"})
        node.on("scan", lambda _msg: None)
        node.publisher("spiral_center")
        thread, stop = spin_in_thread(node)
        liveliness = Liveliness(client, namespace)
        assert not liveliness.wait_for(["probe"], WAIT_S)
        replies = [r.ok for r in client.get(info_key(namespace, "*"), timeout=WAIT_S)]
        info = json.loads(replies[0].payload.to_bytes())
        assert info["name"] == "probe" and info["profile"] == "thesis"
        assert TOPICS["scan"].key(namespace) in info["subscribes"]
        assert info["publishes"] == [TOPICS["spiral_center"].key(namespace)]
        stop.set()
        thread.join(WAIT_S)
        node.close()
        assert not liveliness.wait_gone(["probe"], WAIT_S)
        liveliness.close()


def test_lockstep_trigger_waits_for_every_input_due_at_the_tick(router, namespace, client) -> None:
    """A stage needing vf at image ticks fires once per such tick, only after vf arrived."""
    fired: list[int] = []
    done = threading.Event()
    with zenoh.open(client_config(router)) as session:
        node = Node("gated", session, namespace, clock_mode="lockstep")

        def compute() -> None:
            fired.append(node.tick_ns)
            if len(fired) == 2:
                done.set()

        node.trigger(compute, when=on_image, needs={"vf": IMAGE})
        thread, stop = spin_in_thread(node)
        wait_alive(client, namespace, "gated")
        clock = client.declare_publisher(
            TOPICS["clock"].key(namespace), congestion_control=zenoh.CongestionControl.BLOCK
        )
        vf = client.declare_publisher(
            TOPICS["vf"].key(namespace), congestion_control=zenoh.CongestionControl.BLOCK
        )
        period = 10_000_000
        for tick, image in enumerate((True, False, True)):
            clock.put(Clock(Time.from_ns(tick * period), tick, period, False, image).encode())
        vf.put(Float32MultiArray(Header.at(0), LOST).encode())
        vf.put(Float32MultiArray(Header.at(2 * period), LOST).encode())
        assert done.wait(WAIT_S)
        stop.set()
        thread.join(WAIT_S)
        node.close()
    assert fired == [0, 2 * period]


# --- issue 18, item 2: a computation that fails is a failure, not a drop --------------------


class Flaky:
    """A computation that raises ``error`` on its first call and records the later ones."""

    def __init__(self, error: Exception) -> None:
        self.error = error
        self.calls = 0
        self.recovered = threading.Event()

    def __call__(self) -> None:
        self.calls += 1
        if self.calls == 1:
            raise self.error
        self.recovered.set()


def publishers(client: zenoh.Session, namespace: str, *topics: str) -> dict[str, zenoh.Publisher]:
    return {
        t: client.declare_publisher(
            TOPICS[t].key(namespace), congestion_control=zenoh.CongestionControl.BLOCK
        )
        for t in topics
    }


def fire_twice(how: str, node: Node, pubs: dict[str, zenoh.Publisher]) -> None:
    """Whatever ``how`` names fires the node's trigger twice (a timer fires by itself)."""
    period = 10_000_000
    for tick in range(2):
        if how == "topic":
            pubs["vf"].put(Float32MultiArray(Header.at(tick * period), LOST).encode())
        if how in ("clock", "gate"):
            pubs["clock"].put(Clock(Time.from_ns(tick * period), tick, period).encode())
        if how == "gate":
            pubs["vf"].put(Float32MultiArray(Header.at(tick * period), LOST).encode())


TRIGGERS = {
    "topic": ("realtime", {"topics": ["vf"]}),
    "timer": ("realtime", {"period_s": 0.01}),
    "clock": ("lockstep", {"when": every_tick}),
    "gate": ("lockstep", {"when": every_tick, "needs": {"vf": EVERY_TICK}}),
}


@pytest.mark.parametrize("how", list(TRIGGERS))
@pytest.mark.parametrize(
    "error",
    [np.linalg.LinAlgError("singular matrix"), RuntimeError("broke")],
    ids=["ValueError", "RuntimeError"],
)
def test_a_failing_trigger_is_a_counted_failure_whatever_fires_it(
    router, namespace, client, caplog, how, error
) -> None:
    """Fired from a topic, a timer, the clock or the lockstep gate: the failure is logged with
    its traceback as a failure (not as a malformed payload), counted apart from drops, reported
    by info(), and the node goes on computing."""
    clock_mode, how_fired = TRIGGERS[how]
    flaky = Flaky(error)
    with zenoh.open(client_config(router)) as session:
        node = Node("flaky", session, namespace, clock_mode=clock_mode)
        node.trigger(flaky, **how_fired)
        with caplog.at_level(logging.WARNING, logger="common.node"):
            thread, stop = spin_in_thread(node)
            wait_alive(client, namespace, "flaky")
            fire_twice(how, node, publishers(client, namespace, "vf", "clock"))
            recovered = flaky.recovered.wait(WAIT_S)
            stop.set()
            thread.join(WAIT_S)
        node.close()
    assert recovered, "the node stopped computing after the failure"
    assert node.info()["failed"] == {"Flaky": 1}
    assert node.drops.counts == {}
    failures = [r for r in caplog.records if "failed" in r.getMessage()]
    assert len(failures) == 1 and failures[0].exc_info is not None
    assert not [r for r in caplog.records if "malformed" in r.getMessage()]


def test_a_handler_missing_what_it_needs_is_still_a_drop_and_a_broken_one_a_failure(
    router, namespace, client
) -> None:
    """A KeyError/ValueError/IndexError in a handler is a malformed message (dropped); any
    other error in a handler is a failure of that handler."""
    done = threading.Event()

    def handler(msg: Float32MultiArray) -> None:
        if msg.header.stamp.ns == 0:
            raise KeyError("head_1_joint")
        if msg.header.stamp.ns == 1:
            raise ZeroDivisionError("a bug")
        done.set()

    with zenoh.open(client_config(router)) as session:
        node = Node("handler", session, namespace)
        node.on("vf", handler)
        thread, stop = spin_in_thread(node)
        wait_alive(client, namespace, "handler")
        vf = publishers(client, namespace, "vf")["vf"]
        for ns in (0, 1, 2):
            vf.put(Float32MultiArray(Header.at(ns), LOST).encode())
        reached = done.wait(WAIT_S)
        stop.set()
        thread.join(WAIT_S)
        node.close()
    key = TOPICS["vf"].key(namespace)
    assert reached
    assert node.drops.counts == {key: 1}
    assert node.info()["failed"] == {key: 1}


def test_a_failing_trigger_runs_its_fallback_for_that_tick(router, namespace, client) -> None:
    """The fallback (a safe output) runs for the tick whose computation failed, at its tick."""
    fallen: list[int] = []
    fell = threading.Event()

    def compute() -> None:
        raise RuntimeError("the computation broke")

    def fallback() -> None:
        fallen.append(node.tick_ns)
        fell.set()

    with zenoh.open(client_config(router)) as session:
        node = Node("fallback", session, namespace, clock_mode="lockstep")
        node.trigger(compute, when=every_tick, fallback=fallback)
        thread, stop = spin_in_thread(node)
        wait_alive(client, namespace, "fallback")
        clock = publishers(client, namespace, "clock")["clock"]
        clock.put(Clock(Time.from_ns(5), 0, 10).encode())
        assert fell.wait(WAIT_S)
        stop.set()
        thread.join(WAIT_S)
        node.close()
    assert fallen == [5]
    assert node.info()["failed"] == {"compute": 1}


def test_failures_are_logged_once_per_burst_with_their_traceback(caplog) -> None:
    failures = FailureCounter("probe")
    with caplog.at_level(logging.WARNING, logger="common.node"):
        for _ in range(5):
            try:
                raise ZeroDivisionError("every tick")
            except ZeroDivisionError as exc:
                failures.fail("tick", exc)
    assert failures.snapshot() == {"tick": 5}
    assert [r.getMessage() for r in caplog.records] == ["probe: tick failed: every tick"]
    assert caplog.records[0].exc_info is not None


# --- issue 18, item 5: a clock that goes backwards is a new episode ----------------------------


def test_a_clock_that_goes_back_starts_a_new_episode(router, namespace, client) -> None:
    """A restarted sim's clock starts again at 0: the node resets its gate (the new tick 0
    waits for a vf of the new episode, not the last episode's), its time, and calls the
    service's reset hooks, once."""
    fired: list[tuple[int, int]] = []  # (tick, the vf's stamp in hand when it fired)
    latest_vf: list[int] = [-1]
    new_episodes: list[int] = []
    changed = threading.Condition()

    def until(condition: Callable[[], bool]) -> None:
        with changed:
            assert changed.wait_for(condition, WAIT_S)

    with zenoh.open(client_config(router)) as session:
        node = Node("episodic", session, namespace, clock_mode="lockstep")

        def compute() -> None:
            with changed:
                fired.append((node.tick_ns, latest_vf[0]))
                changed.notify_all()

        def reset() -> None:
            with changed:
                new_episodes.append(node.now_ns)
                changed.notify_all()

        node.on("vf", lambda msg: latest_vf.__setitem__(0, msg.header.stamp.ns))
        node.trigger(compute, when=every_tick, needs={"vf": EVERY_TICK})
        node.on_new_episode(reset)
        thread, stop = spin_in_thread(node)
        wait_alive(client, namespace, "episodic")
        pubs = publishers(client, namespace, "vf", "clock")
        period = 10_000_000
        for tick in (0, 1):  # the first episode
            pubs["clock"].put(Clock(Time.from_ns(tick * period), tick, period).encode())
            pubs["vf"].put(Float32MultiArray(Header.at(tick * period), LOST).encode())
            until(lambda tick=tick: len(fired) == tick + 1)
        pubs["clock"].put(Clock(Time.from_ns(0), 0, period).encode())  # the sim restarted
        until(lambda: bool(new_episodes))
        pubs["vf"].put(Float32MultiArray(Header.at(0), LOST).encode())
        until(lambda: len(fired) == 3)
        stop.set()
        thread.join(WAIT_S)
        node.close()
    assert fired == [(0, 0), (period, period), (0, 0)]
    assert new_episodes == [0]


def test_info_says_what_a_pending_tick_waits_for(router, namespace, client) -> None:
    """For a stall's diagnosis: the inputs the oldest pending tick lacks, and how long the
    dispatch thread has been on one message (0 when idle)."""
    clocked = threading.Event()
    with zenoh.open(client_config(router)) as session:
        node = Node("waiting", session, namespace, clock_mode="lockstep")
        node.on("clock", lambda _clock: clocked.set())
        node.trigger(lambda: None, when=every_tick, needs={"vf": EVERY_TICK})
        thread, stop = spin_in_thread(node)
        wait_alive(client, namespace, "waiting")
        assert node.info()["waiting_for"] == []
        publishers(client, namespace, "clock")["clock"].put(Clock(Time(), 0, 10).encode())
        assert clocked.wait(WAIT_S)
        info = node.info()
        stop.set()
        thread.join(WAIT_S)
        node.close()
    assert info["waiting_for"] == [TOPICS["vf"].key(namespace)]
    assert 0.0 <= info["busy_s"] < WAIT_S
