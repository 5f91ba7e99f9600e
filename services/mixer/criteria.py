"""The mixer's state machine (thesis §3.2, App. F) as a pure step
``(state, inputs) -> (state, output)``, with both criteria and the arrival and target-lost
decisions of SPEC §3.4. No I/O.

States (Figs. 14-15): 0 IBVS, approaching; 1 spiral, entering the circle; 2 spiral, on the
circle until the head lines up with the base; 3 IBVS, leaving the obstacle. States 0 and 3 send
the IBVS command, 1 and 2 the spiral's.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from common.params import ParamError, positive

CRITERIA = ("fixed", "prediction")
MODE_IBVS, MODE_SPIRAL = 0, 1
SPIRAL_STATES = (1, 2)

PARAMS_FILE = Path(__file__).with_name("params.toml")


@dataclass(frozen=True)
class MixerParams:
    """See ``params.toml``."""

    criterion: str
    rate_hz: float
    fixed_enter_m: float
    fixed_exit_m: float
    prediction_horizon_s: float
    prediction_cone_deg: float
    prediction_exit_m: float
    on_spiral_tol_deg: float
    head_aligned_tol_deg: float
    arrive_px: float
    arrive_hold_s: float
    lost_timeout_s: float

    def check(self) -> None:
        if self.criterion not in CRITERIA:
            raise ParamError(
                f"parameter 'criterion': expected one of {', '.join(CRITERIA)}, "
                f"got {self.criterion!r}"
            )
        positive(self, "rate_hz", "prediction_horizon_s", "arrive_px", "lost_timeout_s")

    @property
    def period_s(self) -> float:
        return 1.0 / self.rate_hz


@dataclass(frozen=True)
class Goal:
    """What the mixer compares against: s* (8 features), the focal length to turn feature
    errors into pixels, and the spiral's |α*| (rad) for the 1→2 transition."""

    s_star: np.ndarray
    f_px: float
    alpha_star_rad: float


@dataclass(frozen=True)
class MixerInputs:
    """The latest of each input at a tick. ``ibvs_cmd`` is None (or NaN) when IBVS had no valid
    features; ``center`` is (d, θ) of O_s, NaN when there is no obstacle; ``head_pan`` the
    measured θ_p (rad); ``features`` the latest detection's s (None if never seen) and
    ``tag_visible`` whether the latest detection saw the tag."""

    t_s: float
    ibvs_cmd: np.ndarray | None
    spiral_cmd: np.ndarray | None
    center: tuple[float, float]
    n_obstacles: int
    head_pan: float
    features: np.ndarray | None
    tag_visible: bool


@dataclass(frozen=True)
class MixerState:
    state: int = 0
    last_ibvs: tuple[float, float, float] = (0.0, 0.0, 0.0)
    last_seen_s: float | None = None
    arrive_since_s: float | None = None
    arrived: bool = False
    target_lost: bool = False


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

    @property
    def controller(self) -> str:
        if self.arrived or self.target_lost:
            return "stop"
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
    in SPEC §3.4). The seed's X row carries +sin θ·ΔY where the inverse has -sin θ·ΔY (a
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


def next_state(
    state: int,
    inputs: MixerInputs,
    ibvs_cmd: tuple[float, float, float],
    params: MixerParams,
    goal: Goal,
) -> int:
    """One transition of the chosen criterion (App. F ``commandsMixer`` and
    ``commandsMixerComplex2``). Comparisons with a NaN distance are false, so no transition
    fires on a missing centre, as in the seed."""
    d, theta = inputs.center
    if params.criterion == "prediction" and inputs.n_obstacles == 0:
        return 0
    if state == 0:
        if params.criterion == "fixed":
            return 1 if d < params.fixed_enter_m else 0
        if not math.isfinite(d):
            return 0
        x0, y0 = d * math.cos(theta), d * math.sin(theta)
        x1, y1 = predicted_center(x0, y0, ibvs_cmd[0], ibvs_cmd[1], params.prediction_horizon_s)
        ahead = abs(math.atan2(y0, x0)) < math.radians(params.prediction_cone_deg)
        return 1 if d > math.hypot(x1, y1) and ahead else 0
    if state == 1:
        on_circle = abs(abs(theta) - abs(goal.alpha_star_rad))
        return 2 if on_circle < math.radians(params.on_spiral_tol_deg) else 1
    if state == 2:
        return 3 if abs(inputs.head_pan) < math.radians(params.head_aligned_tol_deg) else 2
    exit_m = params.fixed_exit_m if params.criterion == "fixed" else params.prediction_exit_m
    return 0 if d > exit_m else 3


def step(
    state: MixerState, inputs: MixerInputs, params: MixerParams, goal: Goal
) -> tuple[MixerState, MixerOutput]:
    """One mixer tick."""
    last_seen = state.last_seen_s if state.last_seen_s is not None else inputs.t_s
    if inputs.tag_visible:
        last_seen = inputs.t_s
    error_px = corner_error_px(
        inputs.features if inputs.tag_visible else None, goal.s_star, goal.f_px
    )
    arrive_since = state.arrive_since_s
    if error_px < params.arrive_px:
        arrive_since = inputs.t_s if arrive_since is None else arrive_since
    else:
        arrive_since = None
    arrived = state.arrived or (
        arrive_since is not None and inputs.t_s - arrive_since >= params.arrive_hold_s
    )
    lost = state.target_lost or (not arrived and inputs.t_s - last_seen >= params.lost_timeout_s)
    ibvs = tuple(float(c) for c in inputs.ibvs_cmd) if _valid(inputs.ibvs_cmd) else state.last_ibvs
    new = replace(
        state,
        last_ibvs=ibvs,
        last_seen_s=last_seen,
        arrive_since_s=arrive_since,
        arrived=arrived,
        target_lost=lost,
    )
    if arrived or lost:
        return new, MixerOutput(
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
    machine = next_state(state.state, inputs, ibvs, params, goal)
    new = replace(new, state=machine)
    mode = _mode(machine)
    if mode == MODE_SPIRAL and _valid(inputs.spiral_cmd):
        v, omega, omega_p = (float(c) for c in inputs.spiral_cmd)
    elif mode == MODE_SPIRAL:
        v, omega, omega_p = 0.0, 0.0, 0.0
    else:
        v, omega, omega_p = ibvs
    head_target = inputs.head_pan + omega_p * params.period_s  # App. F: θ_p += ω_p/hz
    entered = machine in SPIRAL_STATES and state.state not in SPIRAL_STATES
    return new, MixerOutput(v, omega, head_target, machine, mode, False, False, error_px, entered)


def _mode(machine_state: int) -> int:
    return MODE_SPIRAL if machine_state in SPIRAL_STATES else MODE_IBVS
