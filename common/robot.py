"""The robot's description, shared by the sim and the controllers: ``robot.toml``
(docs/design.md#robot)."""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated

import numpy as np

from common import params
from common.params import Degrees, Finite, NonNegative, Positive, PositiveInt, Range

ROBOT_FILE = Path(__file__).with_name("robot.toml")


@dataclass(frozen=True)
class Robot:
    """Geometry (metres), limits and sensors of the TIAGo-like robot; see ``robot.toml``."""

    footprint_radius_m: Positive
    body_height_m: Positive
    base_mass_kg: Positive
    wheel_radius_m: Positive
    wheel_separation_m: Positive
    wheel_left_joint: str
    wheel_right_joint: str
    max_linear_mps: Positive
    max_angular_radps: Positive
    max_linear_accel_mps2: Positive
    max_angular_accel_radps2: Positive
    cmd_vel_timeout_s: Positive
    laser_x_m: Finite
    laser_z_m: NonNegative
    laser_beams: Annotated[int, Range(ge=2)]
    laser_angle_min_rad: Annotated[float, Range(ge=-math.pi, le=0)]
    laser_angle_max_rad: Annotated[float, Range(ge=0, le=math.pi)]
    laser_range_min_m: NonNegative
    laser_range_max_m: Positive
    laser_rate_hz: Positive
    head_pan_joint: str
    head_tilt_joint: str
    head_pan_limit_deg: Degrees
    head_max_pan_speed_radps: Positive
    head_delta_m: Finite
    camera_width_px: PositiveInt
    camera_height_px: PositiveInt
    camera_f_px: Positive
    camera_cx_px: NonNegative
    camera_cy_px: NonNegative
    camera_z_m: Positive
    camera_rate_hz: Positive
    depth_range_min_m: Positive
    depth_range_max_m: Positive

    def check(self) -> None:
        if not self.depth_range_min_m < self.depth_range_max_m:
            raise params.ParamError(
                "parameters 'depth_range_min_m', 'depth_range_max_m': expected min < max, got "
                f"{self.depth_range_min_m!r}, {self.depth_range_max_m!r}"
            )

    @property
    def head_pan_limit_rad(self) -> float:
        return math.radians(self.head_pan_limit_deg)

    @property
    def laser_angle_increment_rad(self) -> float:
        return (self.laser_angle_max_rad - self.laser_angle_min_rad) / (self.laser_beams - 1)

    @property
    def camera_matrix(self) -> np.ndarray:
        """K, the 3x3 pinhole matrix in pixels."""
        f = self.camera_f_px
        return np.array([[f, 0, self.camera_cx_px], [0, f, self.camera_cy_px], [0, 0, 1.0]])

    @property
    def camera_vertical_fov_rad(self) -> float:
        return 2 * math.atan(self.camera_height_px / 2 / self.camera_f_px)


def load_robot(overrides: Iterable[str] = ()) -> Robot:
    return params.load(Robot, ROBOT_FILE, overrides)
