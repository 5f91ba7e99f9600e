"""The mixer's state machine (App. F) as a pure step: every transition of both criteria, with
the thesis profile's parameters (the default profile's remedies are tested in
test_mixer_remedies.py)."""

import itertools
import math

import numpy as np
import pytest

from common import params
from services.mixer.compose import step
from services.mixer.criteria import next_state, predicted_center
from services.mixer.model import PARAMS_FILE, Goal, MixerInputs, MixerParams, MixerState

FIXED = params.load(MixerParams, PARAMS_FILE, {"criterion": "fixed"}, profile="thesis")
PREDICTION = params.load(MixerParams, PARAMS_FILE, {"criterion": "prediction"}, profile="thesis")
S_STAR = np.array([-0.2, 0.2, -0.2, -0.2, 0.2, -0.2, 0.2, 0.2])
GOAL = Goal(S_STAR, 522.19, math.pi / 2, 0.5)
FORWARD = (0.3, 0.0, 0.0)  # an IBVS command driving straight ahead
SPIRAL_CMD = np.array([0.2, 0.5, 0.1])
NAN2 = (math.nan, math.nan)


def inputs(
    center=(2.0, 0.0), n=1, head=0.0, ibvs=FORWARD, t=0.0, visible=True, features=None
) -> MixerInputs:
    return MixerInputs(
        t_s=t,
        ibvs_cmd=np.array(ibvs),
        spiral_cmd=SPIRAL_CMD,
        center=center,
        n_obstacles=n,
        head_pan=head,
        features=S_STAR + 0.05 if features is None else features,
        tag_visible=visible,
    )


def deg(a: float) -> float:
    return math.radians(a)


@pytest.mark.parametrize(
    ("state", "given", "expected"),
    [
        (0, inputs(center=(0.9, 0.0)), 0),
        (0, inputs(center=(0.79, 0.3)), 1),  # d < 0.8: into the spiral
        (0, inputs(center=NAN2, n=0), 0),  # no obstacle
        (1, inputs(center=(0.75, deg(80))), 1),
        (1, inputs(center=(0.75, deg(88))), 2),  # |α - α*| < 3°: on the circle
        (1, inputs(center=NAN2, n=0), 1),  # NaN centre: no transition
        (2, inputs(center=(0.75, deg(90)), head=deg(10)), 2),
        (2, inputs(center=(0.75, deg(90)), head=deg(-2)), 3),  # |θ_p| < 3°: head aligned
        (3, inputs(center=(1.3, deg(120))), 3),
        (3, inputs(center=(1.4, deg(120))), 0),  # d > 1.35: back to the start
        (3, inputs(center=NAN2, n=0), 3),  # fixed ignores the count
    ],
)
def test_fixed_distance_transitions(state: int, given: MixerInputs, expected: int) -> None:
    assert next_state(state, given, FORWARD, FIXED, GOAL) == expected


@pytest.mark.parametrize(
    ("state", "given", "ibvs", "expected"),
    [
        (0, inputs(center=(2.5, 0.0)), FORWARD, 1),  # ahead, getting nearer
        (0, inputs(center=(2.5, deg(60))), FORWARD, 0),  # outside the ±45° cone
        (0, inputs(center=(2.5, 0.0)), (-0.3, 0.0, 0.0), 0),  # moving away: farther
        (0, inputs(center=(2.5, 0.0)), (0.0, 0.0, 0.0), 0),  # standing: not nearer
        (0, inputs(center=NAN2, n=0), FORWARD, 0),  # no obstacle
        (1, inputs(center=(0.75, deg(88))), FORWARD, 2),
        (2, inputs(center=(0.75, deg(90)), head=deg(1)), FORWARD, 3),
        (3, inputs(center=(0.95, deg(150))), FORWARD, 3),
        (3, inputs(center=(1.05, deg(150))), FORWARD, 0),  # d > 1.0 with prediction
        (1, inputs(center=NAN2, n=0), FORWARD, 0),  # no obstacle: back to IBVS
        (2, inputs(center=NAN2, n=0), FORWARD, 0),
    ],
)
def test_distance_prediction_transitions(state, given, ibvs, expected) -> None:
    assert next_state(state, given, ibvs, PREDICTION, GOAL) == expected


def test_prediction_transform_is_the_inverse_of_eq_15() -> None:
    """P0 = T01·P1 with T01 the predicted pose (eqs. 15-21)."""
    v, omega, ts = 0.3, 0.4, 1.0
    x1, y1 = predicted_center(2.0, 0.5, v, omega, ts)
    theta = omega * ts
    dx, dy = v / omega * math.sin(theta), -(v / omega) * (math.cos(theta) - 1)
    x0 = math.cos(theta) * x1 - math.sin(theta) * y1 + dx
    y0 = math.sin(theta) * x1 + math.cos(theta) * y1 + dy
    assert (x0, y0) == pytest.approx((2.0, 0.5))
    assert predicted_center(2.0, 0.0, 0.5, 0.0, 1.0) == pytest.approx((1.5, 0.0))


