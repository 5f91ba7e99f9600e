"""ros2_gateway as a node on real Zenoh (issue 15), the robot played by the test: in rmw_zenoh
mode it announces a node and its endpoints with rmw_zenoh's liveliness tokens, a robot's CDR
scan (with its attachment) comes out as our msgpack scan, our command goes to the robot as CDR
with a 33-byte attachment and the GID of its publisher's token, and a robot sample that is not
its type's CDR, or lacks the attachment, is dropped and counted. In bridge mode the keys are the
bridge's and the payloads bare CDR."""

from __future__ import annotations

import queue
import threading
import time
from collections.abc import Callable, Iterator

import numpy as np
import pytest
import zenoh

from common import ros2, ros2_wire
from common.messages import Header, JointTrajectory, JointTrajectoryPoint, LaserScan, Time, Twist
from common.node import Node
from common.params import ParamError
from common.ros2_wire import ROBOT_TOPICS
from common.topics import TOPICS
from deploy.launch import client_config
from services.ros2_gateway import node as gateway_node

WAIT_S = 10.0
RETRY_S = 0.5  # put again after this long without the sample
SCAN = next(t for t in ROBOT_TOPICS if t.name == "scan")
CMD_VEL = next(t for t in ROBOT_TOPICS if t.name == "cmd_vel")


def scan() -> LaserScan:
    ranges = np.linspace(0.5, 4.0, 9).astype(np.float32)
    return LaserScan(
        Header.at(2_000_000_000, "base_laser_link"),
        -1.5,
        1.5,
        0.375,
        0.0,
        0.0625,
        0.0625,
        10.0,
        ranges,
        np.zeros(0, np.float32),
    )


@pytest.fixture
def gateway(router, namespace) -> Iterator[Callable[[str], Node]]:
    started = []

    def start(mode: str) -> Node:
        args = gateway_node.SERVICE.parser().parse_args(
            ["--set", f"mode={mode}", "--set", "robot_namespace=/bot"]
        )
        params = gateway_node.SERVICE.load_params(args)
        session = zenoh.open(client_config(router))
        node = Node("ros2_gateway", session, namespace, "realtime")
        gateway_node.build(node, params, args)
        stop = threading.Event()
        thread = threading.Thread(target=node.spin, args=(stop,), daemon=True)
        thread.start()
        node.announce()
        started.append((node, session, stop, thread))
        return node

    yield start
    for node, session, stop, thread in started:
        stop.set()
        thread.join(WAIT_S)
        node.close()
        session.close()


def received(client: zenoh.Session, key: str) -> queue.Queue:
    samples: queue.Queue = queue.Queue()
    client.declare_subscriber(key, samples.put)
    return samples


def put_until_received(samples: queue.Queue, put: Callable[[], None]) -> zenoh.Sample:
    """The first sample that ``put`` brings, putting again until one comes (within WAIT_S): a
    subscriber declared a moment ago may not yet be known where the gateway publishes, and a
    sample put before that is not sent."""
    deadline = time.monotonic() + WAIT_S
    while time.monotonic() < deadline:
        put()
        try:
            return samples.get(timeout=RETRY_S)
        except queue.Empty:
            continue
    raise AssertionError(f"nothing came within {WAIT_S} s")


def test_rmw_zenoh_mode_speaks_as_an_rmw_zenoh_node(gateway, client, namespace) -> None:
    node = gateway("rmw_zenoh")
    layout = ros2_wire.Layout("rmw_zenoh", 0, "/bot")
    zid = str(node.session.info.zid())
    tokens = {str(r.ok.key_expr) for r in client.liveliness().get("@ros2_lv/0/**", timeout=5)}
    mangled = f"@ros2_lv/0/{zid}"
    assert f"{mangled}/0/0/NN/%/%/reactive_nav_gateway" in tokens
    scan_token = next(t for t in tokens if "/MS/" in t and "%bot%scan_raw" in t)
    assert scan_token.endswith(
        f"%bot%scan_raw/sensor_msgs::msg::dds_::LaserScan_/{ros2_wire.type_hash(SCAN.ros_type)}"
        f"/{ros2_wire.QOS_DEFAULT}"
    )
    cmd_token = next(t for t in tokens if "/MP/" in t and "cmd_vel" in t)
    assert len(tokens) == 1 + 3 + 2  # the node, a subscription a sensor, a publisher a command

    ours = received(client, TOPICS["scan"].key(namespace))
    robot_scan = client.declare_publisher(layout.key(SCAN))
    gid = bytes(16)
    robot_scan.put(ros2.serialize(scan()), attachment=ros2_wire.attachment(1, 5, gid))
    assert ours.get(timeout=WAIT_S).payload.to_bytes() == scan().encode()

    robot = received(client, layout.key(CMD_VEL))
    twist = Twist.planar(Header.at(3_000_000_000), 0.25, -0.125)
    client.declare_publisher(TOPICS["cmd_vel"].key(namespace)).put(twist.encode())
    sample = robot.get(timeout=WAIT_S)
    assert ros2.deserialize(sample.payload.to_bytes(), Twist).linear.x == 0.25
    sequence, _, publisher_gid = ros2_wire.parse_attachment(sample.attachment.to_bytes())
    assert sequence == 1 and publisher_gid == ros2_wire.gid(cmd_token)

    robot_scan.put(b"\x00\x01\x00\x00 not a scan", attachment=ros2_wire.attachment(2, 5, gid))
    robot_scan.put(ros2.serialize(scan()))  # no attachment: rmw_zenoh drops it too
    robot_scan.put(ros2.serialize(scan()), attachment=ros2_wire.attachment(3, 5, gid))
    assert ours.get(timeout=WAIT_S).payload.to_bytes() == scan().encode()  # the good one only
    assert ours.empty()
    dropped = node.info()["dropped"]
    assert dropped == {layout.key(SCAN): 2}


def test_bridge_mode_uses_the_bridges_keys_and_bare_cdr(gateway, client, namespace) -> None:
    gateway("bridge")
    ours = received(client, TOPICS["scan"].key(namespace))
    robot_scan = client.declare_publisher("robot/bot/scan_raw")
    sample = put_until_received(ours, lambda: robot_scan.put(ros2.serialize(scan())))
    assert sample.payload.to_bytes() == scan().encode()
    robot = received(client, "robot/bot/head_controller/command")
    head = TOPICS["head_command"]
    command = JointTrajectory(
        Header.at(4_000_000_000), ["head_1_joint"], [JointTrajectoryPoint([0.3], [], Time(0, 10))]
    )
    ours_head = client.declare_publisher(head.key(namespace))
    sample = put_until_received(robot, lambda: ours_head.put(command.encode()))
    assert sample.attachment is None
    assert ros2.deserialize(sample.payload.to_bytes(), JointTrajectory).encode() == command.encode()


def test_the_bridge_prefix_may_not_be_our_namespace(router) -> None:
    args = gateway_node.SERVICE.parser().parse_args(
        ["--namespace", "robot", "--set", "mode=bridge"]
    )
    params = gateway_node.SERVICE.load_params(args)
    with zenoh.open(client_config(router)) as session:
        node = Node("ros2_gateway", session, "robot", "realtime")
        with pytest.raises(ParamError, match=r"bridge_prefix.*namespace"):
            gateway_node.build(node, params, args)
        node.close()
