"""The lost tag's search (``track_lost_tag``, ``search_*``; docs/design.md#profiles): with the
tag out of view the head turns to where it should be (its last place carried by the wheels'
odometry, :mod:`services.mixer.tracking`), then sweeps, then the base turns; the target is lost
only after ``search_timeout_s``. Pure, no I/O."""

from __future__ import annotations

from common.robot import Robot
from services.mixer.model import SPIRAL_STATES, MixerInputs, MixerParams
from services.mixer.tracking import TagEstimate, pan_towards


def search_command(
    inputs: MixerInputs,
    tag: TagEstimate,
    lost_for_s: float,
    machine: int,
    params: MixerParams,
    robot: Robot,
) -> tuple[float, float | None]:
    """(head target, base ω or None to leave the base alone).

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
