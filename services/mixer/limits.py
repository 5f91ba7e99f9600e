"""The robot's limits and the head's command (docs/design.md#profiles). Pure, no I/O; each is
off at its thesis value, where the seed's laws act unclamped.

- ``limit_commands``: every command within the base's and head's limits (:func:`limited`).
- ``head_limit_to_base``: the head on its pan stop passes IBVS's further pan to the base's
  turn (:func:`base_turns_for_head`).
- ``head_integrates_command``, ``head_resync_deg``: the head's target integrated on the
  mixer's own last command, not on the measured angle (:func:`head_origin`).
"""

from __future__ import annotations

import math

import numpy as np

from common.robot import Robot
from services.mixer.model import MixerInputs, MixerParams, MixerState

HEAD_LIMIT_MARGIN_RAD = math.radians(1.0)  # "at the limit": within this of the pan stop
MAX_TICK_GAP = 5  # the head command integrates at most this many ticks' worth at once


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


def head_origin(
    state: MixerState, inputs: MixerInputs, dt_s: float, params: MixerParams
) -> tuple[float, float]:
    """Where this tick's head target starts from, and the time its ω_p acts over.

    The seed adds ω_p/hz to the measured angle (App. F). In realtime that angle is a
    transport delay old, so the head falls behind and slows (the armchair in realtime: the
    head at -0.04 rad where lockstep had -0.5, then IBVS settled 15 px off, the base 70°
    askew). So the mixer integrates its own command over the time since the last tick, back
    to the measured angle when the head could not follow (further than ``head_resync_deg``:
    on its stop, blocked)."""
    command = state.head_command
    if (
        command is None
        or state.last_tick_s is None
        or abs(command - inputs.head_pan) > math.radians(params.head_resync_deg)
    ):
        return inputs.head_pan, dt_s
    elapsed = min(max(inputs.t_s - state.last_tick_s, 0.0), MAX_TICK_GAP * dt_s)
    return command, elapsed


def limited(
    v: float,
    omega: float,
    head_target: float,
    head_from: float,
    dt_s: float,
    robot: Robot,
) -> tuple[float, float, float]:
    """Every command within the robot's limits: v and ω within the base's, the head target
    within its pan range and a tick's travel of ``head_from``."""
    step = robot.head_max_pan_speed_radps * dt_s
    head = float(np.clip(head_target, head_from - step, head_from + step))
    limit = robot.head_pan_limit_rad
    return (
        float(np.clip(v, -robot.max_linear_mps, robot.max_linear_mps)),
        float(np.clip(omega, -robot.max_angular_radps, robot.max_angular_radps)),
        float(np.clip(head, -limit, limit)),
    )
