"""The spiral-entry rules (docs/design.md#profiles): when an IBVS state goes (back) to the
spiral, beyond the thesis' criteria. Pure, no I/O; each is off at its thesis value.

- ``prediction_max_enter_m``: distance prediction enters only this near (it fires 2-3 m away).
- ``ibvs_safety_m``, ``ibvs_min_distance_m``: an IBVS state, 3 included, goes back to the
  spiral for an obstacle closing in (:func:`obstacle_closing`).
- ``spiral_only_before_goal``, ``way_half_width_m``: no entry for an obstacle out of the way to
  the goal pose (:func:`out_of_the_way`).
- ``spiral_needs_forward``: no entry while IBVS drives no forward motion (:func:`stands_still`).
"""

from __future__ import annotations

import math

from common.robot import Robot
from services.mixer.approach import GoalEstimate
from services.mixer.criteria import predicted_center
from services.mixer.guard import in_corridor, way_clear
from services.mixer.model import MixerInputs, MixerParams


def near_enough(d: float, params: MixerParams) -> bool:
    """Whether the criterion's own 0→1 may fire on O_s at ``d``: always for the fixed
    criterion (its δ_Obs is its nearness), within ``prediction_max_enter_m`` for prediction."""
    return params.criterion == "fixed" or (math.isfinite(d) and d < params.prediction_max_enter_m)


def obstacle_closing(
    inputs: MixerInputs, ibvs_cmd: tuple[float, float, float], params: MixerParams, robot: Robot
) -> bool:
    """O_s in the corridor ahead nearer than ``ibvs_safety_m``, or brought nearer than
    ``ibvs_min_distance_m`` by the IBVS command within the prediction horizon (off when
    ``ibvs_safety_m`` is 0). The laser sees an obstacle 10 cm above the floor only: a sphere
    or an overhang is wider than it looks, so an IBVS state must not brush past what it
    sees; but passing it at a safe distance is no reason to circle it again."""
    d, theta = inputs.center
    if params.ibvs_safety_m <= 0 or not math.isfinite(d):
        return False
    half_width = robot.footprint_radius_m + params.corridor_margin_m
    if in_corridor(d, theta, half_width, params.ibvs_safety_m):
        return True
    x0, y0 = d * math.cos(theta), d * math.sin(theta)
    x1, y1 = predicted_center(x0, y0, ibvs_cmd[0], ibvs_cmd[1], params.prediction_horizon_s)
    return math.hypot(x1, y1) < min(d, params.ibvs_min_distance_m)


def out_of_the_way(
    inputs: MixerInputs, goal_pose: GoalEstimate | None, params: MixerParams
) -> bool:
    """Whether no obstacle stands between the robot and the goal pose, so that an IBVS state
    has no reason to go round one (``spiral_only_before_goal``): O_s no nearer than the goal,
    or no laser return on the straight way to it, ``way_half_width_m`` either side. Without
    it, by a goal 0.5-1 m from an obstacle IBVS brought the robot near, the spiral took it
    round the whole cluster back to the same place, and again (6 of the 100 rooms' failures),
    and an obstacle passed well aside sent the robot round it until the tag was lost (1).
    That width is over half the widest table: the laser sees only a table's legs, and a way
    between two of them may run under its top. The guard stays the last resort."""
    d = inputs.center[0]
    if not params.spiral_only_before_goal or goal_pose is None or not math.isfinite(d):
        return False
    x, y, _ = goal_pose.pose
    if d >= math.hypot(x, y):
        return True
    return params.way_half_width_m > 0 and way_clear(inputs.points, (x, y), params.way_half_width_m)


def stands_still(ibvs_cmd: tuple[float, float, float], params: MixerParams) -> bool:
    """Whether IBVS drives no forward motion, when ``spiral_needs_forward``: then no obstacle
    comes nearer, though the rounding of a pure turn can make the prediction criterion say so;
    the search's turn in place entered the spiral each time it faced the obstacle (2 rooms)."""
    return params.spiral_needs_forward and ibvs_cmd[0] <= 0
