"""The leave rules (docs/design.md#profiles): when a spiral state hands the base back to an
IBVS one, beyond the thesis' 2→3 (the head lined up with the base, the tag in view). Pure, no
I/O; each is off at its thesis value.

- ``clear_exit_s``: no obstacle seen for this long: back to IBVS (:func:`leave_when_clear`).
- ``on_circle_after_s``: the turn to α* (state 1) held this long counts as on the circle
  (:func:`leave_the_turn`), where the leave rules of state 2 apply.
- ``leave_aligned_deg``, ``leave_lookahead_m``, ``leave_near_m``: on the circle, leave for the
  goal pose when the base heads at it through a clear corridor, or passes near it
  (:func:`leave_towards_goal`); the pose approach then drives there.
- ``loop_radius_m``, ``loop_progress_m``, ``loop_hold_s``: a leave where the robot left before,
  no nearer the goal, is a loop; then a leave needs progress (:func:`leave_with_progress`).
- ``stuck_window_s``, ``stuck_radius_m``, ``stuck_clear_m``: on the circle for this long in a
  small disc with no obstacle at its middle is circling nothing: leave (:func:`stuck_on_circle`).
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from common.odometry import Odometry, advance_pose, base_motion
from common.robot import Robot
from services.mixer.approach import GoalEstimate
from services.mixer.guard import corridor_clear
from services.mixer.model import (
    SPIRAL_STATES,
    CircleTrack,
    LeaveMemory,
    MixerInputs,
    MixerParams,
    MixerState,
)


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


def position_at_goal(goal_pose: GoalEstimate) -> tuple[float, float]:
    """The robot's position (m) in the frame of the goal pose, which is given in the robot's."""
    x, y, heading = goal_pose.pose
    c, s = math.cos(heading), math.sin(heading)
    return -c * x - s * y, s * x - c * y


def leave_with_progress(
    memory: LeaveMemory, goal_pose: GoalEstimate | None, t_s: float, params: MixerParams
) -> tuple[bool, LeaveMemory]:
    """(whether a due leave of the circle may go ahead, the memory after it), Bug2's leave
    rule after a loop (Lumelsky and Stepanov 1987: leave the boundary only nearer the goal than
    where it was met). A leave within ``loop_radius_m`` of an earlier one and no more than
    ``loop_progress_m`` nearer the goal than it is a loop: IBVS drives back into the obstacle,
    the spiral takes the robot round to the same place, and again (a room of seed 61 left at
    the same spot nine times, 0.01 m nearer each time). From then on a leave needs the goal
    distance that earlier leave had less ``loop_progress_m``, and until then the robot stays
    on the circle, going on round the obstacle; within ``leave_near_m`` of the goal it may
    always leave. The need lapses after ``loop_hold_s`` (a circle round one small obstacle
    never comes nearer), with the leaves before it forgotten."""
    if goal_pose is None:
        return True, memory
    if memory.since_s is not None and t_s - memory.since_s >= params.loop_hold_s:
        memory = LeaveMemory()
    here = position_at_goal(goal_pose)
    distance = math.hypot(*here)
    if distance < params.leave_near_m:
        return True, memory
    needs = math.inf if memory.needs_m is None else memory.needs_m
    for point in memory.points:
        beat = math.hypot(*point) - params.loop_progress_m
        if math.dist(point, here) < params.loop_radius_m and distance > beat:
            needs = min(needs, beat)
    if distance >= needs:
        since = t_s if memory.since_s is None else memory.since_s
        return False, replace(memory, needs_m=needs, since_s=since)
    points = (*memory.points, here)[-params.loop_leaves_kept :]
    return True, replace(memory, points=points)


def track_circle(
    track: CircleTrack,
    machine: int,
    odometry: Odometry | None,
    t_s: float,
    params: MixerParams,
    robot: Robot,
) -> CircleTrack:
    """The path on the circle after this tick: begun afresh whenever the robot is not on it
    (state 2), carried by the wheels' motion, sampled every ``stuck_sample_s`` and kept over
    the last ``stuck_window_s``."""
    if machine != 2 or odometry is None:
        return CircleTrack()
    pose = track.pose
    if track.odometry is not None:
        pose = advance_pose(pose, *base_motion(track.odometry, odometry, robot))
    samples = track.samples
    if not samples or t_s - samples[-1][0] >= params.stuck_sample_s:
        samples = (*samples, (t_s, pose[0], pose[1]))
        start = 0
        while t_s - samples[start][0] > params.stuck_window_s:
            start += 1
        samples = samples[start:]
    return CircleTrack(pose, odometry, samples)


def stuck_on_circle(
    track: CircleTrack, points: np.ndarray, t_s: float, params: MixerParams
) -> bool:
    """Whether the robot circles nothing: on the circle for ``stuck_window_s``, every position
    over it within ``stuck_radius_m`` of their mean, and no laser return (``points``, the
    robot frame) within ``stuck_clear_m`` of that mean. A circle round an obstacle at d*
    within that radius has the obstacle at its middle; where the middle is free, the spiral
    centre hops between obstacles either side of the robot (a room of seed 101 circled in place
    for 140 s between a chair and a table) and no leave rule acts, as none sees a way out."""
    if not track.samples or t_s - track.samples[0][0] < params.stuck_window_s:
        return False
    path = np.array([sample[1:] for sample in track.samples])
    middle = path.mean(axis=0)
    if np.sqrt(((path - middle) ** 2).sum(axis=1)).max() >= params.stuck_radius_m:
        return False
    x, y, heading = track.pose
    c, s = math.cos(heading), math.sin(heading)
    px = x + c * points[:, 0] - s * points[:, 1] - middle[0]  # the returns in the path's frame
    py = y + s * points[:, 0] + c * points[:, 1] - middle[1]
    return bool(np.all(px * px + py * py >= params.stuck_clear_m**2))
