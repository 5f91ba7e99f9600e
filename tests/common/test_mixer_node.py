"""The mixer as a node on real Zenoh, its inputs published by the test (issue 18): a failed
tick publishes a stop; a sim restarted at t = 0 resets the mixer; in realtime an input is judged
stale by the wall-clock age of its arrival, not only by the sim clock that queues with it."""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field

import numpy as np
import pytest
import zenoh

from common.liveliness import Liveliness
from common.messages import (
    NS_PER_S,
    Clock,
    Float32MultiArray,
    Header,
    Int32,
    JointState,
    JointTrajectory,
    LaserScan,
    Message,
    Time,
    Twist,
)
from common.node import Node
from common.robot import load_robot
from common.topics import TOPICS
from deploy.launch import client_config
from services.mixer import node as mixer_node
from sim_bridge.scenario import resolve

WAIT_S = 10.0
POLL_S = 0.01
PERIOD_NS = 10_000_000  # the sim's control tick
INPUT_TIMEOUT_S = 0.5
ROBOT = load_robot()
SCAN_BEAMS = 61
SCAN_HALF_FOV_RAD = 1.9


def inputs_at(stamp_ns: int) -> dict[str, Message]:
    """Every input of the mixer, stamped ``stamp_ns``: the tag lost, no obstacle."""
    header = Header.at(stamp_ns)
    joints = [ROBOT.head_pan_joint, ROBOT.head_tilt_joint, ROBOT.wheel_left_joint]
    joints.append(ROBOT.wheel_right_joint)
    increment = 2 * SCAN_HALF_FOV_RAD / (SCAN_BEAMS - 1)
    scan = LaserScan(
        header,
        -SCAN_HALF_FOV_RAD,
        SCAN_HALF_FOV_RAD,
        increment,
        0.0,
        1 / 15,
        0.05,
        10.0,
        np.full(SCAN_BEAMS, np.inf, np.float32),
    )
    return {
        "ibvs_cmd": Float32MultiArray(header, [math.nan] * 3),
        "vf": Float32MultiArray(header, [math.nan] * 8),
        "spiral_cmd": Float32MultiArray(header, [0.0, 0.0, 0.0]),
        "spiral_center": Float32MultiArray(header, [math.nan, math.nan]),
        "nb_obst": Int32(header, 0),
        "scan_fused": scan,
        "scan": scan,
        "joint_states": JointState(header, joints, [0.0] * len(joints)),
    }


@dataclass
class Heard:
    """What the mixer published, by topic, and a condition to wait on."""

    messages: dict[str, list[Message]] = field(default_factory=dict, repr=False)
    changed: threading.Condition = field(default_factory=threading.Condition, repr=False)

    def add(self, topic: str, msg: Message) -> None:
        with self.changed:
            self.messages.setdefault(topic, []).append(msg)
            self.changed.notify_all()

    def until(self, condition: Callable[[dict[str, list[Message]]], bool]) -> bool:
        with self.changed:
            return self.changed.wait_for(lambda: condition(self.messages), WAIT_S)

    def forget(self, topic: str) -> None:
        """Drop what was heard of ``topic`` so far: a condition then holds on what comes next."""
        with self.changed:
            self.messages[topic] = []


@dataclass
class Mixer:
    node: Node
    heard: Heard
    publish: Callable[[str, Message], None]


class FakeWallClock:
    """A monotonic clock the test moves by hand."""

    def __init__(self) -> None:
        self.now_s = 1000.0

    def __call__(self) -> float:
        return self.now_s


