"""One mixer tick, ``(state, inputs) -> (state, output)``: the thesis' state machine
(:mod:`services.mixer.criteria`) with the default profile's behaviours composed around it. No
I/O. This is the one place where the behaviours are put together and their order decided
(docs/design.md#mixer-behaviours); each lives in its own unit, and the profiles select them by
their parameters (:data:`BEHAVIOURS`): the ``thesis`` profile selects none, and then a tick
is the thesis' laws alone.

A tick, in order:

1. arrival (every corner within ``arrive_px`` for ``arrive_hold_s``) and the lost target
   (``lost_timeout_s``, or ``search_timeout_s`` with ``search``); the IBVS command to act on
   (the seed's last one, or with ``fresh_features`` this tick's only); a stale input, an
   arrival or a lost target stops the robot here;
2. the goal pose's estimate (``pose_approach``);
3. the transition of Figs. 14-15, with the spiral-entry rules hooked in (``spiral_entry_*``),
   then the leave rules (``leave_when_clear``, ``leave_the_turn``, ``leave_towards_goal``),
   then ``leave_with_progress``, which may hold back any leave of the circle after a loop, and
   last ``leave_when_stuck``, which it may not: a circle that goes round nothing is no loop;
4. the state's controller's command (the head's stop passed to the base with
   ``head_limit_to_base``; the head's target integrated on its own command with
   ``head_integrates_command``), replaced by the pose approach's while its leg runs, and the
   head's (and maybe the base's) by the search's while the tag is out of view;
5. the limits (``limit_commands``), then the guard (``guard``) on what the base gets: the
   guard is last so that nothing after it can undo its stop.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, replace

from common.robot import Robot
from common.topics import MODE_SPIRAL
from services.mixer.approach import GoalEstimate, update_goal
from services.mixer.criteria import (
    arrival_since,
    corner_error_px,
    has_arrived,
    next_state,
    seed_ibvs_command,
    valid_command,
)
from services.mixer.entry import near_enough, obstacle_closing, out_of_the_way, stands_still
from services.mixer.fresh_features import fresh_ibvs_command
from services.mixer.gap import find_gap_way, gap_command, held, remembered, taken, trailed
from services.mixer.guard import guarded
from services.mixer.leave import (
    leave_the_turn,
    leave_towards_goal,
    leave_when_clear,
    leave_with_progress,
    stuck_on_circle,
    track_circle,
)
from services.mixer.limits import base_turns_for_head, head_origin, limited
from services.mixer.model import (
    NO_CENTRE,
    SPIRAL_STATES,
    GapHold,
    Goal,
    MixerInputs,
    MixerOutput,
    MixerParams,
    MixerState,
    mode_of,
)
from services.mixer.pose_approach import driving_command, head_on_tag, pose_approach
from services.mixer.search import search_command
from services.mixer.tracking import update_estimate


@dataclass(frozen=True)
class Behaviour:
    """A remedy of the default profile: its name, its unit (a module of services/mixer), and
    the parameters that select it (``selected``). ``needs_robot``: it needs the robot's
    geometry or limits, so a step without a robot runs without it."""

    name: str
    unit: str
    selected: Callable[[MixerParams], bool]
    needs_robot: bool = True


BEHAVIOURS = (  # in the order a tick applies them
    Behaviour("fresh_features", "fresh_features", lambda p: p.fresh_features_only, False),
    Behaviour("search", "search", lambda p: p.track_lost_tag),
    Behaviour(
        "spiral_entry_near", "entry", lambda p: math.isfinite(p.prediction_max_enter_m), False
    ),
    Behaviour("spiral_entry_closing", "entry", lambda p: p.ibvs_safety_m > 0),
    Behaviour("spiral_entry_way", "entry", lambda p: p.spiral_only_before_goal),
    Behaviour("spiral_entry_forward", "entry", lambda p: p.spiral_needs_forward, False),
    Behaviour("take_the_gap", "gap", lambda p: p.take_the_gap),
    Behaviour("leave_when_clear", "leave", lambda p: p.clear_exit_s > 0, False),
    Behaviour("leave_the_turn", "leave", lambda p: p.on_circle_after_s > 0, False),
    Behaviour(
        "leave_towards_goal",
        "leave",
        lambda p: p.pose_approach and (p.leave_near_m > 0 or p.leave_aligned_deg > 0),
    ),
    Behaviour("leave_with_progress", "leave", lambda p: p.pose_approach and p.loop_radius_m > 0),
    Behaviour("leave_when_stuck", "leave", lambda p: p.stuck_window_s > 0),
    Behaviour("pose_approach", "pose_approach", lambda p: p.pose_approach),
    Behaviour("head_limit_to_base", "limits", lambda p: p.head_limit_to_base),
    Behaviour("head_integrates_command", "limits", lambda p: p.head_integrates_command, False),
    Behaviour("limit_commands", "limits", lambda p: p.limit_commands),
    Behaviour("guard", "guard", lambda p: p.guard),
)


def active_behaviours(params: MixerParams, robot: Robot | None) -> tuple[str, ...]:
    """The names of the behaviours ``params`` select that can run (with or without a robot),
    in the order a tick applies them."""
    return tuple(
        b.name
        for b in BEHAVIOURS
        if b.selected(params) and (robot is not None or not b.needs_robot)
    )


def transition(
    state: int,
    inputs: MixerInputs,
    ibvs_cmd: tuple[float, float, float],
    params: MixerParams,
    goal: Goal,
    robot: Robot | None = None,
    goal_pose: GoalEstimate | None = None,
    on: tuple[str, ...] | None = None,
    through_gap: Callable[[], bool] | None = None,
) -> int:
    """The transition of Figs. 14-15 (:func:`services.mixer.criteria.next_state`) with the
    spiral-entry rules and ``fresh_features``' 2→3 that ``params`` select: an IBVS state also
    goes back to the spiral for an obstacle closing in (with a ``robot``); prediction enters
    only near; an entry is refused while IBVS drives no forward motion, or (with a
    ``goal_pose``) for an obstacle out of the way to the goal, or when ``through_gap`` (asked
    last, as it searches the scan) says a gap is the way. ``on``: the active behaviours,
    when the caller has them already (a tick computes them once)."""
    if on is None:
        on = active_behaviours(params, robot)

    def refused() -> bool:
        return (
            ("spiral_entry_forward" in on and stands_still(ibvs_cmd, params))
            or ("spiral_entry_way" in on and out_of_the_way(inputs, goal_pose, params))
            or (through_gap is not None and through_gap())
        )

    closing = (
        state in (0, 3)
        and "spiral_entry_closing" in on
        and obstacle_closing(inputs, ibvs_cmd, params, robot)
    )
    return next_state(
        state,
        inputs,
        ibvs_cmd,
        params,
        goal,
        closing=closing,
        may_enter="spiral_entry_near" not in on or near_enough(inputs.center[0], params),
        refused=refused,
        needs_tag="fresh_features" in on,
    )


def step(
    state: MixerState,
    inputs: MixerInputs,
    params: MixerParams,
    goal: Goal,
    robot: Robot | None = None,
) -> tuple[MixerState, MixerOutput]:
    """One mixer tick (the module's docstring gives the order). Without a ``robot`` (its
    limits and geometry) only the behaviours that need neither apply. A centre that is not a
    finite point is no obstacle (the decoder refuses one; no law can take it)."""
    if not all(math.isfinite(c) for c in inputs.center):
        inputs = replace(inputs, center=NO_CENTRE)
    on = active_behaviours(params, robot)
    features = inputs.features if inputs.tag_visible else None
    last_seen = state.last_seen_s if state.last_seen_s is not None else inputs.t_s
    if inputs.tag_visible:
        last_seen = inputs.t_s
    error_px = corner_error_px(features, goal.s_star, goal.f_px)
    arrive_since = arrival_since(state.arrive_since_s, inputs.t_s, error_px, params)
    arrived = has_arrived(state.arrived, arrive_since, inputs.t_s, params)
    lost_for = inputs.t_s - last_seen
    searching = "search" in on
    timeout = params.search_timeout_s if searching else params.lost_timeout_s
    lost = state.target_lost or (not arrived and lost_for >= timeout)
    if "fresh_features" in on:
        ibvs = fresh_ibvs_command(inputs)
    else:
        ibvs = seed_ibvs_command(inputs.ibvs_cmd, state.last_ibvs)
    tag = state.tag
    if robot is not None and inputs.odometry is not None:
        tag = update_estimate(
            state.tag,
            inputs.t_s,
            inputs.odometry,
            features,
            inputs.head_pan,
            goal.tag_size_m,
            robot,
        )
    new = replace(
        state,
        last_ibvs=ibvs or state.last_ibvs,
        last_seen_s=last_seen,
        arrive_since_s=arrive_since,
        arrived=arrived,
        target_lost=lost,
        tag=tag,
        head_command=inputs.head_pan,  # holding still: where the head is
        last_tick_s=inputs.t_s,
    )
    if inputs.stale or arrived or lost:
        return new, _stopped(state, inputs, arrived, lost, error_px)
    goal_pose = state.goal_pose
    if "pose_approach" in on and inputs.odometry is not None:
        goal_pose = update_goal(
            goal_pose,
            inputs.odometry,
            features,
            inputs.head_pan,
            goal.tag_size_m,
            goal.standoff_m,
            robot,
        )
    gap, through_gap = held_gap(state, inputs, goal_pose, params, robot, on)
    machine = transition(
        state.state,
        inputs,
        judged_command(state, ibvs, goal_pose, gap[0], params),
        params,
        goal,
        robot,
        goal_pose,
        on,
        through_gap,
    )
    hold = gap[0] if machine not in SPIRAL_STATES else gap[0].without_way()
    clear_since = turn_since = None
    if "leave_when_clear" in on:
        machine, clear_since = leave_when_clear(machine, state, inputs, params)
    if "leave_the_turn" in on:
        machine, turn_since = leave_the_turn(machine, state, inputs, params)
    leaving = (
        machine == 2
        and "leave_towards_goal" in on
        and leave_towards_goal(inputs, goal_pose, params, robot)
    )
    machine = 3 if leaving else machine
    leaves = state.leaves
    if "leave_with_progress" in on and state.state == 2 and machine == 3:
        may_leave, leaves = leave_with_progress(leaves, goal_pose, inputs.t_s, params)
        machine = machine if may_leave else 2
        leaving = leaving and may_leave
    circle = state.circle
    if "leave_when_stuck" in on:
        if machine == 2 and stuck_on_circle(circle, inputs.points, inputs.t_s, params):
            machine, leaving = 3, True
        circle = track_circle(circle, machine, inputs.odometry, inputs.t_s, params, robot)
    pinned_since, approaching, turning, approach = None, False, False, None
    if "pose_approach" in on:
        pinned_since, approaching, turning, approach = pose_approach(
            state, inputs, features, tag, goal_pose, machine, leaving, params, robot
        )
    new = replace(
        new,
        state=machine,
        clear_since_s=clear_since,
        turn_since_s=turn_since,
        pinned_since_s=pinned_since,
        goal_pose=goal_pose,
        approaching=approaching,
        turning_in_place=turning,
        leaves=leaves,
        circle=circle,
    )
    mode = mode_of(machine)
    if mode == MODE_SPIRAL:
        v, omega, omega_p = (
            (float(c) for c in inputs.spiral_cmd)
            if valid_command(inputs.spiral_cmd)
            else (0.0, 0.0, 0.0)
        )
    elif ibvs is not None:
        v, omega, omega_p = ibvs
        if "head_limit_to_base" in on:
            omega, omega_p = base_turns_for_head(omega, omega_p, inputs.head_pan, robot)
    else:
        v, omega, omega_p = 0.0, 0.0, 0.0  # no fresh features: IBVS has nothing to say
    dt = inputs.dt_s if inputs.dt_s is not None else params.period_s
    head_from, head_dt = inputs.head_pan, dt
    if "head_integrates_command" in on:
        head_from, head_dt = head_origin(state, inputs, dt, params)
    head_target = head_from + omega_p * head_dt  # App. F: θ_p += ω_p/hz
    if hold.way is not None:
        approach = (*gap_command(hold, params), head_on_tag(tag, inputs, robot))
    if approach is not None:
        v, omega, head_target = approach
    in_search = searching and features is None and approach is None
    if in_search:
        head_target, turn = search_command(inputs, tag, lost_for, machine, params, robot)
        if turn is not None:
            v, omega = 0.0, turn
    if "limit_commands" in on:
        v, omega, head_target = limited(v, omega, head_target, head_from, head_dt, robot)
    guard_stopped, reversed_m = False, state.reversed_m
    if "guard" in on:
        v, guard_stopped, reversed_m = guarded(
            v, omega, inputs.points, state.reversed_m, dt, params, robot
        )
    new = replace(new, head_command=head_target, reversed_m=reversed_m, gap=hold)
    entered = machine in SPIRAL_STATES and state.state not in SPIRAL_STATES
    out = MixerOutput(
        v,
        omega,
        head_target,
        machine,
        mode,
        False,
        False,
        error_px,
        entered,
        in_search,
        guard_stopped,
        through_gap=hold.way is not None,
    )
    return new, out


def judged_command(
    state: MixerState,
    ibvs: tuple[float, float, float] | None,
    goal_pose: GoalEstimate | None,
    hold: GapHold,
    params: MixerParams,
) -> tuple[float, float, float]:
    """The IBVS state's command the transitions judge: the one the gap's way sends while a
    way is held (``take_the_gap``), else :func:`driving_command`'s."""
    if hold.way is not None:
        return (*gap_command(hold, params), 0.0)
    return driving_command(state, ibvs, goal_pose, params)


