"""The leave rules (docs/design.md#profiles): when a spiral state hands the base back to an
IBVS one, beyond the thesis' 2→3 (the head lined up with the base, the tag in view). Pure, no
I/O; each is off at its thesis value.

- ``clear_exit_s``: no obstacle seen for this long: back to IBVS (:func:`leave_when_clear`).
- ``on_circle_after_s``: the turn to α* (state 1) held this long counts as on the circle
  (:func:`leave_the_turn`), where the leave rules of state 2 apply.
- ``leave_aligned_deg``, ``leave_lookahead_m``, ``leave_near_m``: on the circle, leave for the
  goal pose when the base heads at it through a clear corridor, or passes near it
  (:func:`leave_towards_goal`); the pose approach then drives there.
"""

from __future__ import annotations

import math

from common.robot import Robot
from services.mixer.approach import GoalEstimate
from services.mixer.guard import corridor_clear
from services.mixer.model import SPIRAL_STATES, MixerInputs, MixerParams, MixerState


def leave_when_clear(
    machine: int, state: MixerState, inputs: MixerInputs, params: MixerParams
) -> tuple[int, float | None]:
    """(state, since when no obstacle is seen): in a spiral state with no obstacle seen for
    ``clear_exit_s``, back to IBVS (state 0), instead of standing on the spiral's zero
    command."""
    if machine not in SPIRAL_STATES or math.isfinite(inputs.center[0]):
        return machine, None
    since = state.clear_since_s if state.clear_since_s is not None else inputs.t_s
    if inputs.t_s - since >= params.clear_exit_s:
        return 0, None
    return machine, since


def leave_the_turn(
    machine: int, state: MixerState, inputs: MixerInputs, params: MixerParams
) -> tuple[int, float | None]:
    """(state, since when in state 1): state 1 held for ``on_circle_after_s`` goes on to 2.
    The thesis' 1→2 waits for the centre's bearing |α| to reach |α*|; round an obstacle that
    moves as the robot does (another robot circling) it settles elsewhere, and the robot
    circles in state 1 for ever, where no leave rule applies. States 1 and 2 both drive the
    spiral's command: this changes what may end the circle, not the drive."""
    if machine != 1:
        return machine, None
    since = state.turn_since_s if state.turn_since_s is not None else inputs.t_s
    if inputs.t_s - since >= params.on_circle_after_s:
        return 2, None
    return machine, since


def leave_towards_goal(
    inputs: MixerInputs, goal_pose: GoalEstimate | None, params: MixerParams, robot: Robot
) -> bool:
    """On the circle (state 2), whether to leave for the goal pose: the base heads at the goal
    within ``leave_aligned_deg`` and the corridor to it (``leave_lookahead_m`` at most) holds
    no laser return. The thesis' 2→3 needs the head lined up with the base and the tag in view
    then: where the tag is seen edge-on from that heading it is never detected, and the robot
    goes round and round (7 of 100 rooms). It also leaves when the circle passes within
    ``leave_near_m`` of the goal, whatever the heading: a circle past the goal with the tag
    behind the head's reach went on round the whole cluster."""
    if goal_pose is None:
        return False
    x, y, _ = goal_pose.pose
    distance = math.hypot(x, y)
    if distance < params.leave_near_m:
        return True
    if params.leave_aligned_deg <= 0:
        return False
    if abs(math.atan2(y, x)) >= math.radians(params.leave_aligned_deg):
        return False
    length = min(distance, params.leave_lookahead_m)
    half_width = robot.footprint_radius_m + params.corridor_margin_m
    return corridor_clear(inputs.points, half_width, length)
