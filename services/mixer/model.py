"""The mixer's types (docs/design.md#mixer): its parameters (``params.toml``, every
behaviour's in one file, as the profiles set them), what it compares against (``Goal``), a
tick's inputs, the state carried between ticks and a tick's output. No behaviour here: the
thesis' state machine is :mod:`services.mixer.criteria`, each remedy its own unit, and
:mod:`services.mixer.compose` puts them together."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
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
from common.topics import MODE_IBVS, MODE_SPIRAL
from services.mixer.approach import GoalEstimate, PostureGains
from services.mixer.tracking import TagEstimate

PARAMS_FILE = Path(__file__).with_name("params.toml")
CRITERIA = ("fixed", "prediction")
SPIRAL_STATES = (1, 2)  # states 1 and 2 send the spiral's command, 0 and 3 IBVS's
NO_CENTRE = (math.nan, math.nan)  # O_s when there is no obstacle


def mode_of(machine_state: int) -> int:
    """The controller a state of Figs. 14-15 sends: the spiral in 1 and 2, IBVS in 0 and 3."""
    return MODE_SPIRAL if machine_state in SPIRAL_STATES else MODE_IBVS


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
    on_circle_after_s: NonNegative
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
    loop_radius_m: NonNegative
    loop_progress_m: NonNegative
    loop_hold_s: NonNegative
    loop_leaves_kept: Annotated[int, Range(ge=1)]
    stuck_window_s: NonNegative
    stuck_radius_m: Positive
    stuck_clear_m: NonNegative
    stuck_sample_s: Positive
    spiral_only_before_goal: bool
    way_half_width_m: NonNegative
    spiral_needs_forward: bool
    take_the_gap: bool
    gap_margin_m: NonNegative
    gap_max_width_m: Positive
    gap_lookahead_m: Positive
    gap_ahead_m: NonNegative
    gap_beyond_m: Positive
    gap_speed_mps: Positive
    gap_wait_s: NonNegative
    gap_patience: Annotated[float, Range(ge=0.0, le=1.0)]
    gap_retreat_m: Positive
    gap_back_turn_deg: Degrees
    gap_cell_m: Positive
    gap_moved_m: Positive
    gap_seen_spread_deg: Degrees
    gap_step_back_m: NonNegative
    gap_recede_m: Positive
    gap_beside_m: NonNegative
    gap_tabu_m: NonNegative
    gap_trail_step_m: Positive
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
    laser: LaserSight | None = None  # the laser's own scan (``take_the_gap`` only)


@dataclass(frozen=True)
class LaserSight:
    """One scan of the laser alone, not fused with the depth's returns: ``ranges`` per beam
    (inf where a beam has none), its beams' angles and its range. The gap behaviour keeps the
    one of the tick a way was first taken, to tell a return that has come into a place the laser saw
    free then (another robot) from one that was only unseen (services/mixer/gap.py)."""

    ranges: np.ndarray
    angle_min: float
    angle_increment: float
    range_max: float


@dataclass(frozen=True)
class LeaveMemory:
    """Where the robot left the circle (state 2 to 3), as positions in the goal pose's frame
    (fixed in the world while the estimate holds; m), and, once a loop was seen, the goal
    distance a leave must beat (m) and since when (s)."""

    points: tuple[tuple[float, float], ...] = ()
    needs_m: float | None = None
    since_s: float | None = None


@dataclass(frozen=True)
class CircleTrack:
    """The robot's path since it came on the circle (state 2), by its own odometry from
    there: the pose (x, y (m), heading (rad)) from the wheels, their last reading, and the
    positions sampled every ``stuck_sample_s`` as (t (s), x, y), the latest window's only."""

    pose: tuple[float, float, float] = (0.0, 0.0, 0.0)
    odometry: Odometry | None = None
    samples: tuple[tuple[float, float, float], ...] = ()


@dataclass(frozen=True)
class GapHold:
    """The gap's way held between ticks (``take_the_gap``, services/mixer/gap.py): the
    waypoint the base drives to (None: no way held), the phase (``going``, ``waiting``,
    ``backing``, ``turning``, ``yielded`` or, with no way, ``given_up``:
    :func:`services.mixer.gap.held`), since when the
    phase has lasted (s), which leg the waypoint ends (1 the gap's middle, 2
    the second leg's end beyond it, 3 a step on towards the goal past the gap), how long
    the base has waited on this way before (s: a way on the edge of clear comes and goes),
    the laser's own scan of the tick the hold began, and where the base stood then (its
    pose in the robot frame, carried along like the waypoint)."""

    way: GoalEstimate | None = None
    phase: str = "going"
    since_s: float | None = None
    leg: int = 1
    waited_s: float = 0.0
    seen: LaserSight | None = field(default=None, compare=False)
    seen_from: GoalEstimate | None = None
    giving_up: bool = False  # backing out of a way given up for what did not move there
    yields: int = 0  # the back-offs of this hold so far
    given_up_at: tuple[GoalEstimate, ...] = ()  # where ways were given up: none through again
    trail: tuple[GoalEstimate, ...] = ()  # where the base drove, the last metre (every tick)
    nearest_m: float | None = None  # waiting: the nearest the block has come (m)

    def without_way(self) -> GapHold:
        """What outlasts a way: the places given up and the base's trail."""
        return GapHold(given_up_at=self.given_up_at, trail=self.trail)

    @property
    def standing(self) -> bool:
        """Waiting on a blocked way, or yielded and waiting for one."""
        return self.way is not None and self.phase in ("waiting", "yielded")


@dataclass(frozen=True)
class MixerState:
    state: int = 0
    last_ibvs: tuple[float, float, float] = (0.0, 0.0, 0.0)
    last_seen_s: float | None = None
    arrive_since_s: float | None = None
    clear_since_s: float | None = None
    turn_since_s: float | None = None  # in state 1 (the turn to α*) since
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
    leaves: LeaveMemory = field(default_factory=LeaveMemory)  # where it left the circle
    circle: CircleTrack = field(default_factory=CircleTrack)  # its path on the circle
    gap: GapHold = field(default_factory=GapHold)  # the gap's way (take_the_gap)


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
    through_gap: bool = False  # the base drives to a gap's waypoint (take_the_gap)

    @property
    def controller(self) -> str:
        if self.stale:
            return "stale"
        if self.arrived or self.target_lost:
            return "stop"
        if self.searching:
            return "search"
        if self.through_gap:
            return "gap"
        return "spiral" if self.mode == MODE_SPIRAL else "ibvs"
