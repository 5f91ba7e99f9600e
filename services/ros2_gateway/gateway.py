"""The gateway's parameters and which of the robot's topics go which way (docs/ros2.md).

From the robot: its laser scan, camera image and joint states, into our keys as msgpack; to the
robot: the mixer's base and head commands, as its ROS 2 types. The CDR is common/ros2.py's, the
keys, attachments and tokens common/ros2_wire.py's."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Annotated

from common.params import NonNegativeInt, OneOf, ParamError, RosName, RosNamespace
from common.ros2_wire import DISTRIBUTIONS, MODES, ROBOT_TOPICS, Layout, RobotTopic

PARAMS_FILE = Path(__file__).with_name("params.toml")


@dataclass(frozen=True)
class GatewayParams:
    """See ``params.toml``."""

    mode: Annotated[str, OneOf(MODES)]
    distribution: Annotated[str, OneOf(DISTRIBUTIONS)]
    domain_id: NonNegativeInt
    robot_namespace: RosNamespace
    bridge_prefix: RosName
    node_name: RosName
    scan_topic: RosName
    image_topic: RosName
    joint_states_topic: RosName
    cmd_vel_topic: RosName
    head_command_topic: RosName

    def check(self) -> None:
        if "/" in self.node_name:
            raise ParamError(
                f"parameter 'node_name': expected a name without '/', got {self.node_name!r}"
            )

    @property
    def layout(self) -> Layout:
        return Layout(
            self.mode, self.domain_id, self.robot_namespace, self.bridge_prefix, self.distribution
        )

    @property
    def ros_names(self) -> dict[str, str]:
        """Each robot topic's ROS name, as remapped here."""
        return {t.name: getattr(self, f"{t.name}_topic") for t in ROBOT_TOPICS}


def from_robot() -> tuple[RobotTopic, ...]:
    return tuple(t for t in ROBOT_TOPICS if t.from_robot)


def to_robot() -> tuple[RobotTopic, ...]:
    return tuple(t for t in ROBOT_TOPICS if not t.from_robot)


def check_keys_apart(params: GatewayParams, namespace: str) -> None:
    """The bridge's keys must not be ours: with the bridge's prefix equal to our namespace, the
    gateway would read back what it writes."""
    if params.mode == "bridge" and params.bridge_prefix.strip("/") == namespace:
        raise ParamError(
            f"parameter 'bridge_prefix': {params.bridge_prefix!r} is this system's namespace; "
            "the robot's keys must be apart from ours"
        )
