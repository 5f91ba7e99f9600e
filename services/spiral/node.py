"""spiral: NS/spiral/center, NS/ibvs/vf, NS/joint_states and NS/mix/mode → NS/spiral/cmd
([v, ω, ω_p]: the spiral law for the base, the head law for the pan; App. D), stamped with the
centre's stamp. The law latches d(0) and its parameters when the mixer leaves IBVS mode (or,
restarted mid-turn, at its first centre)."""

from __future__ import annotations

import argparse
import logging
import sys

import numpy as np

from common.camera import depth_from_tag
from common.goal import load_target
from common.lockstep import EVERY_TICK, SCAN, Need, on_scan
from common.messages import Clock, Float32MultiArray, Int32, JointState
from common.node import Node, Service, add_target_arg, restore_defaults, run_service
from common.robot import load_robot
from services.spiral.law import (
    PARAMS_FILE,
    SpiralInputs,
    SpiralParams,
    latched,
    mean_column,
    spiral_command,
)

log = logging.getLogger(__name__)


def _features_lag(clock: Clock) -> int:
    return clock.image_latency - clock.scan_latency


def _mode_lag(clock: Clock) -> int:
    return 1 - clock.scan_latency


# Lockstep: the mixer uses the command of the scan at tick s at tick s + scan_latency, so the
# law sees what the mixer sees then: the features of the images up to that tick less the image
# latency (none newer than the scan), and the mode the mixer had at the tick before.
FEATURES_AT_USE = Need("image", _features_lag)
MODE_AT_USE = Need(lag=_mode_lag)


def build(node: Node, params: SpiralParams, args: argparse.Namespace) -> None:
    robot = load_robot()
    target = load_target(args.target)
    cmd_out = node.publisher("spiral_cmd")
    inputs = SpiralInputs()
    stamp: list = [None]

    def on_center(msg: Float32MultiArray) -> None:
        inputs.d, inputs.theta = msg.data
        stamp[0] = msg.header

    def on_features(msg: Float32MultiArray) -> None:
        s = np.asarray(msg.data)
        if np.all(np.isfinite(s)):
            inputs.y0 = mean_column(s)
            if params.head_depth == "tag_size":
                inputs.depth_m = depth_from_tag(s, target.size)
        elif not params.hold_stale_features:
            inputs.y0 = None

    def on_joints(msg: JointState) -> None:
        inputs.head_pan = msg.position_of(robot.head_pan_joint)

    def on_mode(msg: Int32) -> None:
        inputs.mode = msg.data

    def control() -> None:
        inputs.law, mid_turn = latched(inputs, params)
        if mid_turn:
            log.warning(
                "in the mixer's spiral mode with no law latched: latched at d(0) = %.3f m", inputs.d
            )
        cmd_out.put(Float32MultiArray(stamp[0], list(spiral_command(inputs, params, robot))))

    def new_episode() -> None:
        """The sim restarted: forget the inputs and the latched law (d(0), its side)."""
        restore_defaults(inputs)
        stamp[0] = None

    node.on_new_episode(new_episode)
    node.on("spiral_center", on_center)
    node.on("vf", on_features)
    node.on("joint_states", on_joints)
    node.on("mix_mode", on_mode)
    node.trigger(
        control,
        topics=["spiral_center"],
        when=on_scan,
        needs={
            "spiral_center": SCAN,
            "vf": FEATURES_AT_USE,
            "joint_states": EVERY_TICK,
            "mix_mode": MODE_AT_USE,
        },
    )


SERVICE = Service("spiral", __doc__, SpiralParams, PARAMS_FILE, build, add_target_arg)


def main(argv: list[str] | None = None) -> int:
    return run_service(SERVICE, argv)


if __name__ == "__main__":
    sys.exit(main())
