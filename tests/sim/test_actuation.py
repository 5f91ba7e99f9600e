"""Hostile but valid commands (issue 13, item 2): a cmd_vel of 1e9 m/s or a head target past
the joint limit is clamped to the robot's limits, and the clamp is said (for the sim's log and
its info), never silently applied."""

from __future__ import annotations

import math

from common.robot import load_robot
from sim_bridge.actuation import BaseDrive, HeadDrive

ROBOT = load_robot()


def test_a_cmd_vel_past_the_limits_is_clamped_and_said() -> None:
    base = BaseDrive(ROBOT)
    said = base.command(1e9, -1e9, 0.0)
    assert base.target(0.0) == (ROBOT.max_linear_mps, -ROBOT.max_angular_radps)
    assert said == (
        f"v 1e+09 -> {ROBOT.max_linear_mps:g} m/s, ω -1e+09 -> {-ROBOT.max_angular_radps:g} rad/s"
    )


def test_a_cmd_vel_within_the_limits_says_nothing() -> None:
    base = BaseDrive(ROBOT)
    assert base.command(ROBOT.max_linear_mps, 0.1, 0.0) is None
    assert base.target(0.0) == (ROBOT.max_linear_mps, 0.1)


def test_a_head_target_past_the_joint_limit_is_clamped_and_said() -> None:
    head = HeadDrive(ROBOT, 0.0)
    said = head.command(10.0)
    assert head.target_rad == ROBOT.head_pan_limit_rad
    assert said == f"pan 10 -> {ROBOT.head_pan_limit_rad:g} rad"
    assert head.command(-ROBOT.head_pan_limit_rad / 2) is None
    assert math.isclose(head.target_rad, -ROBOT.head_pan_limit_rad / 2)


def test_a_command_goes_stale_after_the_timeout_from_its_stamp() -> None:
    base = BaseDrive(ROBOT)
    assert base.stale(0.0)  # none yet
    base.command(0.3, 0.0, 1.0)
    assert not base.stale(1.0 + ROBOT.cmd_vel_timeout_s)
    assert base.stale(1.0 + ROBOT.cmd_vel_timeout_s + 0.01)
    assert base.target(1.0 + ROBOT.cmd_vel_timeout_s + 0.01) == (0.0, 0.0)
