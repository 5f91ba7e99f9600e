"""``reactive-nav view`` (issue 14, items 4-5): the real view process fed over real Zenoh, and
an independent client, the Foxglove WebSocket protocol's published library (@foxglove/ws-protocol,
run by node), that connects, lists the advertised channels, subscribes and receives. The test
decodes what the client received and compares it with what was published on the keys."""

from __future__ import annotations

import base64
import json
import subprocess
import sys
import threading
from collections.abc import Iterator
from pathlib import Path

import cv2
import numpy as np
import pytest
import zenoh

from common import ros2
from common.messages import (
    Clock,
    Header,
    Image,
    LaserScan,
    Marker,
    PointCloud,
    SimTruth,
    TagDetection,
    Time,
    Vector3,
)
from common.topics import TOPICS
from deploy.launch import client_config, free_port

pytestmark = pytest.mark.integration

CLIENT = Path(__file__).parents[1] / "foxglove_client" / "client.js"
WATCHED = ("/scan_raw", "/markers", "/tf", "/xtion/rgb/image_raw/compressed", "/path")
PERIOD_S = 0.05  # the publishing loop's pace (wall), until the client has what it wants
CORNERS = [300.0, 200.0, 340.0, 200.0, 340.0, 240.0, 300.0, 240.0]
# of each watched channel: an image whose tag comes more than the view's TAG_WAIT_S after it
# (a loaded machine) is drawn without its corners, as the view means to; one of three has them
MESSAGES_EACH = 3


def scan(tick: int) -> LaserScan:
    ranges = np.linspace(0.5, 4.0, 9).astype(np.float32) + np.float32(tick)
    return LaserScan(
        Header.at(tick * 10_000_000, "base_laser_link"),
        -1.5,
        1.5,
        0.375,
        0,
        0,
        0.0625,
        10.0,
        ranges,
        np.zeros(0, np.float32),
    )


def truth(tick: int) -> SimTruth:
    return SimTruth(
        Header.at(tick * 10_000_000),
        [0.01 * tick, 0.5, 0.25],
        0.0,
        [0.1, 0.5, 1.1, 0.25],
        [0.5, 0.0],
        [],
        1.0,
        0,
    )


@pytest.fixture
def view(router: str, namespace: str) -> Iterator[str]:
    port = free_port()
    process = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "deploy.cli",
            "view",
            "--connect",
            router,
            "--port",
            str(port),
            "--namespace",
            namespace,
            "--scenario",
            "armchair",
        ],
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        line = process.stderr.readline()  # the server listens once it says where
        assert f":{port}" in line, line
        yield f"ws://127.0.0.1:{port}"
    finally:
        process.terminate()
        assert process.wait(10) == 0


def test_a_foxglove_client_sees_the_pipeline_as_published(
    view: str, router: str, namespace: str
) -> None:
    client = subprocess.Popen(
        ["node", str(CLIENT), view, ",".join(WATCHED), str(MESSAGES_EACH), "30000"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    published: dict[int, LaserScan] = {}
    done = threading.Event()

    def publish() -> None:
        with zenoh.open(client_config(router)) as session:
            pub = {n: session.declare_publisher(TOPICS[n].key(namespace)) for n in TOPICS}
            tick = 0
            while not done.is_set():
                stamp = Header.at(tick * 10_000_000, "base_link")
                pub["clock"].put(Clock(Time.from_ns(stamp.stamp.ns), tick, 10_000_000).encode())
                published[tick * 10_000_000] = scan(tick)
                pub["scan"].put(scan(tick).encode())
                pub["truth"].put(truth(tick).encode())
                pub["viz_os"].put(Marker(stamp, "os", 3, 2, 0, Vector3(1.0, 0.5, 0.0)).encode())
                cloud = np.array([[1.0, 0.0, 0.0], [1.0, 0.125, 0.0]], np.float32)
                pub["viz_obstacle"].put(PointCloud(stamp, cloud).encode())
                pixels = np.full((480, 640, 3), 90, np.uint8)
                pub["image"].put(Image.from_array(Header.at(stamp.stamp.ns), pixels).encode())
                pub["tag"].put(TagDetection(Header.at(stamp.stamp.ns), True, 0, CORNERS).encode())
                tick += 1
                done.wait(PERIOD_S)

    publisher = threading.Thread(target=publish, daemon=True)
    publisher.start()
    try:
        out, err = client.communicate(timeout=60)
    finally:
        done.set()
        publisher.join(10)
    assert client.returncode == 0, err
    lines = [json.loads(line) for line in out.splitlines()]
    advertised = {
        c["topic"]: c for line in lines if "advertised" in line for c in line["advertised"]
    }
    for name, topic in TOPICS.items():
        if name != "image":  # sent compressed only
            channel = advertised[f"/{topic.suffix}"]
            assert (channel["encoding"], channel["schemaEncoding"]) == ("cdr", "ros2msg")
            assert channel["schemaName"] == ros2.ros2_type(topic.type)
    received = {
        m["topic"]: (int(m["logTime"]), base64.b64decode(m["data"])) for m in lines if "topic" in m
    }
    assert set(received) == set(WATCHED)

    stamp_ns, data = received["/scan_raw"]
    assert ros2.deserialize(data, LaserScan).encode() == published[stamp_ns].encode()

    def ros(topic: str, ros_type: str):
        return ros2.TYPESTORE.deserialize_cdr(received[topic][1], ros_type)

    points, os_marker = ros("/markers", "visualization_msgs/msg/MarkerArray").markers
    assert [(p.x, p.y) for p in points.points] == [(1.0, 0.0), (1.0, 0.125)]
    assert (os_marker.ns, os_marker.pose.position.x, os_marker.pose.position.y) == ("os", 1, 0.5)
    tf = {t.child_frame_id: t for t in ros("/tf", "tf2_msgs/msg/TFMessage").transforms}
    base = tf["base_footprint"].transform
    tick = received["/tf"][0] // 10_000_000
    assert (base.translation.x, base.translation.y) == pytest.approx((0.01 * tick, 0.5))
    assert base.rotation.z == pytest.approx(np.sin(0.125))
    edges = []
    for line in lines:
        if line.get("topic") != "/xtion/rgb/image_raw/compressed":
            continue
        compressed = ros2.TYPESTORE.deserialize_cdr(
            base64.b64decode(line["data"]), "sensor_msgs/msg/CompressedImage"
        )
        assert compressed.format == "jpeg"
        picture = cv2.imdecode(np.asarray(compressed.data, np.uint8), cv2.IMREAD_COLOR)
        assert picture.shape == (480, 640, 3)
        edges.append(tuple(int(c) for c in picture[200, 320]))  # the corners' top edge
    assert len(edges) == MESSAGES_EACH
    assert any(g > 150 and r < 80 and b < 80 for b, g, r in edges), edges
    path = ros("/path", "nav_msgs/msg/Path")
    assert path.header.frame_id == "odom" and len(path.poses) >= 1