@pytest.fixture
def mixer(router, namespace, client) -> Iterator[Callable[[str], Mixer]]:
    """``mixer(clock_mode)``: the real mixer node, built and spinning, with the test's
    publishers of its inputs and subscribers of its outputs."""
    started: list[tuple[Node, threading.Event, threading.Thread, list]] = []
    sessions: list[zenoh.Session] = []

    def start(clock_mode: str, *overrides: str) -> Mixer:
        sets = [f"input_timeout_s={INPUT_TIMEOUT_S}", *overrides]
        args = mixer_node.SERVICE.parser().parse_args(
            ["--target", str(resolve("empty")), "--clock", clock_mode]
            + [arg for name in sets for arg in ("--set", name)]
        )
        params = mixer_node.SERVICE.load_params(args)
        session = zenoh.open(client_config(router))
        sessions.append(session)
        node = Node("mixer", session, namespace, clock_mode)
        node.monotonic = FakeWallClock()
        mixer_node.build(node, params, args)
        heard = Heard()
        subs = [
            client.declare_subscriber(
                TOPICS[topic].key(namespace),
                lambda sample, topic=topic: heard.add(
                    topic, TOPICS[topic].decode(sample.payload.to_bytes())
                ),
            )
            for topic in ("cmd_vel", "head_command", "mix_mode", "mix_status")
        ]
        pubs = {
            topic: client.declare_publisher(
                TOPICS[topic].key(namespace), congestion_control=zenoh.CongestionControl.BLOCK
            )
            for topic in (*mixer_node.INPUTS, "scan", "clock")
        }
        stop = threading.Event()
        thread = threading.Thread(target=node.spin, args=(stop,), daemon=True)
        thread.start()
        started.append((node, stop, thread, subs))
        liveliness = Liveliness(client, namespace)
        assert not liveliness.wait_for(["mixer"], WAIT_S)
        liveliness.close()
        return Mixer(node, heard, lambda topic, msg: pubs[topic].put(msg.encode()))

    yield start
    for node, stop, thread, subs in started:
        stop.set()
        thread.join(WAIT_S)
        node.close()
        for sub in subs:
            sub.undeclare()
    for session in sessions:
        session.close()


