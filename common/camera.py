"""Pinhole geometry shared by the detector, the controllers' references, the sim and the tests.

Frames: world x forward, y left, z up. The camera frame is OpenCV's: x right, y down, z along
the optical axis. A camera pose is its optical centre (x, y, z) and heading (rad, yaw about z,
the tilt being fixed at 0). Pixels follow OpenCV's convention (the centre of pixel (0, 0) is at
(0, 0)).
"""

from __future__ import annotations

import math

import numpy as np

# What 8 features (normalised image coordinates, tan of a corner's angle off the axis) can be a
# tag's image: every value within MAX_FEATURE (a corner within 84° of the optical axis, far
# wider than any pinhole camera's view: this one's is ±31°), and each vertical side at least
# MIN_TAG_SIDE long (a thousandth of a pixel at f ≈ 500 px, far below the detector's least tag
# of a few pixels; shorter, the depth from the tag's size is unbounded, and zero has none).
MAX_FEATURE = 10.0
MIN_TAG_SIDE = 1e-6


def world_to_camera(points_w: np.ndarray, camera_pose: np.ndarray) -> np.ndarray:
    """``points_w`` (N, 3) in the camera frame of a level camera at ``(x, y, z, heading)``."""
    x, y, z, heading = camera_pose
    c, s = math.cos(heading), math.sin(heading)
    d = np.asarray(points_w, float) - (x, y, z)
    forward = d[:, 0] * c + d[:, 1] * s
    left = -d[:, 0] * s + d[:, 1] * c
    return np.stack([-left, -d[:, 2], forward], axis=1)


def project(points_c: np.ndarray, f_px: float, cx_px: float, cy_px: float) -> np.ndarray:
    """(N, 2) pixels (u, v) of camera-frame points (N, 3) in front of the camera."""
    p = np.asarray(points_c, float)
    return np.stack([f_px * p[:, 0] / p[:, 2] + cx_px, f_px * p[:, 1] / p[:, 2] + cy_px], axis=1)


def tag_corners_world(position: np.ndarray, yaw_rad: float, size_m: float) -> np.ndarray:
    """The 4 outer corners (4, 3) of a vertical tag of side ``size_m`` centred at ``position``,
    its printed face looking along ``yaw_rad``; in the detector's order: top-left, top-right,
    bottom-right, bottom-left as seen by someone facing the printed face."""
    normal = np.array([math.cos(yaw_rad), math.sin(yaw_rad), 0.0])
    right = np.array([-normal[1], normal[0], 0.0])  # (-normal) x up: the viewer's right
    up = np.array([0.0, 0.0, 1.0])
    h = size_m / 2
    c = np.asarray(position, float)
    return np.stack(
        [
            c - right * h + up * h,
            c + right * h + up * h,
            c + right * h - up * h,
            c - right * h - up * h,
        ]
    )


def corners_to_features(
    corners_px: np.ndarray, f_px: float, cx_px: float, cy_px: float
) -> np.ndarray:
    """The 8 IBVS features of 4 corners (App. C): ``row_i = (v_i - c_y)/f``,
    ``col_i = -(u_i - c_x)/f``, ordered row0, col0, row1, col1, ..."""
    c = np.asarray(corners_px, float).reshape(4, 2)
    features = np.empty(8)
    features[0::2] = (c[:, 1] - cy_px) / f_px
    features[1::2] = -(c[:, 0] - cx_px) / f_px
    return features


def features_to_corners(
    features: np.ndarray, f_px: float, cx_px: float, cy_px: float
) -> np.ndarray:
    """Inverse of :func:`corners_to_features`: (4, 2) pixels."""
    s = np.asarray(features, float).reshape(4, 2)
    return np.stack([cx_px - s[:, 1] * f_px, cy_px + s[:, 0] * f_px], axis=1)


def tag_features_problem(features: np.ndarray) -> str | None:
    """Why ``features`` cannot be the image of a tag (corners top-left, top-right,
    bottom-right, bottom-left): not 8 finite numbers, a value beyond ``MAX_FEATURE``, or a
    vertical side shorter than ``MIN_TAG_SIDE`` (a degenerate quadrilateral, whose depth the
    tag's size cannot give); None when they can."""
    s = np.asarray(features, float)
    if s.size != 8 or not np.all(np.isfinite(s)):
        return "expected 8 finite features"
    if np.max(np.abs(s)) > MAX_FEATURE:
        return f"expected features within ±{MAX_FEATURE:g} (a corner in front of the camera)"
    c = s.reshape(4, 2)
    if min(abs(c[3, 0] - c[0, 0]), abs(c[2, 0] - c[1, 0])) < MIN_TAG_SIDE:
        return f"a degenerate tag: a vertical side shorter than {MIN_TAG_SIDE:g}"
    return None


def depth_from_tag(features: np.ndarray, tag_size_m: float) -> float | None:
    """The tag's depth (m) from its apparent size: the mean length of its two vertical sides
    in normalised image units is size/z. The tag stands upright and the camera is level, so
    those sides are not foreshortened by the tag's yaw, as the horizontal ones are. None when
    the features are no tag's image (:func:`tag_features_problem`): no depth."""
    if tag_features_problem(features) is not None:
        return None
    c = np.asarray(features, float).reshape(4, 2)
    right, left = np.linalg.norm(c[2] - c[1]), np.linalg.norm(c[3] - c[0])
    return 2 * tag_size_m / float(right + left)


def goal_camera_pose(
    tag_position: np.ndarray, tag_yaw_rad: float, standoff_m: float, camera_z_m: float
) -> np.ndarray:
    """The camera pose at the goal: ``standoff_m`` in front of the tag along its normal, level,
    at the robot's camera height, looking at the printed face (docs/scenarios.md)."""
    tx, ty, _ = tag_position
    x = tx + standoff_m * math.cos(tag_yaw_rad)
    y = ty + standoff_m * math.sin(tag_yaw_rad)
    return np.array([x, y, camera_z_m, tag_yaw_rad + math.pi])


def reference_features(
    tag_position: np.ndarray,
    tag_yaw_rad: float,
    tag_size_m: float,
    standoff_m: float,
    camera_z_m: float,
    f_px: float,
    cx_px: float,
    cy_px: float,
) -> np.ndarray:
    """s*: the 8 features of the tag seen from the goal pose (computed, never typed in)."""
    pose = goal_camera_pose(tag_position, tag_yaw_rad, standoff_m, camera_z_m)
    corners = tag_corners_world(tag_position, tag_yaw_rad, tag_size_m)
    pixels = project(world_to_camera(corners, pose), f_px, cx_px, cy_px)
    return corners_to_features(pixels, f_px, cx_px, cy_px)
