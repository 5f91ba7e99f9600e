"""``reactive-nav view``: a live Foxglove WebSocket server fed from a namespace, for Foxglove or
Lichtblick on the robot or a laptop ("Open connection", ``ws://HOST:8765``; docs/recording.md
#live-view; the layout ``deploy/foxglove_layout.json`` shows all of it).

Channels, CDR with ``ros2msg`` schemas (common/ros2.py), under the ROS topic names:
- every key's ROS 2 form but the raw image, as in a bag (``/scan_raw``, ``/mix/status``, ...);
- ``/xtion/rgb/image_raw/compressed``: the camera image as JPEG (sensor_msgs/CompressedImage)
  with the detected corners (green) and, given ``--scenario``, the desired ones s* (red);
- ``/markers``: the obstacle returns (points) and O_c, O_b, O_p, O_s (spheres) in one
  visualization_msgs/MarkerArray, at each scan;
- ``/tf``: odom -> base_footprint -> base_link -> base_laser_link, and odom -> the camera's
  optical frame, from the sim's truth; ``/path``: the path driven (nav_msgs/Path in odom).
The server's time is the sim's clock. A channel is converted only while a client subscribes to
it, and an image is compressed at most at its own rate (a late one is dropped, never queued):
the view only subscribes, and costs the pipeline nothing while nobody watches.
"""

from __future__ import annotations

import argparse
import logging
import sys
import threading
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import cv2
import foxglove
import numpy as np
import zenoh

from common import ros2
from common.goal import load_target
from common.messages import (
    Image,
    Message,
    MessageError,
    TagDetection,
)
from common.node import add_connection_args, configure_logging, install_stop_handlers
from common.robot import Robot, load_robot
from common.ros2_scene import DERIVED, Scene
from common.topics import DEFAULT_NAMESPACE, TOPICS, check_namespace
from deploy.inspect import session_config
from sim_bridge.scenario import resolve

log = logging.getLogger(__name__)

DEFAULT_PORT = 8765
JPEG_QUALITY = 80
TAG_WAIT_S = 0.1  # an image waits this long (wall) for its detection before it is drawn without
LAYOUT = Path(__file__).with_name("foxglove_layout.json")
COMPRESSED_IMAGE = f"/{TOPICS['image'].suffix}/compressed"
# the channels of a view: each key's but the raw image's, then what the view makes
CHANNELS = {
    **{f"/{t.suffix}": ros2.ros2_type(t.type) for name, t in TOPICS.items() if name != "image"},
    COMPRESSED_IMAGE: "sensor_msgs/msg/CompressedImage",
    **DERIVED,
}
CORNER_COLOUR = (0, 200, 0)  # BGR
DESIRED_COLOUR = (0, 0, 230)


# --- the camera image ----------------------------------------------------------------------------


def annotated_jpeg(
    image: Image,
    corners_px: Sequence[float] | None,
    desired_px: Sequence[float] | None,
    quality: int = JPEG_QUALITY,
) -> bytes:
    """The image as JPEG, the detected corners joined in green and s* as red crosses."""
    pixels = np.frombuffer(image.data, np.uint8).reshape(image.height, image.width, -1)
    bgr = cv2.cvtColor(pixels, cv2.COLOR_RGB2BGR) if image.encoding == "rgb8" else pixels.copy()
    if desired_px is not None:
        for u, v in np.asarray(desired_px, float).reshape(-1, 2):
            cv2.drawMarker(bgr, (round(u), round(v)), DESIRED_COLOUR, cv2.MARKER_CROSS, 14, 2)
    if corners_px:
        polygon = np.round(np.asarray(corners_px, float).reshape(-1, 1, 2)).astype(np.int32)
        cv2.polylines(bgr, [polygon], True, CORNER_COLOUR, 2)
    ok, jpeg = cv2.imencode(".jpg", bgr, [cv2.IMWRITE_JPEG_QUALITY, quality])
    if not ok:
        raise ValueError("JPEG encoding failed")
    return jpeg.tobytes()


def compressed_image(image: Image, jpeg: bytes) -> Any:
    return ros2.make(
        "sensor_msgs/msg/CompressedImage",
        header=ros2.ros_header(image.header),
        format="jpeg",
        data=np.frombuffer(jpeg, np.uint8),
    )


def desired_corners_px(scenario: str, robot: Robot) -> np.ndarray:
    """s*, the corners at the goal, in pixels (from the normalised features IBVS uses)."""
    s_star = load_target(resolve(scenario)).reference_features(robot).reshape(-1, 2)
    return s_star * robot.camera_f_px + (robot.camera_cx_px, robot.camera_cy_px)


# --- the server --------------------------------------------------------------------------------


class Channel:
    """One Foxglove channel of a ROS 2 type (CDR, ``ros2msg`` schema)."""

    def __init__(self, topic: str, ros_type: str) -> None:
        schema = foxglove.Schema(
            name=ros_type, encoding="ros2msg", data=ros2.msgdef(ros_type).encode()
        )
        self._ros_type = ros_type
        self._channel = foxglove.Channel(topic, schema=schema, message_encoding="cdr")

    @property
    def watched(self) -> bool:
        return self._channel.has_sinks()

    def log(self, ros_message: Any, stamp_ns: int) -> None:
        data = bytes(ros2.TYPESTORE.serialize_cdr(ros_message, self._ros_type))
        self._channel.log(data, log_time=stamp_ns)