def held_gap(
    state: MixerState,
    inputs: MixerInputs,
    goal_pose: GoalEstimate | None,
    params: MixerParams,
    robot: Robot | None,
    on: tuple[str, ...],
) -> tuple[list[GapHold], Callable[[], bool] | None]:
    """``take_the_gap``'s part of a tick: the way held (:func:`services.mixer.gap.held`), in
    a one-element list, and the question the transition asks when an entry is due
    (:func:`transition`): a way held, or, with none, one the scan shows (searched only then),
    which it puts in the list."""
    if "take_the_gap" not in on or inputs.odometry is None:
        return [GapHold(given_up_at=state.gap.given_up_at)], None
    memory = remembered(state.gap.given_up_at, inputs.odometry, params, robot)
    trail = trailed(state.gap.trail, inputs.odometry, params, robot)
    now = replace(state.gap, given_up_at=memory, trail=trail)
    if goal_pose is None:
        return [now.without_way()], None  # no way without a goal
    goal_xy = goal_pose.pose[:2]
    hold = now.without_way()
    if state.state not in SPIRAL_STATES:
        hold = held(
            now,
            inputs.t_s,
            inputs.points,
            inputs.odometry,
            goal_xy,
            params,
            robot,
            inputs.laser,
        )
    gap = [hold]

    def through_gap() -> bool:
        if gap[0].way is None and gap[0].phase != "given_up":
            avoid = gap[0].given_up_at
            way = find_gap_way(inputs.points, goal_xy, inputs.odometry, params, robot, avoid)
            gap[0] = taken(way, inputs.t_s, inputs.laser, inputs.odometry, avoid, gap[0].trail)
        return gap[0].way is not None

    return gap, through_gap


def _stopped(
    state: MixerState, inputs: MixerInputs, arrived: bool, lost: bool, error_px: float
) -> MixerOutput:
    """A tick's stop: zero velocity, the head held where it is, the state unchanged; for a
    stale input (its stage died) unless the robot has arrived or lost the target already."""
    return MixerOutput(
        0.0,
        0.0,
        inputs.head_pan,
        state.state,
        mode_of(state.state),
        arrived,
        lost,
        error_px,
        False,
        stale=inputs.stale and not (arrived or lost),
    )
