"""ros2_gateway: our keys <-> a ROS 2 robot's topics, both ways (docs/ros2.md).

From the robot, ``/scan_raw`` (sensor_msgs/LaserScan), ``/xtion/rgb/image_raw``
(sensor_msgs/Image) and ``/joint_states`` (sensor_msgs/JointState), CDR, onto NS/scan_raw,
NS/xtion/rgb/image_raw and NS/joint_states as msgpack; to the robot, NS/mobile_base_controller/
cmd_vel and NS/head_controller/command as ``/mobile_base_controller/cmd_vel``
(geometry_msgs/Twist) and ``/head_controller/command`` (trajectory_msgs/JointTrajectory).

Modes (``mode``): ``rmw_zenoh``, the keys, type names, RIHS01 hashes, attachments and liveliness
tokens of rmw_zenoh (a node ``node_name`` with a subscription per sensor and a publisher per
command, as ``ros2 node list`` and ``ros2 topic list -v`` show them); ``bridge``,
zenoh-bridge-ros2dds' keys under ``bridge_prefix``. Topic names, the domain and the robot's
namespace are parameters. A robot sample that is not its type's CDR (or, with rmw_zenoh, has no
attachment) is dropped and counted, as a malformed msgpack payload is. The gateway translates as
messages come, in their order, in either clock.
"""

from __future__ import annotations

import argparse
import sys

from common.messages import Message
from common.node import Node, Service, run_service
from common.ros2_link import RobotLink
from common.ros2_wire import RobotTopic
from services.ros2_gateway.gateway import (
    PARAMS_FILE,
    GatewayParams,
    check_keys_apart,
    from_robot,
    to_robot,
)


def build(node: Node, params: GatewayParams, args: argparse.Namespace) -> None:
    check_keys_apart(params, node.namespace)
    outs = {topic.name: node.publisher(topic.name) for topic in from_robot()}

    def received(topic: RobotTopic, message: Message) -> None:
        node.post(lambda: outs[topic.name].put(message))

    def malformed(key: str, error: Exception) -> None:
        node.post(lambda: node.drops.drop(key, error))

    link = RobotLink(
        node.session,
        params.layout,
        params.node_name,
        publishes=to_robot(),
        subscribes=from_robot(),
        received=received,
        malformed=malformed,
        ros_names=params.ros_names,
    )
    for topic in to_robot():
        node.on(topic.name, lambda msg, name=topic.name: link.put(name, msg))
    node.set_info(robot_keys=link.keys, ros2_tokens=link.tokens)


SERVICE = Service("ros2_gateway", __doc__, GatewayParams, PARAMS_FILE, build)


def main(argv: list[str] | None = None) -> int:
    return run_service(SERVICE, argv)


if __name__ == "__main__":
    sys.exit(main())
