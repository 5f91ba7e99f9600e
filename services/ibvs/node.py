"""ibvs: NS/ibvs/vf and NS/joint_states → NS/ibvs/cmd ([v, ω, ω_p], eq. 8, App. E), stamped
with the features' stamp; NaN when the features are NaN (the tag is not seen)."""

from __future__ import annotations

import argparse
import math
import sys

import numpy as np

from common.goal import load_target
from common.lockstep import EVERY_TICK, IMAGE, on_image
from common.messages import Float32MultiArray, JointState
from common.node import Node, Service, add_target_arg, run_service
from common.robot import load_robot
from services.ibvs.law import PARAMS_FILE, IbvsParams, ibvs_command

NO_COMMAND = [math.nan] * 3


def build(node: Node, params: IbvsParams, args: argparse.Namespace) -> None:
    robot = load_robot()
    target = load_target(args.target)
    s_star = target.reference_features(robot)
    cmd_out = node.publisher("ibvs_cmd")
    head = {"pan": 0.0}
    latest: list[Float32MultiArray] = []

    def on_joints(msg: JointState) -> None:
        head["pan"] = msg.position_of(robot.head_pan_joint)

    def store(msg: Float32MultiArray) -> None:
        latest[:] = [msg]

    def control() -> None:
        vf = latest[0]
        s = np.asarray(vf.data)
        if not np.all(np.isfinite(s)):
            cmd_out.put(Float32MultiArray(vf.header, NO_COMMAND))
            return
        q_dot = ibvs_command(s, s_star, head["pan"], robot.head_delta_m, params, target.size)
        cmd_out.put(Float32MultiArray(vf.header, q_dot.tolist()))

    def new_episode() -> None:
        """The sim restarted: forget the features and the head's angle."""
        head["pan"] = 0.0
        latest.clear()

    node.on_new_episode(new_episode)
    node.on("joint_states", on_joints)
    node.on("vf", store)
    node.trigger(
        control, topics=["vf"], when=on_image, needs={"vf": IMAGE, "joint_states": EVERY_TICK}
    )


SERVICE = Service("ibvs", __doc__, IbvsParams, PARAMS_FILE, build, add_target_arg)


def main(argv: list[str] | None = None) -> int:
    return run_service(SERVICE, argv)


if __name__ == "__main__":
    sys.exit(main())
