"""The goal: the target tag and where the robot should stand in front of it
(``[target]``, docs/scenarios.md#target; docs/design.md#goal). The controllers read only this
table of a scenario file, never its obstacles; from it they compute s*, the tag's image seen
from the goal pose."""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from common.camera import goal_camera_pose, reference_features
from common.robot import Robot
from common.scenario_file import ScenarioError, Table


@dataclass(frozen=True)
class Target:
    """The tag: centre ``position`` (m, world), the direction its printed face looks to
    (``yaw_deg``), the outer side of its black border (``size``, m), its tag36h11 ``id``, and
    the camera-to-tag distance at the goal (``standoff``, m)."""

    position: tuple[float, float, float]
    yaw_deg: float
    size: float
    id: int
    standoff: float

    @property
    def yaw_rad(self) -> float:
        return math.radians(self.yaw_deg)

    def reference_features(self, robot: Robot) -> np.ndarray:
        """s* for ``robot``'s camera (docs/design.md#goal: computed, not typed in)."""
        return reference_features(
            np.array(self.position),
            self.yaw_rad,
            self.size,
            self.standoff,
            robot.camera_z_m,
            robot.camera_f_px,
            robot.camera_cx_px,
            robot.camera_cy_px,
        )

    def goal_camera_pose(self, robot: Robot) -> np.ndarray:
        return goal_camera_pose(
            np.array(self.position), self.yaw_rad, self.standoff, robot.camera_z_m
        )

    def goal_base_pose(self, robot: Robot) -> tuple[float, float, float]:
        """The base pose (x, y, yaw) at the goal with the head straight: Δ behind the camera."""
        x, y, _, heading = self.goal_camera_pose(robot)
        return (
            x - robot.head_delta_m * math.cos(heading),
            y - robot.head_delta_m * math.sin(heading),
            heading,
        )


TAG_IDS = 587  # ids of the tag36h11 dictionary (cv2.aruco's DICT_APRILTAG_36h11)


def parse_target(t: Table) -> Target:
    """A :class:`Target` from a scenario's ``[target]`` table, every field checked."""
    target = Target(
        position=t.vector("position", 3),
        yaw_deg=t.number("yaw_deg"),
        size=t.number("size", positive=True),
        id=t.integer("id", 0, TAG_IDS - 1),
        standoff=t.number("standoff", positive=True),
    )
    t.finish()
    return target


def load_target(path: str | Path) -> Target:
    """The ``[target]`` table of the scenario file at ``path`` (nothing else of it is read)."""
    source = str(path)
    try:
        data = tomllib.loads(Path(path).read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ScenarioError(source, "", "file not found") from None
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(source, "", f"not valid TOML ({exc})") from None
    return parse_target(Table(source, "", data).table("target"))
