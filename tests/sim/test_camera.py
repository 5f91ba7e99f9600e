"""The head camera: the rendered tag is where the controllers' pinhole model puts it.

The detector (services/detector) finds the rendered tag; each corner must lie within 1 px of
the projection (common.camera) of the tag's known corners from the truth camera pose, so the
renderer and the controllers share one camera model (intrinsics, pose, pixel convention).
"""

from __future__ import annotations

import numpy as np
import pytest

from common import camera, params
from services.detector.detection import (
    PARAMS_FILE,
    DetectorParams,
    detect_tag,
    make_detector,
    to_gray,
)
from sim_bridge import robot as robot_mjcf
from sim_bridge.scenario import load_scenario

# IBVS needs far less than the 5 px of arrival; the corners come within 0.05 px, so this bound
# also catches a half-pixel slip in the principal point's convention.
TOLERANCE_PX = 0.25
# (robot pose x, y, yaw_deg; head_deg; target overrides)
VIEWS = [
    ((0.0, 0.0, 0.0), 0.0, {}),  # the start of `empty`
    ((0.0, 0.0, 0.0), 25.0, {}),  # the tag near the image's left edge
    ((1.5, 0.6, -15.0), 20.0, {}),
    ((3.0, -1.0, 30.0), -20.0, {"id": 5}),
    ((4.5, 0.2, 0.0), -10.0, {}),  # close: 1.4 m
    ((2.0, 0.0, 0.0), 0.0, {"position": [4.0, 0.3, 1.5]}),  # above the optical axis
]


def detector_for() -> tuple:
    p = params.load(DetectorParams, PARAMS_FILE)
    return make_detector(p), p


def expected_corners(sim) -> np.ndarray:
    target, r = sim.scenario.target, sim.robot
    corners = camera.tag_corners_world(np.array(target.position), target.yaw_rad, target.size)
    pose = np.array(sim.truth().camera)
    return camera.project(
        camera.world_to_camera(corners, pose), r.camera_f_px, r.camera_cx_px, r.camera_cy_px
    )


def test_camera_intrinsics_in_the_model(make_sim, robot) -> None:
    sim = make_sim(load_scenario("empty"))
    cam = sim.model.camera(robot_mjcf.CAMERA).id
    resolution = [robot.camera_width_px, robot.camera_height_px]
    assert list(sim.model.cam_resolution[cam]) == resolution
    np.testing.assert_array_equal(sim.model.cam_sensorsize[cam], resolution)  # 1 unit = 1 px
    px, py = robot_mjcf.principal_offset_px(robot)
    assert (px, py) == (-1.0, -1.0)  # c = (320.5, 240.5): 1 px right of and below the centre
    f = robot.camera_f_px
    np.testing.assert_allclose(sim.model.cam_intrinsic[cam], [f, f, px, py], rtol=1e-6)


def test_start_pose_of_empty_sees_the_tag(make_sim) -> None:
    sim = make_sim(load_scenario("empty"), camera=True)
    image = sim.render_image()
    assert (image.height, image.width, image.encoding) == (480, 640, "rgb8")
    detector, p = detector_for()
    found = detect_tag(detector, to_gray(image.to_array()), p, sim.scenario.target.id)
    assert found is not None
    assert np.abs(found - expected_corners(sim)).max() < TOLERANCE_PX


@pytest.mark.parametrize(("pose", "head_deg", "target"), VIEWS)
def test_rendered_tag_corners_match_the_pinhole_model(
    make_sim, scenario_of, pose, head_deg, target
) -> None:
    sim = make_sim(scenario_of(pose=pose, head_deg=head_deg, target=target), camera=True)
    detector, p = detector_for()
    found = detect_tag(detector, to_gray(sim.render_image().to_array()), p, sim.scenario.target.id)
    assert found is not None
    error = np.abs(found - expected_corners(sim)).max()
    assert error < TOLERANCE_PX, f"corner error {error:.3f} px"


def test_robot_is_invisible_to_its_camera(make_sim) -> None:
    """The camera sits inside the head: the robot's geoms must not show (empty room: the upper
    half of the frame is sky, bar the tag)."""
    sim = make_sim(load_scenario("empty"), camera=True)
    pixels = sim.render_image().to_array()
    assert pixels[:100].max() == pixels[:100].min()
