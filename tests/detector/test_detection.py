"""Tag detection on synthetic images: a tag drawn by OpenCV, warped by a known homography."""

import math

import cv2
import numpy as np
import pytest

from common import params
from services.detector.detection import (
    PARAMS_FILE,
    DetectorParams,
    detect_tag,
    make_detector,
    tag_dictionary,
    to_gray,
)

PARAMS = params.load(DetectorParams, PARAMS_FILE)
SIDE, MARGIN, SUPERSAMPLE = 400, 100, 4
# The tag's outer corners in the source image, pixel-centre convention: edges at -0.5.
SOURCE_CORNERS = (
    np.array(
        [
            [MARGIN, MARGIN],
            [MARGIN + SIDE, MARGIN],
            [MARGIN + SIDE, MARGIN + SIDE],
            [MARGIN, MARGIN + SIDE],
        ]
    )
    - 0.5
)


def tag_source(tag_id: int = 0) -> np.ndarray:
    marker = cv2.aruco.generateImageMarker(tag_dictionary(), tag_id, SIDE, borderBits=1)
    source = np.full((SIDE + 2 * MARGIN,) * 2, 255, np.uint8)
    source[MARGIN : MARGIN + SIDE, MARGIN : MARGIN + SIDE] = marker
    return source


def camera_image(
    corners: np.ndarray,
    rng: np.random.Generator,
    blur_px: float = 1.0,
    noise: float = 4.0,
    tag_id: int = 0,
) -> np.ndarray:
    """A 640×480 image of the tag with its outer corners at ``corners``: warped at 4× and
    area-averaged down, as a camera integrates light over a pixel; then blur and noise."""
    hi_res = SUPERSAMPLE * corners + (SUPERSAMPLE - 1) / 2
    H = cv2.getPerspectiveTransform(SOURCE_CORNERS.astype(np.float32), hi_res.astype(np.float32))
    big = cv2.warpPerspective(
        tag_source(tag_id),
        H,
        (640 * SUPERSAMPLE, 480 * SUPERSAMPLE),
        flags=cv2.INTER_LINEAR,
        borderValue=255,
    )
    image = cv2.resize(big, (640, 480), interpolation=cv2.INTER_AREA).astype(float)
    image = cv2.GaussianBlur(image, (0, 0), blur_px)
    return np.clip(image + rng.normal(0, noise, image.shape), 0, 255).astype(np.uint8)


def random_quad(rng: np.random.Generator) -> np.ndarray:
    quad = np.array([[200, 120], [430, 140], [420, 360], [210, 340]], float)
    quad += rng.uniform(-30, 30, quad.shape)
    centre = quad.mean(axis=0)
    return (quad - centre) * rng.uniform(0.3, 1.0) + centre + rng.uniform(-60, 60, 2)


@pytest.mark.parametrize("seed", range(12))
def test_corners_within_half_a_pixel_under_noise_and_blur(seed: int) -> None:
    rng = np.random.default_rng(seed)
    truth = random_quad(rng)
    corners = detect_tag(make_detector(PARAMS), camera_image(truth, rng), PARAMS, 0)
    assert corners is not None
    assert np.max(np.abs(corners - truth)) < 0.5


@pytest.mark.parametrize("angle_deg", [-30.0, -15.0, 0.0, 15.0, 30.0])
def test_corner_order_is_stable_under_image_rotation(angle_deg: float) -> None:
    rng = np.random.default_rng(1)
    upright = np.array([[220, 140], [420, 140], [420, 340], [220, 340]], float)
    a = math.radians(angle_deg)
    rotation = np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])
    centre = upright.mean(axis=0)
    rotated = (upright - centre) @ rotation.T + centre
    corners = detect_tag(make_detector(PARAMS), camera_image(rotated, rng), PARAMS, 0)
    assert corners is not None
    assert np.max(np.abs(corners - rotated)) < 0.5  # corner i is still the printed corner i


def test_refinement_beats_the_bare_detector() -> None:
    rng = np.random.default_rng(11)
    bare = params.replace(PARAMS, edge_refinement=False)
    errors = {True: [], False: []}
    for _ in range(10):
        truth = random_quad(rng)
        image = camera_image(truth, rng)
        for refined, p in ((True, PARAMS), (False, bare)):
            errors[refined].append(
                np.max(np.abs(detect_tag(make_detector(p), image, p, 0) - truth))
            )
    assert np.median(errors[True]) < 0.5 * np.median(errors[False])


def test_other_ids_and_empty_images_are_not_the_target() -> None:
    rng = np.random.default_rng(2)
    other = camera_image(random_quad(rng), rng, tag_id=7)
    assert detect_tag(make_detector(PARAMS), other, PARAMS, 0) is None
    assert detect_tag(make_detector(PARAMS), other, PARAMS, -1) is not None
    blank = np.full((480, 640), 200, np.uint8)
    assert detect_tag(make_detector(PARAMS), blank, PARAMS, 0) is None


def test_search_around_the_previous_corners_then_everywhere() -> None:
    rng = np.random.default_rng(4)
    truth = random_quad(rng)
    image = camera_image(truth, rng)
    detector = make_detector(PARAMS)
    full = detect_tag(detector, image, PARAMS, 0)
    near = detect_tag(detector, image, PARAMS, 0, previous=truth + 5.0)
    assert np.max(np.abs(near - full)) < 0.01
    elsewhere = np.array([[10, 10], [40, 10], [40, 40], [10, 40]], float)  # tag not there
    fallback = detect_tag(detector, image, PARAMS, 0, previous=elsewhere)
    assert np.max(np.abs(fallback - full)) < 0.01


def test_an_image_without_pixels_holds_no_tag() -> None:
    """Issue 18: an image of height 0 (cv2.error in the detector); the decoder refuses it, and
    the detector takes it as an image without the tag all the same."""
    empty = np.zeros((0, 640, 3), np.uint8)
    gray = to_gray(empty)
    assert gray.shape == (0, 640)
    assert detect_tag(make_detector(PARAMS), gray, PARAMS, 0) is None


def test_previous_corners_outside_a_smaller_image_search_it_whole() -> None:
    """The last frame's corners beyond this frame's size (an empty window): the whole image."""
    rng = np.random.default_rng(5)
    truth = random_quad(rng)
    image = camera_image(truth, rng)
    far = np.array([[900, 700], [950, 700], [950, 750], [900, 750]], float)
    found = detect_tag(make_detector(PARAMS), image, PARAMS, 0, previous=far)
    assert found is not None and np.max(np.abs(found - truth)) < 0.5


def test_the_detector_takes_8_bit_images_only() -> None:
    """A depth image (float32) is no image the detector can search: a clear error."""
    with pytest.raises(ValueError, match="8-bit"):
        to_gray(np.ones((48, 64), np.float32), "32FC1")
