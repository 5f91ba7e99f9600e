"""What a real robot's sensors and base get wrong (docs/design.md#realism): pure functions of
numpy arrays the sim applies when the realism parameters (``params.toml``) are on. Each is off
at its neutral value, so the catalogue and the rooms run as before unless asked. Random ones
draw from a generator seeded by ``realism_seed`` and the sample's stamp, so a lockstep run
stays bit-identical whichever thread renders its frames."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from common import params

REALISM_FILE = Path(__file__).with_name("realism.toml")
SEED_STREAMS = {"laser": 1, "image": 2}  # one random stream per sensor, from the one seed


def rng_at(seed: int, stream: str, stamp_ns: int) -> np.random.Generator:
    """The generator for ``stream``'s sample stamped ``stamp_ns``: the same numbers for the
    same (seed, stream, stamp) in any order of calls."""
    return np.random.default_rng((seed, SEED_STREAMS[stream], stamp_ns))


def drop_beams(ranges: np.ndarray, fraction: float, rng: np.random.Generator) -> np.ndarray:
    """The scan with ``fraction`` of its beams, at random, returning nothing (``+inf``, REP
    117), as a laser's dark, shiny or grazing returns do."""
    if fraction <= 0:
        return ranges
    return np.where(rng.random(ranges.shape) < fraction, math.inf, ranges)


def pixel_noise(pixels: np.ndarray, std: float, rng: np.random.Generator) -> np.ndarray:
    """The frame with Gaussian noise of ``std`` grey levels on every channel, clipped to
    0-255 (a camera's shot and read noise, at one level for the whole frame)."""
    if std <= 0:
        return pixels
    noisy = pixels.astype(np.float32) + rng.normal(0.0, std, pixels.shape).astype(np.float32)
    return np.clip(np.rint(noisy), 0, 255).astype(np.uint8)


def blur_length_px(yaw_rate_radps: float, exposure_s: float, f_px: float) -> int:
    """How far (px) the image of a distant point moves across the sensor in one exposure
    while the camera turns at ``yaw_rate_radps``: f·|ω|·T, rounded."""
    return round(f_px * abs(yaw_rate_radps) * exposure_s)


def motion_blur(pixels: np.ndarray, length_px: int) -> np.ndarray:
    """The frame smeared horizontally over ``length_px`` (a box kernel: the scene sliding
    sideways at a constant rate through the exposure); unchanged for 0 or 1 px."""
    if length_px <= 1:
        return pixels
    return cv2.blur(pixels, (length_px, 1), borderType=cv2.BORDER_REPLICATE)


def encoder_angles(rolled_rad: np.ndarray, slip: np.ndarray) -> np.ndarray:
    """What the wheels' encoders report for wheels that rolled ``rolled_rad`` along the floor:
    a slipping wheel turns (1 + slip) times as far as it rolls, so the odometry integrated from
    it runs that much long on that side and its heading drifts."""
    return np.asarray(rolled_rad, float) * (1.0 + np.asarray(slip, float))


def settings() -> dict[str, Any]:
    """The ``--realism`` set (``realism.toml``): sim parameter names and values."""
    return params.read_toml(REALISM_FILE)


def overrides() -> list[str]:
    """The ``--realism`` set as ``--set`` overrides (``sim.NAME=VALUE``, VALUE in TOML)."""
    return [f"sim.{name}={json.dumps(value)}" for name, value in settings().items()]
