"""The node runtime on real Zenoh: typed delivery, malformed payloads dropped, counted and
logged once per burst, liveliness, the info queryable, and lockstep gating."""

from __future__ import annotations

import json
import logging
import threading

import msgpack
import zenoh

from common.liveliness import Liveliness
from common.lockstep import on_image
from common.messages import Clock, Float32MultiArray, Header, Time, Twist
from common.node import Node
from common.topics import TOPICS, info_key
from deploy.launch import client_config

WAIT_S = 10.0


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

        node.trigger(compute, when=on_image, needs={"vf": on_image})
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
        vf.put(Float32MultiArray(Header.at(0), [0.0] * 8).encode())
        vf.put(Float32MultiArray(Header.at(2 * period), [0.0] * 8).encode())
        assert done.wait(WAIT_S)
        stop.set()
        thread.join(WAIT_S)
        node.close()
    assert fired == [0, 2 * period]
