"""spiral: NS/spiral/center, NS/ibvs/vf, NS/joint_states and NS/mix/mode → NS/spiral/cmd
([v, ω, ω_p]: the spiral law for the base, the head law for the pan; App. D), stamped with the
centre's stamp. The law latches d(0) and its parameters when the mixer leaves IBVS mode."""

from __future__ import annotations

import argparse
import math
import sys
from dataclasses import dataclass

import numpy as np

from common.camera import depth_from_tag
from common.goal import load_target
from common.lockstep import every_tick, on_image, on_scan, previous_tick
from common.messages import Float32MultiArray, Int32, JointState
from common.node import Node, Service, run_service
from common.robot import Robot, load_robot
from services.mixer.criteria import MODE_IBVS
from services.spiral.law import (
    PARAMS_FILE,
    SpiralLatch,
    SpiralParams,
    head_omega,
    latch,
    mean_column,
    spiral_omega,
)


@dataclass
class SpiralInputs:
    """The latest of each input: O_s (d, θ), Y0 (None without valid features), θ_p, mode."""

    d: float = math.nan
    theta: float = math.nan
    y0: float | None = None
    depth_m: float | None = None  # the tag's, from its size; None: the fixed head_depth_m
    head_pan: float = 0.0
    mode: int = MODE_IBVS
    law: SpiralLatch | None = None


def spiral_command(
    inputs: SpiralInputs, params: SpiralParams, robot: Robot
) -> tuple[float, float, float]:
    """(v, ω, ω_p); zero with no obstacle, as the seed."""
    if not math.isfinite(inputs.d) or inputs.law is None:
        return 0.0, 0.0, 0.0
    omega = spiral_omega(inputs.d, inputs.theta, inputs.law)
    if params.limit_omega:
        omega = float(np.clip(omega, -robot.max_angular_radps, robot.max_angular_radps))
    omega_p = 0.0
    if inputs.y0 is not None:
        depth = inputs.depth_m if inputs.depth_m is not None else params.head_depth_m
        omega_p = head_omega(
            inputs.y0,
            inputs.head_pan,
            inputs.law.v,
            omega,
            params.lambda_head,
            robot.head_delta_m,
            depth,
        )
    return inputs.law.v, omega, omega_p


def target_side(inputs: SpiralInputs) -> float:
    """+1 when the tag is to the robot's left, -1 to its right (its bearing θ_p + atan(Y0))."""
    bearing = inputs.head_pan + (math.atan(inputs.y0) if inputs.y0 is not None else 0.0)
    return 1.0 if bearing >= 0 else -1.0


def add_args(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--target",
        required=True,
        metavar="SCENARIO",
        help="scenario file whose [target] gives the tag's size",
    )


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
        if inputs.mode == MODE_IBVS and math.isfinite(inputs.d):
            inputs.law = latch(params, inputs.d, target_side(inputs))  # App. D: in IBVS mode only
        cmd_out.put(Float32MultiArray(stamp[0], list(spiral_command(inputs, params, robot))))

    node.on("spiral_center", on_center)
    node.on("vf", on_features)
    node.on("joint_states", on_joints)
    node.on("mix_mode", on_mode)
    node.trigger(
        control,
        topics=["spiral_center"],
        when=on_scan,
        needs={
            "spiral_center": on_scan,
            "vf": on_image,
            "joint_states": every_tick,
            "mix_mode": previous_tick,
        },
    )


SERVICE = Service("spiral", __doc__.split("\n")[0], SpiralParams, PARAMS_FILE, build, add_args)


def main(argv: list[str] | None = None) -> int:
    return run_service(SERVICE, argv)


if __name__ == "__main__":
    sys.exit(main())
