"""The pose approach behaviour (``pose_approach``, docs/design.md#profiles): when IBVS stalls
with the head pinned on its stop, or the circle is left for the goal, drive to the goal pose by
its position, then give the image back to IBVS. The law and the goal's estimate are
:mod:`services.mixer.approach`; this is when the leg runs and what it commands. Pure, no I/O.
"""

from __future__ import annotations

import math

import numpy as np

from common.robot import Robot
from services.mixer.approach import GoalEstimate, at_goal, posture_command
from services.mixer.limits import HEAD_LIMIT_MARGIN_RAD
from services.mixer.model import SPIRAL_STATES, MixerInputs, MixerParams, MixerState
from services.mixer.tracking import TagEstimate, pan_towards


def reach_m(state: MixerState, params: MixerParams) -> float:
    """How near the goal's position counts as on it: ``pose_handoff_m``, and once the base
    turns in place there, ``in_place_hysteresis`` times that, so that the estimate's jitter
    about the edge does not hand the base back to the polar law for a tick (whose α, the
    bearing of a point under the base, is noise: a spike of ω to its limit). Within it the
    base hands over as soon as it heads right, so it never stands still short of it."""
    scale = params.in_place_hysteresis if state.turning_in_place else 1.0
    return params.pose_handoff_m * scale


def driving_command(
    state: MixerState,
    ibvs: tuple[float, float, float] | None,
    goal_pose: GoalEstimate | None,
    params: MixerParams,
) -> tuple[float, float, float]:
    """The IBVS state's command that the transitions judge: the pose approach's while its leg
    runs, else IBVS's (zero without fresh features)."""
    if state.approaching and goal_pose is not None:
        return (*posture_command(goal_pose.pose, params.posture_gains, reach_m(state, params)), 0.0)
    return ibvs or (0.0, 0.0, 0.0)


def pose_approach(
    state: MixerState,
    inputs: MixerInputs,
    features: np.ndarray | None,
    tag: TagEstimate,
    goal_pose: GoalEstimate | None,
    machine: int,
    leaving: bool,
    params: MixerParams,
    robot: Robot,
) -> tuple[float | None, bool, bool, tuple[float, float, float] | None]:
    """(pinned since, approaching, turning in place, (v, ω, head target) or None). The leg
    starts when, in an IBVS state with the tag in view, the head has been on its stop for
    ``pose_approach_after_s``, or when the circle is left for the goal (``leaving``); it drives
    to the goal pose placed from the latest detection and carried by odometry since, the head
    on the tag's estimate, and gives the image back to IBVS within ``pose_handoff_m`` and
    ``pose_handoff_deg`` of it; on the goal's position it turns in place to its heading
    (:func:`reach_m`). A spiral state ends it."""
    if machine in SPIRAL_STATES or goal_pose is None or inputs.odometry is None:
        return None, False, False, None
    limit = robot.head_pan_limit_rad
    since = None
    if features is not None and abs(inputs.head_pan) >= limit - HEAD_LIMIT_MARGIN_RAD:
        since = inputs.t_s if state.pinned_since_s is None else state.pinned_since_s
    started = since is not None and inputs.t_s - since >= params.pose_approach_after_s
    if not (state.approaching or started or leaving):
        return since, False, False, None
    reach = reach_m(state, params)
    if at_goal(goal_pose.pose, reach, math.radians(params.pose_handoff_deg)):
        return None, False, False, None
    v, omega = posture_command(goal_pose.pose, params.posture_gains, reach)
    turning = math.hypot(*goal_pose.pose[:2]) < reach
    return since, True, turning, (v, omega, head_on_tag(tag, inputs, robot))


def head_on_tag(tag: TagEstimate, inputs: MixerInputs, robot: Robot) -> float:
    """The head's target while a leg drives the base by position: the tag's estimate, or
    where the head is without one."""
    if tag.point is None:
        return inputs.head_pan
    return pan_towards(tag.point, robot.head_delta_m, robot.head_pan_limit_rad)
