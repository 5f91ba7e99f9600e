"""The mixer's state machine (thesis §3.2, App. F) as a pure step
``(state, inputs) -> (state, output)``, with both criteria and the arrival and target-lost
decisions of docs/design.md#mixer. No I/O.

States (Figs. 14-15): 0 IBVS, approaching; 1 spiral, entering the circle; 2 spiral, on the
circle until the head lines up with the base; 3 IBVS, leaving the obstacle. States 0 and 3 send
the IBVS command, 1 and 2 the spiral's.

The default profile adds the remedies of docs/design.md#profiles, each a parameter the thesis
profile turns
off: act on fresh features only; follow a lost tag with the head from the base's own motion,
then search for it; leave the spiral when no obstacle is left; enter it by prediction only when
near; go back to it when an obstacle comes ahead in an IBVS state, but enter it from an IBVS
state only for an obstacle in the way to the goal pose and only while driving forward; drive to
the goal pose when IBVS stalls with the head pinned, or when the circle heads at or passes by
the goal; keep every command within the robot's limits; and a last-resort guard, on the command
the base gets, against driving into what the laser sees and reversing far into what it cannot.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from functools import cached_property
from pathlib import Path
from typing import Annotated

import numpy as np

from common.camera import depth_from_tag, tag_features_problem
from common.odometry import Odometry
from common.params import (
    Degrees,
    NonNegative,
    OneOf,
    ParamError,
    Positive,
    Range,
)
from common.robot import Robot
from common.topics import MODE_IBVS, MODE_SPIRAL
from services.mixer.approach import (
    GoalEstimate,
    PostureGains,
    at_goal,
    posture_command,
    update_goal,
)
from services.mixer.guard import (
    corridor_clear,
    forward_blocked,
    in_corridor,
    reverse_speed_limit_mps,
    way_clear,
)
from services.mixer.tracking import TagEstimate, pan_towards, update_estimate

PARAMS_FILE = Path(__file__).with_name("params.toml")
CRITERIA = ("fixed", "prediction")
SPIRAL_STATES = (1, 2)
HEAD_LIMIT_MARGIN_RAD = math.radians(1.0)  # "at the limit": within this of the pan stop
MAX_TICK_GAP = 5  # the head command integrates at most this many ticks' worth at once
NO_CENTRE = (math.nan, math.nan)  # O_s when there is no obstacle


@dataclass(frozen=True)
class MixerParams:
    """See ``params.toml``."""

    criterion: Annotated[str, OneOf(CRITERIA)]
    rate_hz: Positive
    fixed_enter_m: Positive
    fixed_exit_m: Positive
    prediction_horizon_s: Positive
    prediction_cone_deg: Degrees
    prediction_exit_m: Positive
    on_spiral_tol_deg: Degrees
    head_aligned_tol_deg: Degrees
    arrive_px: Positive
    arrive_hold_s: NonNegative
    lost_timeout_s: Positive
    input_timeout_s: NonNegative
    fresh_features_only: bool
    track_lost_tag: bool
    search_after_s: NonNegative
    search_pan_speed_radps: Positive
    search_turn_radps: Positive
    search_timeout_s: Positive
    clear_exit_s: NonNegative
    prediction_max_enter_m: Positive
    ibvs_safety_m: NonNegative
    ibvs_min_distance_m: NonNegative
    head_limit_to_base: bool
    head_integrates_command: bool
    head_resync_deg: Degrees
    pose_approach: bool
    pose_approach_after_s: NonNegative
    pose_gain_rho: Positive
    pose_gain_alpha: Positive
    pose_gain_beta: Annotated[float, Range(lt=0)]
    pose_handoff_m: Positive
    pose_handoff_deg: Degrees
    in_place_hysteresis: Annotated[float, Range(ge=1.0)]
    leave_aligned_deg: Degrees
    leave_lookahead_m: NonNegative
    leave_near_m: NonNegative
    spiral_only_before_goal: bool
    way_half_width_m: NonNegative
    spiral_needs_forward: bool
    corridor_margin_m: NonNegative
    guard: bool
    guard_margin_m: NonNegative
    guard_latency_s: NonNegative
    guard_reverse_m: NonNegative
    limit_commands: bool

    def check(self) -> None:
        """What involves several parameters: the fixed criterion leaves the spiral farther
        than it enters it, and the posture law is stable."""
        if not self.fixed_exit_m > self.fixed_enter_m:
            raise ParamError(
                f"parameter 'fixed_exit_m': expected > fixed_enter_m = {self.fixed_enter_m!r} "
                f"(3→0 farther than 0→1), got {self.fixed_exit_m!r}"
            )
        self._check_posture_gains()

    def _check_posture_gains(self) -> None:
        """The posture law's local stability (:class:`PostureGains`): k_ρ > 0, k_β < 0 (their
        ranges), k_α > k_ρ; checked in every profile, so that turning the approach on never
        runs an unstable law."""
        if not self.pose_gain_alpha > self.pose_gain_rho:
            raise ParamError(
                f"parameter 'pose_gain_alpha': expected > pose_gain_rho = "
                f"{self.pose_gain_rho!r} (k_α > k_ρ), got {self.pose_gain_alpha!r}"
            )

    @property
    def period_s(self) -> float:
        return 1.0 / self.rate_hz

    @property
    def posture_gains(self) -> PostureGains:
        return PostureGains(self.pose_gain_rho, self.pose_gain_alpha, self.pose_gain_beta)


@dataclass(frozen=True)
class Goal:
    """What the mixer compares against: s* (8 features), the focal length to turn feature
    errors into pixels, the spiral's |α*| (rad) for the 1→2 transition, and the tag's size
    (m) to place it from its image."""

    s_star: np.ndarray
    f_px: float
    alpha_star_rad: float
    tag_size_m: float

    def __post_init__(self) -> None:
        problem = tag_features_problem(self.s_star)
        if problem is not None:
            raise ValueError(f"s* is no tag's image: {problem}")

    @cached_property
    def standoff_m(self) -> float:
        """The camera-to-tag distance at the goal, from s* (a tag's image: it has a depth)."""
        depth = depth_from_tag(self.s_star, self.tag_size_m)
        if depth is None:  # not reached: __post_init__ checks s*
            raise ValueError("s* is no tag's image")
        return depth


@dataclass(frozen=True)
class MixerInputs:
    """The latest of each input at a tick. ``ibvs_cmd`` is None (or NaN) when IBVS had no valid
    features; ``center`` is (d, θ) of O_s, NaN when there is no obstacle; ``head_pan`` the
    measured θ_p (rad); ``features`` the latest detection's s (None if never seen) and
    ``tag_visible`` whether the latest detection saw the tag; ``odometry`` the wheel angles;
    ``points`` the latest scan's returns in the robot frame (N, 2)."""

    t_s: float
    ibvs_cmd: np.ndarray | None
    spiral_cmd: np.ndarray | None
    center: tuple[float, float]
    n_obstacles: int
    head_pan: float
    features: np.ndarray | None
    tag_visible: bool
    odometry: Odometry | None = None
    points: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    dt_s: float | None = None  # until the next tick; None: 1/rate_hz
    stale: bool = False  # an input stopped coming (its stage died): stop


@dataclass(frozen=True)
class MixerState:
    state: int = 0
    last_ibvs: tuple[float, float, float] = (0.0, 0.0, 0.0)
    last_seen_s: float | None = None
    arrive_since_s: float | None = None
    clear_since_s: float | None = None
    arrived: bool = False
    target_lost: bool = False
    tag: TagEstimate = field(default_factory=TagEstimate)
    head_command: float | None = None  # the last head target sent (rad)
    last_tick_s: float | None = None
    pinned_since_s: float | None = None  # the head on its stop in an IBVS state since
    goal_pose: GoalEstimate | None = None  # where the base should end, from the tag
    approaching: bool = False  # on the pose approach's leg
    turning_in_place: bool = (
        False  # on its last part: on the goal's position, turning to its heading
    )
    reversed_m: float = 0.0  # commanded backwards beyond where the base last drove forward to


@dataclass(frozen=True)
class MixerOutput:
    """The tick's commands: base (v, ω), head position target, and what the mixer decided."""

    v: float
    omega: float
    head_target: float
    state: int
    mode: int
    arrived: bool
    target_lost: bool
    corner_error_px: float
    entered_spiral: bool
    searching: bool = False
    guard: bool = False
    stale: bool = False

    @property
    def controller(self) -> str:
        if self.stale:
            return "stale"
        if self.arrived or self.target_lost:
            return "stop"
        if self.searching:
            return "search"
        return "spiral" if self.mode == MODE_SPIRAL else "ibvs"


def corner_error_px(features: np.ndarray | None, s_star: np.ndarray, f_px: float) -> float:
    """The largest distance (px) between a corner and its reference; NaN without features."""
    if features is None:
        return math.nan
    diff = (np.asarray(features, float) - s_star).reshape(4, 2)
    return float(f_px * np.max(np.hypot(diff[:, 0], diff[:, 1])))


def predicted_center(
    x0: float, y0: float, v: float, omega: float, horizon_s: float
) -> tuple[float, float]:
    """O_s in the robot frame predicted after ``horizon_s`` under (v, ω) (eqs. 15-21):
    P1 = T01⁻¹·P0 with ΔX = (v/ω)·sin(ω t_s), ΔY = -(v/ω)·(cos(ω t_s) - 1) (eq. 21 as corrected
    in docs/design.md#distance-prediction). The seed's X row carries +sin θ·ΔY where the inverse
    has -sin θ·ΔY (a
    second-order slip); this follows eq. 19."""
    theta = omega * horizon_s
    if abs(omega) < 1e-4:
        dx, dy = v * horizon_s, 0.0
    else:
        dx = (v / omega) * math.sin(theta)
        dy = -(v / omega) * (math.cos(theta) - 1.0)
    c, s = math.cos(theta), math.sin(theta)
    return c * (x0 - dx) + s * (y0 - dy), -s * (x0 - dx) + c * (y0 - dy)


def _valid(cmd: np.ndarray | None) -> bool:
    return cmd is not None and bool(np.all(np.isfinite(cmd)))


def _mode(machine_state: int) -> int:
    return MODE_SPIRAL if machine_state in SPIRAL_STATES else MODE_IBVS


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


def criterion_enters(
    d: float, theta: float, ibvs_cmd: tuple[float, float, float], params: MixerParams
) -> bool:
    """The criterion's own 0→1 test on O_s at (d, θ): nearer than δ_Obs (fixed, Fig. 14), or
    within ``prediction_max_enter_m``, ahead within the cone and brought nearer by the IBVS
    command over the horizon (prediction, Fig. 15, eqs. 15-21)."""
    if params.criterion == "fixed":
        return d < params.fixed_enter_m
    if not math.isfinite(d) or d >= params.prediction_max_enter_m:
        return False
    x0, y0 = d * math.cos(theta), d * math.sin(theta)
    x1, y1 = predicted_center(x0, y0, ibvs_cmd[0], ibvs_cmd[1], params.prediction_horizon_s)
    ahead = abs(math.atan2(y0, x0)) < math.radians(params.prediction_cone_deg)
    return d > math.hypot(x1, y1) and ahead


def next_state(
    state: int,
    inputs: MixerInputs,
    ibvs_cmd: tuple[float, float, float],
    params: MixerParams,
    goal: Goal,
    robot: Robot | None = None,
    goal_pose: GoalEstimate | None = None,
) -> int:
    """One transition of the chosen criterion (App. F ``commandsMixer`` and
    ``commandsMixerComplex2``). Comparisons with a NaN distance are false, so no transition
    fires on a missing centre, as in the seed. With a ``robot``, an IBVS state also goes back
    to the spiral when an obstacle comes near and nearer (``ibvs_safety_m``); with a
    ``goal_pose``, an IBVS state enters the spiral only for an obstacle in the way to the goal
    (:func:`out_of_the_way`), and only while IBVS drives forward (:func:`stands_still`)."""
    d, theta = inputs.center
    if params.criterion == "prediction" and inputs.n_obstacles == 0:
        return 0
    if state in (0, 3):
        closing = robot is not None and obstacle_closing(inputs, ibvs_cmd, params, robot)
        wants = closing or (state == 0 and criterion_enters(d, theta, ibvs_cmd, params))
        if wants and not (
            stands_still(ibvs_cmd, params) or out_of_the_way(inputs, goal_pose, params)
        ):
            return 1  # the way to the goal is judged only when an entry is due
        if state == 0:
            return 0
    if state == 1:
        on_circle = abs(abs(theta) - abs(goal.alpha_star_rad))
        return 2 if on_circle < math.radians(params.on_spiral_tol_deg) else 1
    if state == 2:
        aligned = abs(inputs.head_pan) < math.radians(params.head_aligned_tol_deg)
        seen = inputs.tag_visible or not params.fresh_features_only
        return 3 if aligned and seen else 2
    exit_m = params.fixed_exit_m if params.criterion == "fixed" else params.prediction_exit_m
    return 0 if d > exit_m else 3


def base_turns_for_head(
    omega: float, omega_p: float, head_pan: float, robot: Robot
) -> tuple[float, float]:
    """(ω, ω_p) with the head's turn passed to the base when the head is at its pan limit and
    IBVS would turn it further: the camera's yaw rate -(ω + ω_p) (App. E's J) is kept, which
    the blocked head alone cannot give. Without it IBVS can settle with the head against its
    stop and the tag off-centre, the corners never within 5 px."""
    limit = robot.head_pan_limit_rad - HEAD_LIMIT_MARGIN_RAD
    if abs(head_pan) >= limit and omega_p * head_pan > 0:
        return omega + omega_p, 0.0
    return omega, omega_p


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


def pose_approach(
    state: MixerState,
    inputs: MixerInputs,
    features: np.ndarray | None,
    tag: TagEstimate,
    goal_pose: GoalEstimate | None,
    machine: int,
    leaving: bool,
    params: MixerParams,
    robot: Robot | None,
) -> tuple[float | None, bool, bool, tuple[float, float, float] | None]:
    """(pinned since, approaching, turning in place, (v, ω, head target) or None): the pose
    approach
    (``pose_approach``, :mod:`services.mixer.approach`). It starts when, in an IBVS state with
    the tag in view, the head has been on its stop for ``pose_approach_after_s``, or when the
    circle is left for the goal (``leaving``); it drives to the goal pose placed from the
    latest detection and carried by odometry since, the head on the tag's estimate, and gives
    the image back to IBVS within ``pose_handoff_m`` and ``pose_handoff_deg`` of it; on the
    goal's position it turns in place to its heading (:func:`reach_m`). A spiral state ends
    it."""
    if (
        not params.pose_approach
        or robot is None
        or machine in SPIRAL_STATES
        or goal_pose is None
        or inputs.odometry is None
    ):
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
    head = (
        inputs.head_pan if tag.point is None else pan_towards(tag.point, robot.head_delta_m, limit)
    )
    turning = math.hypot(*goal_pose.pose[:2]) < reach
    return since, True, turning, (v, omega, head)


def reach_m(state: MixerState, params: MixerParams) -> float:
    """How near the goal's position counts as on it: ``pose_handoff_m``, and once the base
    turns in place there, ``in_place_hysteresis`` times that, so that the estimate's jitter
    about the edge does not hand the base back to the polar law for a tick (whose α, the
    bearing of a point under the base, is noise: a spike of ω to its limit). Within it the
    base hands over as soon as it heads right, so it never stands still short of it."""
    scale = params.in_place_hysteresis if state.turning_in_place else 1.0
    return params.pose_handoff_m * scale


def _leave_when_clear(
    machine: int, state: MixerState, inputs: MixerInputs, params: MixerParams
) -> tuple[int, float | None]:
    """In a spiral state with no obstacle seen for ``clear_exit_s``: back to IBVS (state 0),
    instead of standing on the spiral's zero command (off when ``clear_exit_s`` is 0)."""
    if machine not in SPIRAL_STATES or math.isfinite(inputs.center[0]):
        return machine, None
    since = state.clear_since_s if state.clear_since_s is not None else inputs.t_s
    if params.clear_exit_s > 0 and inputs.t_s - since >= params.clear_exit_s:
        return 0, None
    return machine, since


def _search(
    inputs: MixerInputs,
    tag: TagEstimate,
    lost_for_s: float,
    machine: int,
    params: MixerParams,
    robot: Robot,
) -> tuple[float, float | None]:
    """The lost tag's search: (head target, base ω or None to leave the base alone).

    The head turns to where the tag should be. In a spiral state it stays on that estimate
    (clamped to the pan range): the spiral keeps the base, and the tag comes back into reach as
    the robot goes round. In an IBVS state, after ``search_after_s`` the head sweeps its range
    (starting on the estimate's side), and once a sweep found nothing the base turns in place
    towards that side, the head straight."""
    limit = robot.head_pan_limit_rad
    predicted, side = inputs.head_pan, 1.0
    if tag.point is not None:
        predicted = pan_towards(tag.point, robot.head_delta_m, limit)
        side = 1.0 if tag.point[1] >= 0 else -1.0
    if machine in SPIRAL_STATES or lost_for_s < params.search_after_s:
        return predicted, None
    sweeping_s = lost_for_s - params.search_after_s
    sweep_s = 4 * limit / params.search_pan_speed_radps  # out to one limit, across, back
    if sweeping_s < sweep_s:
        phase = (sweeping_s * params.search_pan_speed_radps / limit) % 4  # a triangle wave
        return side * limit * (phase if phase < 1 else 2 - phase if phase < 3 else phase - 4), None
    return 0.0, side * params.search_turn_radps


def head_origin(
    state: MixerState, inputs: MixerInputs, dt_s: float, params: MixerParams
) -> tuple[float, float]:
    """Where this tick's head target starts from, and the time its ω_p acts over.

    The seed adds ω_p/hz to the measured angle (App. F). In realtime that angle is a
    transport delay old, so the head falls behind and slows (the armchair in realtime: the
    head at -0.04 rad where lockstep had -0.5, then IBVS settled 15 px off, the base 70°
    askew). With ``head_integrates_command`` the mixer integrates its own command over the
    time since the last tick, back to the measured angle when the head could not follow
    (further than ``head_resync_deg``: on its stop, blocked)."""
    command = state.head_command
    if (
        not params.head_integrates_command
        or command is None
        or state.last_tick_s is None
        or abs(command - inputs.head_pan) > math.radians(params.head_resync_deg)
    ):
        return inputs.head_pan, dt_s
    elapsed = min(max(inputs.t_s - state.last_tick_s, 0.0), MAX_TICK_GAP * dt_s)
    return command, elapsed


def _limited(
    v: float,
    omega: float,
    head_target: float,
    head_from: float,
    dt_s: float,
    params: MixerParams,
    robot: Robot,
) -> tuple[float, float, float]:
    """Every command within the robot's limits (when ``limit_commands``): the head target
    within a tick's travel of ``head_from``."""
    if not params.limit_commands:
        return v, omega, head_target
    step = robot.head_max_pan_speed_radps * dt_s
    head = float(np.clip(head_target, head_from - step, head_from + step))
    limit = robot.head_pan_limit_rad
    return (
        float(np.clip(v, -robot.max_linear_mps, robot.max_linear_mps)),
        float(np.clip(omega, -robot.max_angular_radps, robot.max_angular_radps)),
        float(np.clip(head, -limit, limit)),
    )


def _guarded(
    v: float,
    omega: float,
    points: np.ndarray,
    reversed_m: float,
    dt_s: float,
    params: MixerParams,
    robot: Robot,
) -> tuple[float, bool, float]:
    """(v, whether the guard changed it, the distance reversed since): the guard on the command
    the base gets (after :func:`_limited`). Forward: none onto a laser return within the
    stopping distance (:func:`forward_blocked`). Backward, where the laser is blind: at most
    ``guard_reverse_m`` beyond where the base last drove forward to, at a speed it can stop
    from within what is left; driving forward gives that room back."""
    blocked = forward_blocked(
        points,
        v,
        omega,
        robot.footprint_radius_m,
        params.guard_margin_m,
        robot.max_linear_accel_mps2,
        params.guard_latency_s,
    )
    if blocked:
        return 0.0, True, reversed_m
    room = max(params.guard_reverse_m - reversed_m, 0.0)
    slowest = -reverse_speed_limit_mps(room, robot.max_linear_accel_mps2, params.guard_latency_s)
    slowest = max(slowest, -room / dt_s)  # nor further than the room within this tick
    limited = max(v, slowest)
    return limited, limited != v, max(reversed_m - limited * dt_s, 0.0)


def _driving(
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


def step(
    state: MixerState,
    inputs: MixerInputs,
    params: MixerParams,
    goal: Goal,
    robot: Robot | None = None,
) -> tuple[MixerState, MixerOutput]:
    """One mixer tick. Without a ``robot`` (its limits and geometry) only the thesis' laws
    apply; the remedies that need the robot's geometry need it. A centre that is not a finite
    point is no obstacle (the decoder refuses one; no law can take it)."""
    if not all(math.isfinite(c) for c in inputs.center):
        inputs = replace(inputs, center=NO_CENTRE)
    features = inputs.features if inputs.tag_visible else None
    last_seen = state.last_seen_s if state.last_seen_s is not None else inputs.t_s
    if inputs.tag_visible:
        last_seen = inputs.t_s
    error_px = corner_error_px(features, goal.s_star, goal.f_px)
    arrive_since = state.arrive_since_s
    if error_px < params.arrive_px:
        arrive_since = inputs.t_s if arrive_since is None else arrive_since
    else:
        arrive_since = None
    arrived = state.arrived or (
        arrive_since is not None and inputs.t_s - arrive_since >= params.arrive_hold_s
    )
    lost_for = inputs.t_s - last_seen
    searching = params.track_lost_tag and robot is not None
    timeout = params.search_timeout_s if searching else params.lost_timeout_s
    lost = state.target_lost or (not arrived and lost_for >= timeout)
    fresh = inputs.tag_visible or not params.fresh_features_only
    ibvs = tuple(float(c) for c in inputs.ibvs_cmd) if fresh and _valid(inputs.ibvs_cmd) else None
    if ibvs is None and not params.fresh_features_only:
        ibvs = state.last_ibvs  # the seed keeps acting on its last command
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
    if inputs.stale and not (arrived or lost):
        out = MixerOutput(
            0.0,
            0.0,
            inputs.head_pan,
            state.state,
            _mode(state.state),
            False,
            False,
            error_px,
            False,
            stale=True,
        )
        return new, out
    if arrived or lost:
        out = MixerOutput(
            0.0,
            0.0,
            inputs.head_pan,
            state.state,
            _mode(state.state),
            arrived,
            lost,
            error_px,
            False,
        )
        return new, out
    goal_pose = state.goal_pose
    if params.pose_approach and robot is not None and inputs.odometry is not None:
        goal_pose = update_goal(
            goal_pose,
            inputs.odometry,
            features,
            inputs.head_pan,
            goal.tag_size_m,
            goal.standoff_m,
            robot,
        )
    machine = next_state(
        state.state,
        inputs,
        _driving(state, ibvs, goal_pose, params),
        params,
        goal,
        robot,
        goal_pose,
    )
    machine, clear_since = _leave_when_clear(machine, state, inputs, params)
    leaving = (
        machine == 2
        and params.pose_approach
        and robot is not None
        and leave_towards_goal(inputs, goal_pose, params, robot)
    )
    machine = 3 if leaving else machine
    pinned_since, approaching, turning, approach = pose_approach(
        state, inputs, features, tag, goal_pose, machine, leaving, params, robot
    )
    new = replace(
        new,
        state=machine,
        clear_since_s=clear_since,
        pinned_since_s=pinned_since,
        goal_pose=goal_pose,
        approaching=approaching,
        turning_in_place=turning,
    )
    mode = _mode(machine)
    if mode == MODE_SPIRAL:
        v, omega, omega_p = (
            (float(c) for c in inputs.spiral_cmd) if _valid(inputs.spiral_cmd) else (0.0, 0.0, 0.0)
        )
    elif ibvs is not None:
        v, omega, omega_p = ibvs
        if params.head_limit_to_base and robot is not None:
            omega, omega_p = base_turns_for_head(omega, omega_p, inputs.head_pan, robot)
    else:
        v, omega, omega_p = 0.0, 0.0, 0.0  # no fresh features: IBVS has nothing to say
    dt = inputs.dt_s if inputs.dt_s is not None else params.period_s
    head_from, head_dt = head_origin(state, inputs, dt, params)
    head_target = head_from + omega_p * head_dt  # App. F: θ_p += ω_p/hz
    if approach is not None:
        v, omega, head_target = approach
    in_search = searching and features is None and approach is None
    if in_search:
        head_target, turn = _search(inputs, tag, lost_for, machine, params, robot)
        if turn is not None:
            v, omega = 0.0, turn
    if robot is not None:
        v, omega, head_target = _limited(v, omega, head_target, head_from, head_dt, params, robot)
    guarded, reversed_m = False, state.reversed_m
    if params.guard and robot is not None:
        v, guarded, reversed_m = _guarded(
            v, omega, inputs.points, state.reversed_m, dt, params, robot
        )
    new = replace(new, head_command=head_target, reversed_m=reversed_m)
    entered = machine in SPIRAL_STATES and state.state not in SPIRAL_STATES
    out = MixerOutput(
        v, omega, head_target, machine, mode, False, False, error_px, entered, in_search, guarded
    )
    return new, out
