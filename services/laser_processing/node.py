"""laser_processing: NS/scan_raw → NS/spiral/center ([d, θ] of O_s, NaN when no obstacle),
NS/spiral/nbObst (obstacles after merging) and the markers NS/viz/{obstacle, oc, ob, op, os}
(docs/design.md#laser-processing, App. B), each stamped with the scan's stamp. NS/joint_states'
wheels carry O_s while it is behind the laser's field of view (memory.py)."""

from __future__ import annotations

import argparse
import dataclasses
import math
import sys

import numpy as np

from common.lockstep import DEPTH, EVERY_TICK, SCAN, on_scan
from common.messages import (
    Float32MultiArray,
    Header,
    Image,
    Int32,
    JointState,
    LaserScan,
    Marker,
    PointCloud,
    Vector3,
)
from common.node import Node, Service, run_service
from common.odometry import Odometry
from common.robot import load_robot
from services.laser_processing.depth import PointMemory, fold_depth, fused_ranges
from services.laser_processing.leg_tops import fold_leg_tops
from services.laser_processing.memory import ObstacleMemory, Point, recall, side_to_hold
from services.laser_processing.processing import (
    PARAMS_FILE,
    LaserParams,
    blinded,
    spiral_center,
)

# App. B pubMarker's colours (r, g, b, a).
MARKER_COLOURS = {
    "oc": (1.0, 0.0, 1.0, 1.0),
    "ob": (1.0, 1.0, 0.0, 1.0),
    "op": (0.0, 1.0, 1.0, 1.0),
    "os": (0.0, 0.0, 1.0, 1.0),
}
MARKER_SIZE_M = 0.1
FRAME = "base_link"


def marker(header: Header, name: str, point: tuple[float, float] | None) -> Marker:
    x, y = point if point is not None else (math.nan, math.nan)
    size = Vector3(MARKER_SIZE_M, MARKER_SIZE_M, MARKER_SIZE_M)
    return Marker(
        header, name, 0, Marker.SPHERE, Marker.ADD, Vector3(x, y, 0.0), size, MARKER_COLOURS[name]
    )


def cloud(header: Header, points: np.ndarray) -> PointCloud:
    """Points (N, 2) of the base frame on the floor, stamped as the scan they came with."""
    return PointCloud(Header(header.stamp, FRAME), np.column_stack([points, np.zeros(len(points))]))


