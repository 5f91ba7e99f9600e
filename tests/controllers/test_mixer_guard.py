"""The guard judges the command the base gets, and bounds reversing into what the laser cannot
see (issue 18's suspicions on the guard), on the pure mixer step."""

import itertools
from dataclasses import replace

import numpy as np
import pytest

from common import params
from common.params import ParamError
from services.mixer.compose import step
from services.mixer.guard import forward_blocked, stopping_distance_m
from services.mixer.model import PARAMS_FILE, MixerParams, MixerState
from tests.controllers.test_mixer_remedies import DEFAULT, GOAL, ROBOT, S_STAR, THESIS, inputs

POST = np.array([[0.32, -0.19]])  # a return ahead on the right
TOO_NEAR = 1.2 * S_STAR  # the tag looks larger than at the goal: IBVS backs away (never arrives)
GUARD_ARGS = (
    ROBOT.footprint_radius_m,
    DEFAULT.guard_margin_m,
    ROBOT.max_linear_accel_mps2,
    DEFAULT.guard_latency_s,
)


def test_the_guard_judges_the_command_the_base_gets() -> None:
    """A spiral command turning faster than the base can (3 rad/s, clamped to 1): its own tight
    arc misses the post, the clamped, wider one that the base drives reaches it."""
    v, omega = 0.3, 3.0
    assert not forward_blocked(POST, v, omega, *GUARD_ARGS)
    assert forward_blocked(POST, v, ROBOT.max_angular_radps, *GUARD_ARGS)
    on_circle = inputs(center=(0.5, -0.5), n=1, spiral=(v, omega, 0.0), points=POST)
    _, out = step(MixerState(state=2), on_circle, DEFAULT, GOAL, ROBOT)
    assert out.omega == ROBOT.max_angular_radps
    assert out.guard and out.v == 0.0


def reverse(ticks: int, mixer=DEFAULT, v: float = -0.5) -> list[float]:
    """The base's v over ``ticks`` ticks of an IBVS command reversing at ``v``."""
    state, vs = MixerState(), []
    for i in range(ticks):
        given = inputs(t=i * mixer.period_s, features=TOO_NEAR, visible=True, ibvs=(v, 0.0, 0.0))
        state, out = step(state, given, mixer, GOAL, ROBOT)
        vs.append(out.v)
    return vs


def test_a_reversing_base_stops_within_guard_reverse_m() -> None:
    """The laser sees ±110° ahead, nothing behind: the base backs at most guard_reverse_m,
    its speed such that it can always stop within what is left (latency and braking)."""
    vs = reverse(400)
    travelled = -sum(vs) * DEFAULT.period_s
    assert travelled <= DEFAULT.guard_reverse_m + 1e-9
    assert travelled > 0.9 * DEFAULT.guard_reverse_m
    assert vs[0] == -0.5  # the first ticks as commanded: the base can stop in time
    assert all(b >= a for a, b in itertools.pairwise(vs))  # slowing down, never faster
    assert vs[-1] == pytest.approx(0.0, abs=1e-6)
    for i, v in enumerate(vs):  # at each tick it can stop within the budget left
        room = DEFAULT.guard_reverse_m + sum(vs[:i]) * DEFAULT.period_s
        latency, accel = DEFAULT.guard_latency_s, ROBOT.max_linear_accel_mps2
        assert stopping_distance_m(-v, accel, latency) <= room + 1e-9


def test_a_small_correction_backwards_is_as_commanded() -> None:
    vs = reverse(100, v=-0.05)  # 5 cm back at the goal, say
    assert vs == [-0.05] * 100


def test_driving_forward_gives_the_room_back() -> None:
    state = MixerState()
    for i, v in enumerate([-0.5] * 300 + [0.3] * 100 + [-0.5] * 300):
        given = inputs(t=i * DEFAULT.period_s, features=TOO_NEAR, visible=True, ibvs=(v, 0.0, 0.0))
        state, out = step(state, given, DEFAULT, GOAL, ROBOT)
        assert state.reversed_m <= DEFAULT.guard_reverse_m + 1e-9
    assert out.v == pytest.approx(0.0, abs=1e-6)
    assert state.reversed_m == pytest.approx(DEFAULT.guard_reverse_m, abs=1e-3)


def test_the_thesis_reverses_as_commanded() -> None:
    assert reverse(400, THESIS) == [-0.5] * 400
    assert reverse(400, replace(DEFAULT, guard=False)) == [-0.5] * 400


def test_guard_reverse_m_is_a_distance() -> None:
    with pytest.raises(ParamError, match="guard_reverse_m"):
        params.load(MixerParams, PARAMS_FILE, {"guard_reverse_m": -0.1})
