"""The robot's description, shared by the sim and the controllers: ``robot.toml``
(docs/design.md#robot)."""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from common import params

ROBOT_FILE = Path(__file__).with_name("robot.toml")


@dataclass(frozen=True)
class Robot:
    """Geometry (metres), limits and sensors of the TIAGo-like robot; see ``robot.toml``."""

    footprint_radius_m: float
    body_height_m: float
    base_mass_kg: float
    wheel_radius_m: float
    wheel_separation_m: float
    wheel_left_joint: str
    wheel_right_joint: str
    max_linear_mps: float
    max_angular_radps: float
    max_linear_accel_mps2: float
    max_angular_accel_radps2: float
    cmd_vel_timeout_s: float
    laser_x_m: float
    laser_z_m: float
    laser_beams: int
    laser_angle_min_rad: float
    laser_angle_max_rad: float
    laser_range_min_m: float
    laser_range_max_m: float
    laser_rate_hz: float
    head_pan_joint: str
    head_tilt_joint: str
    head_pan_limit_deg: float
    head_max_pan_speed_radps: float
    head_delta_m: float
    camera_width_px: int
    camera_height_px: int
    camera_f_px: float
    camera_cx_px: float
    camera_cy_px: float
    camera_z_m: float
    camera_rate_hz: float
    depth_range_min_m: float
    depth_range_max_m: float

    def check(self) -> None:
        params.positive(
            self,
            "footprint_radius_m",
            "wheel_radius_m",
            "wheel_separation_m",
            "laser_beams",
            "laser_rate_hz",
            "camera_f_px",
            "camera_rate_hz",
            "max_linear_mps",
            "max_angular_radps",
            "depth_range_min_m",
        )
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