def build(node: Node, params: LaserParams, args: argparse.Namespace) -> None:
    robot = load_robot()
    margin_rad = math.radians(params.memory_fov_margin_deg)
    center_out = node.publisher("spiral_center")
    count_out = node.publisher("nb_obst")
    viz = {name: node.publisher(f"viz_{name}") for name in ("obstacle", *MARKER_COLOURS)}
    fused_out = node.publisher("scan_fused")
    depth_out = node.publisher("viz_depth") if params.depth_fusion else None
    leg_tops_out = node.publisher("viz_leg_tops") if params.leg_tops else None
    latest: list[LaserScan] = []
    wheels: list[Odometry] = []
    pan: list[float] = []
    depth_image: list[Image] = []  # the latest depth image, not yet folded into memory
    memory = [ObstacleMemory()]
    last_os: list[Point | None] = [None]  # the O_s last published (its wheels: memory's)
    depth_memory = [PointMemory()]
    leg_memory = [PointMemory()]

    def store(scan: LaserScan) -> None:
        if blinded(scan.ranges, params):  # dropped and counted: the controllers' inputs go stale
            raise ValueError(
                f"every beam at or below range_min_valid_m = {params.range_min_valid_m} m: "
                "the laser is covered or failed"
            )
        latest[:] = [scan]

    def on_joints(msg: JointState) -> None:
        wheels[:] = [
            Odometry(
                msg.position_of(robot.wheel_left_joint), msg.position_of(robot.wheel_right_joint)
            )
        ]
        pan[:] = [msg.position_of(robot.head_pan_joint)]

    def on_depth_image(msg: Image) -> None:
        if msg.encoding != Image.DEPTH_ENCODING:
            raise ValueError(f"expected {Image.DEPTH_ENCODING} depth, got {msg.encoding!r}")
        depth_image[:] = [msg]

    def depth_returns(scan: LaserScan) -> np.ndarray:
        """The depth returns in use at this scan (with their memory), published for the view."""
        image = depth_image.pop().to_array() if depth_image else None
        depth_memory[0], points = fold_depth(
            depth_memory[0],
            image,  # with the pan of the scan's tick (lockstep: both of that tick)
            pan[0] if pan else 0.0,
            scan.header.stamp.s,
            wheels[0] if wheels else None,
            robot,
            params,
        )
        depth_out.put(cloud(scan.header, points))
        return points

    def fused(scan: LaserScan) -> LaserScan:
        """The scan with the depth returns (with memory) and the tops over its legs fused in:
        what the rest judges by."""
        extra = [depth_returns(scan)] if depth_out is not None else []
        if leg_tops_out is not None:
            leg_memory[0], now, remembered = fold_leg_tops(
                leg_memory[0],
                scan.ranges,
                scan.angle_min,
                scan.angle_increment,
                scan.header.stamp.s,
                wheels[0] if wheels else None,
                robot,
                params,
            )
            leg_tops_out.put(cloud(scan.header, remembered))
            extra += [now, remembered]
        if not extra:
            return scan
        ranges = fused_ranges(scan.ranges, np.concatenate(extra), robot, scan.range_max)
        return scan if ranges is scan.ranges else dataclasses.replace(scan, ranges=ranges)

    def process() -> None:
        scan = fused(latest[0])
        fused_out.put(scan)
        now = wheels[0] if wheels else None
        side = side_to_hold(last_os[0], memory[0].odometry, now, robot, params.side_hold_in_place_m)
        found = spiral_center(
            scan.ranges,
            scan.angle_min,
            scan.angle_increment,
            params,
            robot.laser_x_m,
            prefer_side=side,
        )
        memory[0], os_point, count = recall(
            memory[0],
            found.os,
            found.n_obstacles,
            scan.header.stamp.s,
            wheels[0] if wheels else None,
            params.memory_s,
            margin_rad,
            robot,
            math.radians(params.memory_max_beyond_deg),
            params.memory_nearer_than_seen,
        )
        last_os[0] = os_point
        d, theta = (
            (math.hypot(*os_point), math.atan2(os_point[1], os_point[0]))
            if (os_point is not None)
            else (math.nan, math.nan)
        )
        center_out.put(Float32MultiArray(scan.header, [d, theta]))
        count_out.put(Int32(scan.header, count))
        header = Header(scan.header.stamp, FRAME)
        viz["obstacle"].put(cloud(scan.header, found.obstacle_points))
        shown = (*found.points[:3], os_point)
        for name, point in zip(MARKER_COLOURS, shown, strict=True):
            viz[name].put(marker(header, name, point))

    def new_episode() -> None:
        """The sim restarted: the remembered O_s and the wheel angles are another episode's."""
        latest.clear()
        wheels.clear()
        pan.clear()
        depth_image.clear()
        memory[0] = ObstacleMemory()
        last_os[0] = None
        depth_memory[0] = PointMemory()
        leg_memory[0] = PointMemory()

    node.on_new_episode(new_episode)
    node.on("scan", store)
    node.on("joint_states", on_joints)
    needs = {"scan": SCAN, "joint_states": EVERY_TICK}
    if depth_out is not None:
        node.on("depth", on_depth_image)
        needs["depth"] = DEPTH
    node.trigger(process, topics=["scan"], when=on_scan, needs=needs)


SERVICE = Service("laser_processing", __doc__, LaserParams, PARAMS_FILE, build)


def main(argv: list[str] | None = None) -> int:
    return run_service(SERVICE, argv)


if __name__ == "__main__":
    sys.exit(main())
