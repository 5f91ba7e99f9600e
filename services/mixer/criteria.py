"""The thesis' state machine (§3.2, App. F, Figs. 14-15) on its own: the two criteria's
transitions, arrival and the lost target, as pure functions. No I/O. This is what the
``thesis`` profile runs; the default profile's remedies are units of their own, and
:mod:`services.mixer.compose` is where they hook into these transitions.

States: 0 IBVS, approaching; 1 spiral, entering the circle; 2 spiral, on the circle until the
head lines up with the base; 3 IBVS, leaving the obstacle. States 0 and 3 send the IBVS
command, 1 and 2 the spiral's (:func:`services.mixer.model.mode_of`).
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from services.mixer.model import Goal, MixerInputs, MixerParams


def never() -> bool:
    return False


def valid_command(cmd: np.ndarray | None) -> bool:
    """Whether a controller's command is there and finite (NaN: it had nothing to say)."""
    return cmd is not None and bool(np.all(np.isfinite(cmd)))


def seed_ibvs_command(
    cmd: np.ndarray | None, last: tuple[float, float, float]
) -> tuple[float, float, float]:
    """IBVS's (v, ω, ω_p) as the seed acts on it: the latest valid command, else the last one
    it had (App. F keeps its last ``ibvs`` message)."""
    return tuple(float(c) for c in cmd) if valid_command(cmd) else last


def corner_error_px(features: np.ndarray | None, s_star: np.ndarray, f_px: float) -> float:
    """The largest distance (px) between a corner and its reference; NaN without features."""
    if features is None:
        return math.nan
    diff = (np.asarray(features, float) - s_star).reshape(4, 2)
    return float(f_px * np.max(np.hypot(diff[:, 0], diff[:, 1])))


def arrival_since(
    since_s: float | None, t_s: float, error_px: float, params: MixerParams
) -> float | None:
    """Since when every corner has been within ``arrive_px`` of s* (None: not now)."""
    if error_px < params.arrive_px:
        return t_s if since_s is None else since_s
    return None


def has_arrived(arrived: bool, since_s: float | None, t_s: float, params: MixerParams) -> bool:
    """Arrived, and latched: within ``arrive_px`` for ``arrive_hold_s``."""
    return arrived or (since_s is not None and t_s - since_s >= params.arrive_hold_s)


def predicted_center(
    x0: float, y0: float, v: float, omega: float, horizon_s: float
) -> tuple[float, float]:
    """O_s in the robot frame predicted after ``horizon_s`` under (v, ω) (eqs. 15-21):
    P1 = T01⁻¹·P0 with ΔX = (v/ω)·sin(ω t_s), ΔY = -(v/ω)·(cos(ω t_s) - 1) (eq. 21 as corrected
    in docs/design.md#distance-prediction). The seed's X row carries +sin θ·ΔY where the inverse
    has -sin θ·ΔY (a second-order slip); this follows eq. 19."""
    theta = omega * horizon_s
    if abs(omega) < 1e-4:
        dx, dy = v * horizon_s, 0.0
    else:
        dx = (v / omega) * math.sin(theta)
        dy = -(v / omega) * (math.cos(theta) - 1.0)
    c, s = math.cos(theta), math.sin(theta)
    return c * (x0 - dx) + s * (y0 - dy), -s * (x0 - dx) + c * (y0 - dy)


def criterion_enters(
    d: float, theta: float, ibvs_cmd: tuple[float, float, float], params: MixerParams
) -> bool:
    """The criterion's own 0→1 test on O_s at (d, θ): nearer than δ_Obs (fixed, Fig. 14), or
    ahead within the cone and brought nearer by the IBVS command over the horizon
    (prediction, Fig. 15, eqs. 15-21). A NaN distance enters neither."""
    if params.criterion == "fixed":
        return d < params.fixed_enter_m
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
    *,
    closing: bool = False,
    may_enter: bool = True,
    refused: Callable[[], bool] = never,
    needs_tag: bool = False,
) -> int:
    """One transition of the chosen criterion (App. F ``commandsMixer`` and
    ``commandsMixerComplex2``). Comparisons with a NaN distance are false, so no transition
    fires on a missing centre, as in the seed.

    The keywords are where the default profile's rules hook in (their defaults are the
    thesis'): ``closing``, an IBVS state (0 or 3) also enters for an obstacle closing in;
    ``may_enter``, whether the criterion's own 0→1 may fire; ``refused``, asked only when an
    entry is due, whether to refuse it; ``needs_tag``, 2→3 only with the tag in view."""
    d, theta = inputs.center
    if params.criterion == "prediction" and inputs.n_obstacles == 0:
        return 0
    if state in (0, 3):
        enters = state == 0 and may_enter and criterion_enters(d, theta, ibvs_cmd, params)
        if (closing or enters) and not refused():
            return 1
        if state == 0:
            return 0
    if state == 1:
        on_circle = abs(abs(theta) - abs(goal.alpha_star_rad))
        return 2 if on_circle < math.radians(params.on_spiral_tol_deg) else 1
    if state == 2:
        aligned = abs(inputs.head_pan) < math.radians(params.head_aligned_tol_deg)
        return 3 if aligned and (inputs.tag_visible or not needs_tag) else 2
    exit_m = params.fixed_exit_m if params.criterion == "fixed" else params.prediction_exit_m
    return 0 if d > exit_m else 3
