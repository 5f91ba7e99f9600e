"""Every key of the system, defined once: its name under the namespace, its message type and
the constraints its payload must meet (docs/design.md#processes-and-keys).

Keys mirror the ROS topics, ``NS/scan_raw`` for ``/scan_raw``: exactly what
zenoh-bridge-ros2dds publishes with its namespace set to ``NS``.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from typing import Any

from common.messages import (
    Clock,
    Float32MultiArray,
    Image,
    Int32,
    JointState,
    JointTrajectory,
    LaserScan,
    Marker,
    Message,
    MixStatus,
    PointCloud,
    SimTruth,
    TagDetection,
    Twist,
)

DEFAULT_NAMESPACE = "tiago"
MODE_IBVS, MODE_SPIRAL = 0, 1  # the values of NS/mix/mode: which controller drives the base
# The mixer's states (NS/mix/status ``state``; thesis §3.2, Figs. 14-15): 0 and 3 drive by IBVS,
# 1 and 2 by the spiral.
MIXER_STATES = {
    0: "IBVS",
    1: "spiral: turn to α*",
    2: "spiral: until θ_p ≈ 0",
    3: "IBVS: until clear",
}
_NAMESPACE = re.compile(r"^[A-Za-z0-9_\-]+(/[A-Za-z0-9_\-]+)*$")


@dataclass(frozen=True)
class Topic:
    """One key: ``suffix`` under the namespace, its type, its nominal rate (the design's, as
    ``reactive-nav topics`` prints it) and the decode constraints."""

    name: str
    suffix: str
    type: type[Message]
    rate: str
    constraints: dict[str, Any] = field(default_factory=dict)

    def key(self, namespace: str) -> str:
        return f"{namespace}/{self.suffix}"

    def decode(self, payload: bytes) -> Message:
        return self.type.decode(payload, **self.constraints)


def _topics(*topics: Topic) -> dict[str, Topic]:
    return {t.name: t for t in topics}


TOPICS: dict[str, Topic] = _topics(
    # sim
    Topic("scan", "scan_raw", LaserScan, "15 Hz"),
    Topic("image", "xtion/rgb/image_raw", Image, "30 Hz", {"encodings": Image.EIGHT_BIT}),
    # the head camera's depth (32FC1, m), registered to the RGB, with sim.depth_camera
    Topic(
        "depth",
        "xtion/depth_registered/image_raw",
        Image,
        "15 Hz: each scan, with sim.depth_camera",
    ),
    Topic("joint_states", "joint_states", JointState, "100 Hz"),
    Topic("clock", "clock", Clock, "100 Hz: each tick"),
    Topic("truth", "sim/truth", SimTruth, "100 Hz"),
    Topic("cmd_vel", "mobile_base_controller/cmd_vel", Twist, "100 Hz"),
    Topic("head_command", "head_controller/command", JointTrajectory, "100 Hz"),
    # detector
    Topic(
        "vf",
        "ibvs/vf",
        Float32MultiArray,
        "30 Hz: each image",
        {"length": 8, "content": "tag_features"},
    ),
    Topic("tag", "ibvs/tag", TagDetection, "30 Hz: each image"),
    # laser_processing
    Topic(
        "spiral_center",
        "spiral/center",
        Float32MultiArray,
        "15 Hz: each scan",
        {"length": 2, "content": "polar_point"},
    ),
    Topic("nb_obst", "spiral/nbObst", Int32, "15 Hz: each scan"),
    # the obstacle picture the controllers judge by: the laser's ranges, with the depth scan's
    # and the tops over the legs' nearer returns where the default profile fuses them (the
    # laser's alone otherwise)
    Topic("scan_fused", "scan_fused", LaserScan, "15 Hz: each scan"),
    Topic("viz_depth", "viz/depth", PointCloud, "15 Hz: each scan, with depth fusion"),
    Topic("viz_leg_tops", "viz/leg_tops", PointCloud, "15 Hz: each scan, with leg tops"),
    Topic("viz_obstacle", "viz/obstacle", PointCloud, "15 Hz: each scan"),
    Topic("viz_oc", "viz/oc", Marker, "15 Hz: each scan"),
    Topic("viz_ob", "viz/ob", Marker, "15 Hz: each scan"),
    Topic("viz_op", "viz/op", Marker, "15 Hz: each scan"),
    Topic("viz_os", "viz/os", Marker, "15 Hz: each scan"),
    # controllers
    Topic(
        "spiral_cmd",
        "spiral/cmd",
        Float32MultiArray,
        "15 Hz: each scan",
        {"length": 3, "finite": True},
    ),
    # IBVS sends NaN when it has no valid features: the mixer must not act on it.
    Topic("ibvs_cmd", "ibvs/cmd", Float32MultiArray, "30 Hz: each image", {"length": 3}),
    Topic("mix_mode", "mix/mode", Int32, "100 Hz"),
    Topic("mix_status", "mix/status", MixStatus, "100 Hz"),
)

# Which service publishes each topic: the one that may put on its key in the secure
# deployment's access control (deploy/secure.py); the mixer alone drives the base and the head.
PUBLISHED_BY: dict[str, tuple[str, ...]] = {
    "sim": ("scan", "image", "depth", "joint_states", "clock", "truth"),
    "detector": ("vf", "tag"),
    "laser_processing": (
        "spiral_center",
        "nb_obst",
        "scan_fused",
        "viz_depth",
        "viz_leg_tops",
        "viz_obstacle",
        "viz_oc",
        "viz_ob",
        "viz_op",
        "viz_os",
    ),
    "spiral": ("spiral_cmd",),
    "ibvs": ("ibvs_cmd",),
    "mixer": ("cmd_vel", "head_command", "mix_mode", "mix_status"),
    "ros2_gateway": ("scan", "image", "joint_states"),  # a ROS 2 robot's, in the sim's place
}


def check_namespace(namespace: str) -> str:
    if not _NAMESPACE.match(namespace):
        raise ValueError(
            f"namespace {namespace!r}: expected path segments of letters, digits, '_' or '-'"
        )
    return namespace


def topic_for_key(key: str, namespace: str) -> Topic:
    """The topic whose key under ``namespace`` is ``key``; KeyError names what was asked."""
    for topic in TOPICS.values():
        if topic.key(namespace) == key:
            return topic
    raise KeyError(f"no topic has key {key!r} in namespace {namespace!r}")


RECORD_TOKEN = "record"  # the liveliness name of a recording (deploy/bag.py), once subscribed


def liveliness_key(namespace: str, service: str) -> str:
    """The liveliness token a running service holds, so others see that it is alive."""
    return f"{namespace}/alive/{service}"


def info_key(namespace: str, service: str) -> str:
    """The queryable where a service answers what it subscribes, publishes and dropped."""
    return f"{namespace}/node/{service}/info"
