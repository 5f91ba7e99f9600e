"""Tag detection (App. C) with OpenCV's ``cv2.aruco`` and ``DICT_APRILTAG_36h11``: pure
functions of an image, no I/O."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Annotated

import cv2
import numpy as np

from common.params import NonNegative, NonNegativeInt, OneOf, Positive, PositiveInt

REFINEMENTS = {
    "none": cv2.aruco.CORNER_REFINE_NONE,
    "subpix": cv2.aruco.CORNER_REFINE_SUBPIX,
    "contour": cv2.aruco.CORNER_REFINE_CONTOUR,
    "apriltag": cv2.aruco.CORNER_REFINE_APRILTAG,
}
TAG_DICTIONARY = cv2.aruco.DICT_APRILTAG_36h11

PARAMS_FILE = Path(__file__).with_name("params.toml")


@dataclass(frozen=True)
class DetectorParams:
    """See ``params.toml``."""

    corner_refinement: Annotated[str, OneOf(REFINEMENTS)]
    subpix_window_px: PositiveInt
    subpix_max_iterations: PositiveInt
    subpix_epsilon_px: Positive
    min_marker_perimeter_rate: Positive
    edge_refinement: bool
    edge_samples: PositiveInt
    edge_search_px: Positive
    edge_step_px: Positive
    window_margin: NonNegative
    window_min_margin_px: NonNegativeInt


def tag_dictionary() -> cv2.aruco.Dictionary:
    return cv2.aruco.getPredefinedDictionary(TAG_DICTIONARY)


def make_detector(params: DetectorParams) -> cv2.aruco.ArucoDetector:
    p = cv2.aruco.DetectorParameters()
    p.cornerRefinementMethod = REFINEMENTS[params.corner_refinement]
    p.cornerRefinementWinSize = params.subpix_window_px
    p.cornerRefinementMaxIterations = params.subpix_max_iterations
    p.cornerRefinementMinAccuracy = params.subpix_epsilon_px
    p.minMarkerPerimeterRate = params.min_marker_perimeter_rate
    return cv2.aruco.ArucoDetector(tag_dictionary(), p)


def to_gray(pixels: np.ndarray, encoding: str = "rgb8") -> np.ndarray:
    """The image in grey levels (``pixels`` as they are if already grey, or if empty: OpenCV
    converts no empty image). ValueError for what is not an 8-bit image (a depth image):
    ``cv2.aruco`` searches 8-bit images only."""
    if pixels.dtype != np.uint8:
        raise ValueError(f"the detector takes 8-bit images, got {pixels.dtype} ({encoding})")
    if pixels.ndim == 2:
        return pixels
    if pixels.size == 0:
        return np.zeros(pixels.shape[:2], np.uint8)
    code = cv2.COLOR_RGB2GRAY if encoding == "rgb8" else cv2.COLOR_BGR2GRAY
    return cv2.cvtColor(pixels, code)


def find_tag(detector: cv2.aruco.ArucoDetector, gray: np.ndarray, tag_id: int) -> np.ndarray | None:
    """The (4, 2) corners in pixels of tag ``tag_id`` (any id if -1) as ``cv2.aruco`` finds
    them, ordered top-left, top-right, bottom-right, bottom-left of the printed tag; None when
    it is not seen (as in an image without pixels, which OpenCV does not take)."""
    if gray.size == 0:
        return None
    corners, ids, _rejected = detector.detectMarkers(gray)
    if ids is None:
        return None
    for found, marker_id in zip(corners, ids.ravel(), strict=True):
        if tag_id < 0 or marker_id == tag_id:
            return found.reshape(4, 2).astype(np.float64)
    return None


def search_window(
    corners: np.ndarray, shape: tuple[int, ...], margin: float, min_margin_px: int
) -> tuple[int, int, int, int]:
    """The image region (x0, y0, x1, y1) around ``corners``, grown on each side by ``margin``
    of the corners' extent (at least ``min_margin_px``), clipped to the image."""
    low, high = corners.min(axis=0), corners.max(axis=0)
    grow = np.maximum((high - low) * margin, min_margin_px)
    x0, y0 = np.floor(low - grow).astype(int)
    x1, y1 = np.ceil(high + grow).astype(int)
    height, width = shape[:2]
    return max(x0, 0), max(y0, 0), min(x1, width), min(y1, height)