def publish_tick(
    m: Mixer, stamp_ns: int, topics: tuple[str, ...] = mixer_node.INPUTS, clock: bool = True
) -> None:
    """The clock at ``stamp_ns`` (unless ``clock`` is false), then the inputs of ``topics``."""
    if clock:
        m.publish(
            "clock", Clock(Time.from_ns(stamp_ns), stamp_ns // PERIOD_NS, PERIOD_NS, True, True)
        )
    for topic, msg in inputs_at(stamp_ns).items():
        if topic in topics:
            m.publish(topic, msg)


def wait_until(condition: Callable[[], bool]) -> bool:
    """Poll ``condition`` (state another thread changes, with no event to wait on) until
    WAIT_S."""
    deadline = time.monotonic() + WAIT_S
    while not condition():
        if time.monotonic() > deadline:
            return False
        time.sleep(POLL_S)
    return True


def status_at(stamp_ns: int, controller: Callable[[str], bool]):
    def condition(messages: dict[str, list[Message]]) -> bool:
        return any(
            s.header.stamp.ns == stamp_ns and controller(s.controller)
            for s in messages.get("mix_status", [])
        )

    return condition


def test_a_failed_mixer_tick_publishes_a_stop_for_that_tick(mixer, monkeypatch) -> None:
    """Item 2: the tick's computation raises; the sim still gets this tick's commands, a stop
    (zero cmd_vel, the head held where it is), and the spiral its mode, so lockstep goes on."""

    def broken_step(*_args, **_kwargs):
        raise ZeroDivisionError("a bug in the criteria")

    monkeypatch.setattr(mixer_node, "step", broken_step)
    m = mixer("lockstep")
    publish_tick(m, 0)

    def commands_at_zero(messages: dict[str, list[Message]]) -> bool:
        return all(
            any(msg.header.stamp.ns == 0 for msg in messages.get(topic, []))
            for topic in ("cmd_vel", "head_command", "mix_mode")
        )

    assert m.heard.until(commands_at_zero), "no commands for the failed tick"
    twist: Twist = m.heard.messages["cmd_vel"][0]
    head: JointTrajectory = m.heard.messages["head_command"][0]
    assert (twist.linear.x, twist.angular.z) == (0.0, 0.0)
    assert head.target_of(ROBOT.head_pan_joint) == 0.0  # where the joint state says it is
    assert m.node.info()["failed"] == {"tick": 1}


def test_a_restarted_sim_resets_the_mixer_so_a_dead_stage_is_stale_again(mixer) -> None:
    """Item 5: a sim restarted at t = 0 after 100 s; only the joint states and IBVS come in the
    new episode. The inputs heard at 100 s must not count as fresh (negative ages)."""
    m = mixer("realtime")
    old_ns = 100 * NS_PER_S
    publish_tick(m, old_ns)
    assert m.heard.until(status_at(old_ns, lambda c: c != "stale"))
    new_ns = NS_PER_S  # past input_timeout_s: what has not come by now is stale
    # The new episode's clock first, and seen: inputs of another key may overtake it, and
    # the reset would forget them (a running sim sends its joint states again 10 ms later).
    publish_tick(m, new_ns, topics=())
    assert wait_until(lambda: m.node.now_ns == new_ns), "the mixer never saw the new clock"
    # then the inputs, without the clock again: a clock at the same stamp is a new episode
    # too, whose reset, if it overtook them, would forget them
    publish_tick(m, new_ns, topics=("joint_states", "ibvs_cmd"), clock=False)
    assert m.heard.until(status_at(new_ns, lambda _c: True))
    after = [s for s in m.heard.messages["mix_status"] if s.header.stamp.ns == new_ns]
    assert {s.controller for s in after} == {"stale"}
    assert m.heard.until(
        lambda messages: any(
            t.header.stamp.ns == new_ns and t.linear.x == 0.0 and t.angular.z == 0.0
            for t in messages.get("cmd_vel", [])
        )
    )


def test_realtime_staleness_counts_the_wall_time_since_arrival(mixer) -> None:
    """Suspicion 1: the clock comes through the mixer's queue with its inputs, so a mixer
    seconds behind (or one whose inputs all stopped with the clock) sees them as fresh by the
    sim clock. The wall-clock age of their arrival tells it."""
    m = mixer("realtime")
    stamp_ns = NS_PER_S
    publish_tick(m, stamp_ns)
    assert m.heard.until(status_at(stamp_ns, lambda c: c != "stale"))
    # A status of this stamp from before the inputs arrived may be stale already: only what
    # the mixer says after the wall clock has moved on counts.
    m.heard.forget("mix_status")
    m.node.monotonic.now_s += 10 * INPUT_TIMEOUT_S  # the newest input arrived this long ago
    assert m.heard.until(status_at(stamp_ns, lambda c: c == "stale")), "never judged stale"


def test_with_take_the_gap_the_mixer_reads_the_lasers_own_scan_and_stops_without_it(
    mixer,
) -> None:
    """The gap behaviour tells a robot come into a gap by the laser's own scan (not fused):
    with it on, a mixer that gets every other input but not that scan is stale, as for any
    stage that died, and fresh once it comes."""
    late_ns = NS_PER_S  # past input_timeout_s: what has not come by now is stale
    gap = mixer("realtime", "take_the_gap=true")
    publish_tick(gap, late_ns)
    assert gap.heard.until(status_at(late_ns, lambda c: c == "stale"))
    after_ns = late_ns + PERIOD_NS
    publish_tick(gap, after_ns, topics=(*mixer_node.INPUTS, "scan"))
    assert gap.heard.until(status_at(after_ns, lambda c: c != "stale"))


def test_without_take_the_gap_the_lasers_own_scan_is_not_an_input(mixer) -> None:
    plain = mixer("realtime")
    late_ns = NS_PER_S
    publish_tick(plain, late_ns)
    assert plain.heard.until(status_at(late_ns, lambda c: c != "stale"))
