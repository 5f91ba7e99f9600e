"""The robot's scene in ROS 2 messages, from our messages (docs/recording.md): the frames from
the sim's truth (tf2_msgs/TFMessage), the path driven (nav_msgs/Path) and the obstacle picture
as one visualization_msgs/MarkerArray. Pure: what the live view shows and a bag keeps, so that
Foxglove draws the robot in a recording as it does live.

Frames: ``odom`` (the world: the truth pose is a perfect odometry) -> ``base_footprint`` ->
``base_link`` -> ``base_laser_link``; the camera's optical frame from its own truth pose, in
``odom``.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any

from common import ros2
from common.messages import Header, Marker, PointCloud, SimTruth
from common.robot import Robot

PATH_EVERY_S = 0.1  # one pose of the path per this much sim time
CENTRE_MARKERS = ("viz_oc", "viz_ob", "viz_op", "viz_os")  # our keys of O_c, O_b, O_p, O_s
WORLD_FRAME = "odom"
BASE_FOOTPRINT = "base_footprint"
BASE_LINK = "base_link"
LASER_FRAME = "base_laser_link"
CAMERA_FRAME = "xtion_rgb_optical_frame"
OPTICAL_IN_BODY = (-0.5, 0.5, -0.5, 0.5)  # x, y, z, w: z ahead, x right, y down (REP 103)


def quaternion_multiply(a: Sequence[float], b: Sequence[float]) -> tuple[float, ...]:
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return (
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
        aw * bw - ax * bx - ay * by - az * bz,
    )


def yaw_quaternion(yaw: float) -> tuple[float, float, float, float]:
    return (0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2))


def _transform(header: Any, child: str, xyz: Sequence[float], q: Sequence[float]) -> Any:
    types = ros2.TYPESTORE.types
    return types["geometry_msgs/msg/TransformStamped"](
        header=header,
        child_frame_id=child,
        transform=types["geometry_msgs/msg/Transform"](
            translation=types["geometry_msgs/msg/Vector3"](x=xyz[0], y=xyz[1], z=xyz[2]),
            rotation=types["geometry_msgs/msg/Quaternion"](x=q[0], y=q[1], z=q[2], w=q[3]),
        ),
    )


def tf_message(truth: SimTruth, robot: Robot) -> Any:
    """tf2_msgs/TFMessage of the truth: the base in odom (the world), the laser on the base,
    and the camera's optical frame in odom (its truth pose: centre and yaw)."""
    x, y, yaw = truth.pose
    cx, cy, cz, cyaw = truth.camera

    def header(frame: str) -> Any:
        return ros2.ros_header(Header(truth.header.stamp, frame))

    identity = (0.0, 0.0, 0.0, 1.0)
    transforms = [
        _transform(header(WORLD_FRAME), BASE_FOOTPRINT, (x, y, 0.0), yaw_quaternion(yaw)),
        _transform(header(BASE_FOOTPRINT), BASE_LINK, (0.0, 0.0, 0.0), identity),
        _transform(
            header(BASE_LINK), LASER_FRAME, (robot.laser_x_m, 0.0, robot.laser_z_m), identity
        ),
        _transform(
            header(WORLD_FRAME),
            CAMERA_FRAME,
            (cx, cy, cz),
            quaternion_multiply(yaw_quaternion(cyaw), OPTICAL_IN_BODY),
        ),
    ]
    return ros2.TYPESTORE.types["tf2_msgs/msg/TFMessage"](transforms=transforms)


def pose_stamped(truth: SimTruth) -> Any:
    types = ros2.TYPESTORE.types
    x, y, yaw = truth.pose
    q = yaw_quaternion(yaw)
    return types["geometry_msgs/msg/PoseStamped"](
        header=ros2.ros_header(Header(truth.header.stamp, WORLD_FRAME)),
        pose=types["geometry_msgs/msg/Pose"](
            position=types["geometry_msgs/msg/Point"](x=x, y=y, z=0.0),
            orientation=types["geometry_msgs/msg/Quaternion"](x=q[0], y=q[1], z=q[2], w=q[3]),
        ),
    )


def path_message(poses: Sequence[Any], stamp: Header) -> Any:
    return ros2.TYPESTORE.types["nav_msgs/msg/Path"](
        header=ros2.ros_header(Header(stamp.stamp, WORLD_FRAME)), poses=list(poses)
    )


def marker_array(returns: PointCloud | None, centres: Sequence[Marker]) -> Any:
    """visualization_msgs/MarkerArray: the obstacle returns as one POINTS marker (id 0, in the
    cloud's frame), then each centre marker as it came."""
    markers = [ros2.to_ros2(m) for m in centres]
    if returns is not None:
        types = ros2.TYPESTORE.types
        points = ros2.make(
            "visualization_msgs/msg/Marker",
            header=ros2.ros_header(returns.header),
            ns="obstacle",
            id=0,
            type=8,  # POINTS
            action=0,
            scale=types["geometry_msgs/msg/Vector3"](x=0.03, y=0.03, z=0.0),
            color=types["std_msgs/msg/ColorRGBA"](r=0.9, g=0.3, b=0.1, a=1.0),
            points=[
                types["geometry_msgs/msg/Point"](x=float(p[0]), y=float(p[1]), z=float(p[2]))
                for p in returns.points
            ],
        )
        points.pose.orientation.w = 1.0
        markers.insert(0, points)
    return ros2.TYPESTORE.types["visualization_msgs/msg/MarkerArray"](markers=markers)


DERIVED = {  # the channels a scene makes, and their ROS 2 types
    "/tf": "tf2_msgs/msg/TFMessage",
    "/path": "nav_msgs/msg/Path",
    "/markers": "visualization_msgs/msg/MarkerArray",
}


class Scene:
    """Follows our messages and says what scene messages they make: ``/tf`` at each truth, a
    pose of ``/path`` each :data:`PATH_EVERY_S` of sim time (the path starts again when the
    clock goes back: a new episode), ``/markers`` at each scan's obstacle returns with the
    latest centres."""

    def __init__(self, robot: Robot) -> None:
        self._robot = robot
        self._poses: list[Any] = []
        self._last_pose_ns: int | None = None
        self._centres: dict[str, Marker] = {}

    def update(
        self, name: str, message: Any, wanted: Callable[[str], bool] = lambda _: True
    ) -> list[tuple[str, Any]]:
        """The (channel, ROS 2 message) that ``message`` of our topic ``name`` makes, of the
        channels ``wanted`` (the others are not built)."""
        made: list[tuple[str, Any]] = []
        if name == "truth":
            if wanted("/tf"):
                made.append(("/tf", tf_message(message, self._robot)))
            stamp_ns = message.header.stamp.ns
            last = self._last_pose_ns
            if last is not None and stamp_ns < last:
                self._poses.clear()
            if last is None or stamp_ns < last or stamp_ns - last >= PATH_EVERY_S * 1e9:
                self._last_pose_ns = stamp_ns
                self._poses.append(pose_stamped(message))
                if wanted("/path"):
                    made.append(("/path", path_message(self._poses, message.header)))
        elif name in CENTRE_MARKERS:
            self._centres[name] = message
        elif name == "viz_obstacle" and wanted("/markers"):
            centres = [self._centres[n] for n in CENTRE_MARKERS if n in self._centres]
            made.append(("/markers", marker_array(message, centres)))
        return made