def detect_tag(
    detector: cv2.aruco.ArucoDetector,
    gray: np.ndarray,
    params: DetectorParams,
    tag_id: int,
    previous: np.ndarray | None = None,
) -> np.ndarray | None:
    """:func:`find_tag` for tag ``tag_id`` (any if -1), then the edge refinement if
    ``params.edge_refinement``.

    Given the ``previous`` frame's corners it first searches a window around them (the tag
    moves little between frames at 30 Hz), then the whole image if the tag is not there."""
    corners = None
    if previous is not None and params.window_margin > 0:
        x0, y0, x1, y1 = search_window(
            previous, gray.shape, params.window_margin, params.window_min_margin_px
        )
        found = find_tag(detector, gray[y0:y1, x0:x1], tag_id)
        if found is not None:
            corners = found + np.array([x0, y0], float)
    if corners is None:
        corners = find_tag(detector, gray, tag_id)
    if corners is None or not params.edge_refinement:
        return corners
    return refine_corners(
        gray, corners, params.edge_samples, params.edge_search_px, params.edge_step_px
    )


def refine_corners(
    gray: np.ndarray, corners: np.ndarray, samples: int, search_px: float, step_px: float
) -> np.ndarray:
    """Corners as the intersections of lines fitted to sub-pixel edge points along the tag's 4
    outer sides: each side is sampled at ``samples`` points, and at each the edge is the
    centroid of the intensity's rise (dark border to white margin) across ``search_px``. Using
    whole edges rather than a corner's neighbourhood brings the corners within a few hundredths
    of a pixel on a sharp image, where corner-window refinement alone errs by up to ~0.5 px."""
    c = np.asarray(corners, float).reshape(4, 2)
    a, b = c, np.roll(c, -1, axis=0)  # side i runs from corner i to corner i+1
    along = (b - a) / np.linalg.norm(b - a, axis=1, keepdims=True)
    normal = np.stack([-along[:, 1], along[:, 0]], axis=1)
    outward = np.sign(np.sum(normal * ((a + b) / 2 - c.mean(axis=0)), axis=1, keepdims=True))
    normal *= outward
    t = np.linspace(0.15, 0.85, samples)
    offsets = np.arange(-search_px, search_px + 1e-9, step_px)
    points = a[:, None, :] + t[None, :, None] * (b - a)[:, None, :]  # (4, S, 2)
    grid = points[:, :, None, :] + offsets[None, None, :, None] * normal[:, None, None, :]
    grid = grid.reshape(4 * samples, offsets.size, 2).astype(np.float32)
    values = cv2.remap(gray.astype(np.float32), grid[..., 0], grid[..., 1], cv2.INTER_LINEAR)
    rise = np.clip(np.diff(values, axis=1), 0.0, None)
    weight = rise.sum(axis=1)
    edge_offset = rise @ ((offsets[:-1] + offsets[1:]) / 2) / np.maximum(weight, 1e-9)
    edges = points.reshape(-1, 2) + edge_offset[:, None] * np.repeat(normal, samples, axis=0)
    valid = (weight > 1e-3).reshape(4, samples)
    lines = []
    for side in range(4):
        pts = edges.reshape(4, samples, 2)[side][valid[side]]
        if len(pts) < 2:
            return c
        vx, vy, x0, y0 = cv2.fitLine(pts.astype(np.float32), cv2.DIST_HUBER, 0, 0.01, 0.01).ravel()
        lines.append((np.array([x0, y0], float), np.array([vx, vy], float)))
    refined = np.empty((4, 2))
    for i in range(4):  # corner i joins side i-1 and side i
        (p1, d1), (p2, d2) = lines[i - 1], lines[i]
        system = np.array([d1, -d2]).T
        if abs(np.linalg.det(system)) < 1e-9:
            return c
        s = np.linalg.solve(system, p2 - p1)
        refined[i] = p1 + s[0] * d1
    if np.max(np.abs(refined - c)) > search_px:
        return c  # the fit wandered off: keep the detector's corners
    return refined


def draw_corners(image: np.ndarray, corners: np.ndarray) -> np.ndarray:
    """A copy of ``image`` with the corners marked and numbered in the detector's order."""
    out = image.copy()
    for i, (u, v) in enumerate(corners):
        centre = (round(u), round(v))
        cv2.circle(out, centre, 4, (255, 0, 0), 2)
        cv2.putText(
            out,
            str(i),
            (centre[0] + 6, centre[1] - 6),
            cv2.FONT_HERSHEY_SIMPLEX,
            0.5,
            (255, 0, 0),
            1,
            cv2.LINE_AA,
        )
    return out
