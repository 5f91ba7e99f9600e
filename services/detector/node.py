"""detector: NS/xtion/rgb/image_raw → NS/ibvs/tag (visible or lost, corners) and NS/ibvs/vf
(the 8 features; NaN when the tag is not seen), stamped with the image's stamp."""

from __future__ import annotations

import argparse
import math
import sys

import numpy as np

from common.camera import corners_to_features
from common.goal import load_target
from common.lockstep import IMAGE, on_image
from common.messages import Float32MultiArray, Image, TagDetection
from common.node import Node, Service, add_target_arg, run_service
from common.robot import load_robot
from services.detector.detection import (
    PARAMS_FILE,
    DetectorParams,
    detect_tag,
    make_detector,
    to_gray,
)

LOST_FEATURES = [math.nan] * 8


def build(node: Node, params: DetectorParams, args: argparse.Namespace) -> None:
    target = load_target(args.target)
    robot = load_robot()
    detector = make_detector(params)
    tag_out = node.publisher("tag")
    vf_out = node.publisher("vf")
    latest: list[Image] = []
    previous: list[np.ndarray] = []  # the last frame's corners, where to look first

    def store(image: Image) -> None:
        latest[:] = [image]

    def detect() -> None:
        image = latest[0]
        corners = detect_tag(
            detector,
            to_gray(image.to_array(), image.encoding),
            params,
            target.id,
            previous[0] if previous else None,
        )
        previous[:] = [] if corners is None else [corners]
        if corners is None:
            tag_out.put(TagDetection(image.header, False, -1, []))
            vf_out.put(Float32MultiArray(image.header, LOST_FEATURES))
            return
        tag_out.put(TagDetection(image.header, True, target.id, corners.ravel().tolist()))
        features = corners_to_features(
            corners, robot.camera_f_px, robot.camera_cx_px, robot.camera_cy_px
        )
        vf_out.put(Float32MultiArray(image.header, features.tolist()))

    def new_episode() -> None:
        """The sim restarted: the last frame's corners (where to look first) are another
        episode's."""
        latest.clear()
        previous.clear()

    node.on_new_episode(new_episode)
    node.on("image", store, latest=True)
    node.trigger(detect, topics=["image"], when=on_image, needs={"image": IMAGE})


SERVICE = Service("detector", __doc__, DetectorParams, PARAMS_FILE, build, add_target_arg)


def main(argv: list[str] | None = None) -> int:
    return run_service(SERVICE, argv)


if __name__ == "__main__":
    sys.exit(main())