NEAR_ONLY = params.load(MixerParams, PARAMS_FILE, {"criterion": "prediction"})  # default profile


@pytest.mark.parametrize(
    ("mixer", "state", "threshold", "angle_deg"),
    [
        (FIXED, 0, FIXED.fixed_enter_m, 0.0),  # 0→1 at 0.8 m
        (FIXED, 3, FIXED.fixed_exit_m, 150.0),  # 3→0 at 1.35 m
        (PREDICTION, 3, PREDICTION.prediction_exit_m, 150.0),  # 3→0 at 1.0 m
        (NEAR_ONLY, 0, NEAR_ONLY.prediction_max_enter_m, 0.0),  # 0→1 only within 1.5 m
    ],
)
def test_no_flip_flop_at_a_threshold(mixer, state, threshold, angle_deg) -> None:
    """A distance dithering around a threshold changes the state once, not back and forth:
    leaving the state needs another threshold (the hysteresis of Figs. 14-15)."""
    rng = np.random.default_rng(5)
    states = [state]
    for d in threshold + rng.normal(0, 0.02, 200):
        given = inputs(center=(d, deg(angle_deg)))
        states.append(next_state(states[-1], given, FORWARD, mixer, GOAL))
    assert sum(a != b for a, b in itertools.pairwise(states)) == 1


def test_commands_follow_the_state() -> None:
    state = MixerState()
    state, out = step(state, inputs(center=(0.7, 0.0), t=0.0), FIXED, GOAL)
    assert (out.state, out.mode, out.entered_spiral) == (1, 1, True)
    assert (out.v, out.omega) == (SPIRAL_CMD[0], SPIRAL_CMD[1])
    assert out.head_target == pytest.approx(SPIRAL_CMD[2] / FIXED.rate_hz)  # θ_p += ω_p/hz
    state, out = step(state, inputs(center=(0.7, 0.0), t=0.01), FIXED, GOAL)
    assert not out.entered_spiral
    state, out = step(MixerState(), inputs(center=(3.0, 0.0)), FIXED, GOAL)
    assert (out.mode, out.v, out.omega) == (0, FORWARD[0], FORWARD[1])


def test_arrival_needs_every_corner_within_5px_for_1s() -> None:
    near = S_STAR + 3.0 / GOAL.f_px  # 3 px on each axis: 4.2 px off
    state, t = MixerState(), 0.0
    while t < 0.99:
        state, out = step(state, inputs(features=near, t=t, center=NAN2, n=0), FIXED, GOAL)
        assert not out.arrived
        t += 0.01
    state, out = step(state, inputs(features=near, t=1.0, center=NAN2, n=0), FIXED, GOAL)
    assert out.arrived and (out.v, out.omega) == (0.0, 0.0)
    assert out.corner_error_px == pytest.approx(3 * math.sqrt(2))
    far = S_STAR + 6.0 / GOAL.f_px
    state, out = step(MixerState(), inputs(features=far, t=5.0), FIXED, GOAL)
    assert not out.arrived


def test_an_error_above_threshold_restarts_the_arrival_clock() -> None:
    near, far = S_STAR + 1.0 / GOAL.f_px, S_STAR + 10.0 / GOAL.f_px
    state = MixerState()
    for t, s in [(0.0, near), (0.6, far), (1.2, near), (2.1, near)]:
        state, out = step(state, inputs(features=s, t=t), FIXED, GOAL)
        assert not out.arrived
    state, out = step(state, inputs(features=near, t=2.2), FIXED, GOAL)
    assert out.arrived


def test_target_lost_after_the_timeout_stops_the_robot() -> None:
    state, _ = step(MixerState(), inputs(t=0.0), FIXED, GOAL)
    state, out = step(state, inputs(t=FIXED.lost_timeout_s - 0.01, visible=False), FIXED, GOAL)
    assert not out.target_lost and out.v == FORWARD[0]  # thesis: acts on the last command
    state, out = step(state, inputs(t=FIXED.lost_timeout_s, visible=False), FIXED, GOAL)
    assert out.target_lost and (out.v, out.omega) == (0.0, 0.0)
    state, out = step(state, inputs(t=FIXED.lost_timeout_s + 1), FIXED, GOAL)
    assert out.target_lost  # latched


def test_stale_ibvs_command_is_held_when_ibvs_has_none() -> None:
    state, _ = step(MixerState(), inputs(center=(3.0, 0.0), ibvs=(0.4, 0.1, 0.0)), FIXED, GOAL)
    state, out = step(state, inputs(center=(3.0, 0.0), ibvs=(math.nan,) * 3, t=0.01), FIXED, GOAL)
    assert (out.v, out.omega) == (0.4, 0.1)