class View:
    """Subscribes to every key of ``namespace`` and logs each to its channels."""

    def __init__(
        self,
        session: zenoh.Session,
        server: Any,
        namespace: str,
        robot: Robot,
        desired_px: np.ndarray | None = None,
    ) -> None:
        self._server = server
        self._robot = robot
        self._desired_px = desired_px
        self._made = {topic: Channel(topic, ros_type) for topic, ros_type in CHANNELS.items()}
        self._channels = {
            name: self._made[f"/{topic.suffix}"]
            for name, topic in TOPICS.items()
            if name != "image"
        }
        self._compressed = self._made[COMPRESSED_IMAGE]
        self._scene = Scene(robot)
        self._scene_lock = threading.Lock()  # the subscribers' callbacks may run at once
        self._tags: dict[int, TagDetection] = {}
        self._image: Image | None = None
        self._image_ready = threading.Condition()
        self._closed = False
        self._drawer = threading.Thread(target=self._draw_images, name="view-images", daemon=True)
        self._drawer.start()
        self._subscribers = [
            session.declare_subscriber(topic.key(namespace), self._handler(name))
            for name, topic in TOPICS.items()
        ]

    def _handler(self, name: str):
        topic = TOPICS[name]

        def on_sample(sample: zenoh.Sample) -> None:
            try:
                message = topic.decode(sample.payload.to_bytes())
            except MessageError as exc:
                log.warning("view: dropped a malformed %s: %s", name, exc)
                return
            try:
                self._on_message(name, message)
            except Exception:
                log.exception("view: could not show a %s", name)

        return on_sample

    def _on_message(self, name: str, message: Message) -> None:
        stamp_ns = ros2.message_stamp(message).ns
        if name == "clock":
            self._server.broadcast_time(stamp_ns)
        channel = self._channels.get(name)
        if channel is not None and channel.watched:
            channel.log(ros2.to_ros2(message), stamp_ns)
        if name == "image":
            with self._image_ready:
                self._image = message  # the latest only: an image not yet drawn is dropped
                self._image_ready.notify_all()
        elif name == "tag":
            with self._image_ready:
                self._tags[stamp_ns] = message
                for old in sorted(self._tags)[:-8]:
                    del self._tags[old]
                self._image_ready.notify_all()
        with self._scene_lock:
            made = self._scene.update(name, message, lambda c: self._made[c].watched)
        for channel, ros_message in made:
            self._made[channel].log(ros_message, stamp_ns)

    def _draw_images(self) -> None:
        while True:
            with self._image_ready:
                self._image_ready.wait_for(lambda: self._image is not None or self._closed)
                if self._closed:
                    return
                image, self._image = self._image, None
                stamp_ns = image.header.stamp.ns
                self._image_ready.wait_for(lambda ns=stamp_ns: ns in self._tags, TAG_WAIT_S)
                tag = self._tags.get(stamp_ns)
            if not self._compressed.watched:
                continue
            corners = tag.corners if tag is not None and tag.visible else None
            try:
                jpeg = annotated_jpeg(image, corners, self._desired_px)
            except (ValueError, cv2.error) as exc:
                log.warning("view: could not draw an image: %s", exc)
                continue
            self._compressed.log(compressed_image(image, jpeg), stamp_ns)

    def close(self) -> None:
        for subscriber in self._subscribers:
            subscriber.undeclare()
        with self._image_ready:
            self._closed = True
            self._image_ready.notify_all()
        self._drawer.join()


def main(argv: Sequence[str], command: str = "view") -> int:
    parser = argparse.ArgumentParser(
        prog=f"reactive-nav {command}",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--namespace", "-n", default=DEFAULT_NAMESPACE)
    parser.add_argument("--host", default="0.0.0.0", help="where to listen (default: all)")
    parser.add_argument("--port", type=int, default=DEFAULT_PORT)
    parser.add_argument(
        "--scenario", metavar="NAME|FILE", help="draw the desired corners s* of its tag"
    )
    parser.add_argument("--log-level", default="WARNING")
    add_connection_args(parser)
    parser.set_defaults(mode="client")
    args = parser.parse_args(list(argv))
    configure_logging(args.log_level, command)
    try:
        namespace = check_namespace(args.namespace)
        robot = load_robot()
        desired = desired_corners_px(args.scenario, robot) if args.scenario else None
    except (ValueError, OSError) as exc:
        print(f"reactive-nav {command}: {exc}", file=sys.stderr)
        return 2
    stop = install_stop_handlers()
    server = foxglove.start_server(
        name="reactive-nav",
        host=args.host,
        port=args.port,
        capabilities=[foxglove.Capability.Time],
    )
    print(f"view of {namespace}: ws://{args.host}:{server.port}", file=sys.stderr, flush=True)
    with zenoh.open(session_config(args)) as session:
        view = View(session, server, namespace, robot, desired)
        stop.wait()
        view.close()
    server.stop()
    return 0
