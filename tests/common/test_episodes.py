"""A restarted sim starts a new episode (issue 18, item 5): every controller registers a reset,
and what a stage latched in the last episode no longer acts in the new one."""

from __future__ import annotations

import math
import threading
from collections.abc import Callable
from dataclasses import replace

import pytest
import zenoh

from common import params
from common.messages import (
    NS_PER_S,
    Clock,
    Float32MultiArray,
    Header,
    Int32,
    JointState,
    Time,
)
from common.node import Node
from common.robot import load_robot
from common.topics import MODE_IBVS, MODE_SPIRAL, TOPICS
from deploy.launch import client_config
from deploy.services import CONTROLLERS, service
from services.spiral.law import PARAMS_FILE, SpiralInputs, SpiralParams, latch, spiral_command
from sim_bridge.scenario import resolve

WAIT_S = 10.0
PERIOD_NS = 10_000_000
ROBOT = load_robot()
SPIRAL = params.load(SpiralParams, PARAMS_FILE)


def built(name: str, session: zenoh.Session, namespace: str, clock_mode: str) -> Node:
    spec = service(name)
    flags = ["--clock", clock_mode]
    if any("--target" in action.option_strings for action in spec.parser()._actions):
        flags += ["--target", str(resolve("empty"))]
    args = spec.parser().parse_args(flags)
    node = Node(name, session, namespace, clock_mode)
    spec.build(node, spec.load_params(args), args)
    return node


@pytest.mark.parametrize("name", CONTROLLERS)
def test_every_controller_registers_a_reset_that_runs(router, namespace, name, monkeypatch) -> None:
    hooks: list[Callable[[], None]] = []
    monkeypatch.setattr(Node, "on_new_episode", lambda _node, hook: hooks.append(hook))
    with zenoh.open(client_config(router)) as session:
        node = built(name, session, namespace, "realtime")
        assert len(hooks) == 1
        hooks[0]()  # runs on a fresh state without error
        node.close()


def clock(ns: int) -> Clock:
    return Clock(Time.from_ns(ns), ns // PERIOD_NS, PERIOD_NS, True, True)


def test_the_spiral_forgets_its_latch_in_a_new_episode(router, namespace, client) -> None:
    """Episode 1 latches d(0) = 3 m in IBVS mode; the new episode begins in spiral mode without
    an IBVS tick, 1 m from its obstacle: the spiral latches afresh there (as one restarted
    mid-turn does), and follows that law, not the old one's d(0)."""
    commands: dict[int, list[float]] = {}
    changed = threading.Condition()

    def on_cmd(sample: zenoh.Sample) -> None:
        msg = TOPICS["spiral_cmd"].decode(sample.payload.to_bytes())
        with changed:
            commands[msg.header.stamp.ns] = list(msg.data)
            changed.notify_all()

    def command_at(ns: int) -> list[float]:
        with changed:
            assert changed.wait_for(lambda: ns in commands, WAIT_S)
            return commands[ns]

    sub = client.declare_subscriber(TOPICS["spiral_cmd"].key(namespace), on_cmd)
    joints = [ROBOT.head_pan_joint, ROBOT.head_tilt_joint]
    with zenoh.open(client_config(router)) as session:
        node = built("spiral", session, namespace, "realtime")
        for ns, mode, d in ((100 * NS_PER_S, MODE_IBVS, 3.0), (NS_PER_S, MODE_SPIRAL, 1.0)):
            header = Header.at(ns)
            node.deliver("clock", clock(ns))
            node.deliver("joint_states", JointState(header, joints, [0.0, 0.0]))
            node.deliver("vf", Float32MultiArray(header, [math.nan] * 8))
            node.deliver("mix_mode", Int32(header, mode))
            node.deliver("spiral_center", Float32MultiArray(header, [d, 0.5]))
        assert any(command_at(100 * NS_PER_S)), "episode 1 latched no law"
        now = SpiralInputs(d=1.0, theta=0.5, mode=MODE_SPIRAL)
        fresh, old = (
            spiral_command(replace(now, law=latch(SPIRAL, d0)), SPIRAL, ROBOT) for d0 in (1.0, 3.0)
        )
        assert fresh != old
        assert command_at(NS_PER_S) == pytest.approx(list(fresh), abs=1e-6)
        assert node.episode == 1
        node.close()
    sub.undeclare()
