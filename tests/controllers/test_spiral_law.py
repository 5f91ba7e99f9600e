"""The spiral law (eqs. 12-14) and the head law (App. D) on a kinematic unicycle."""

import math
from dataclasses import replace

import numpy as np
import pytest

from common import params
from common.robot import load_robot
from common.topics import MODE_IBVS
from services.ibvs.law import robot_jacobian
from services.spiral.law import (
    PARAMS_FILE,
    SpiralInputs,
    SpiralParams,
    alpha_d,
    head_omega,
    latch,
    latched,
    normalised_distance_error,
    spiral_command,
    spiral_omega,
    target_side,
)

SPIRAL = params.load(SpiralParams, PARAMS_FILE)
DT = 0.01


def wrap(angle: float) -> float:
    return (angle + math.pi) % (2 * math.pi) - math.pi


def circle_point(d0: float, alpha0_deg: float, seconds: float = 60.0):
    """Integrate a unicycle at v around a point centre at the origin; return the (d, α) history."""
    x, y, heading = -d0, 0.0, -math.radians(alpha0_deg)  # the centre is at α0 in the robot frame
    law = latch(SPIRAL, d0)
    history = []
    for _ in range(int(seconds / DT)):
        d = math.hypot(x, y)
        alpha = wrap(math.atan2(-y, -x) - heading)
        history.append((d, alpha))
        omega = spiral_omega(d, alpha, law)
        x += law.v * math.cos(heading) * DT
        y += law.v * math.sin(heading) * DT
        heading += omega * DT
    return np.array(history)


@pytest.mark.parametrize("d0", [1.5, 2.0, 3.0])
@pytest.mark.parametrize("alpha0_deg", [0.0, 30.0, -30.0, 60.0, 90.0, 150.0])
def test_spiral_converges_to_the_circle_without_cutting_in(d0: float, alpha0_deg: float) -> None:
    history = circle_point(d0, alpha0_deg)
    d, alpha = history[-1]
    assert abs(d - SPIRAL.d_star_m) < 0.02
    assert abs(math.degrees(alpha) - SPIRAL.alpha_star_deg) < 2.0
    assert history[:, 0].min() > SPIRAL.d_star_m - 0.05


@pytest.mark.parametrize("d0", [0.8, 1.0])
def test_spiral_converges_from_near_starts(d0: float) -> None:
    """From 0.8-1 m heading at the centre the law overshoots inwards (to ~0.65 m at v = 0.2):
    the thesis' fixed criterion enters there. It still converges."""
    history = circle_point(d0, 0.0)
    d, alpha = history[-1]
    assert abs(d - SPIRAL.d_star_m) < 0.02
    assert abs(math.degrees(alpha) - SPIRAL.alpha_star_deg) < 2.0
    assert history[:, 0].min() > 0.6


def test_spiral_grows_out_to_the_circle_from_inside() -> None:
    history = circle_point(0.5, 90.0)
    assert abs(history[-1, 0] - SPIRAL.d_star_m) < 0.02
    assert np.all(np.diff(history[:, 0]) > -1e-3)  # d(t) never shrinks on the way out


def test_alpha_d_and_epsilon_follow_the_seed() -> None:
    alpha_star = math.pi / 2
    assert alpha_d(alpha_star, 0.75, 0.5) == pytest.approx(math.pi / 2)  # d* > d0: π - α*
    assert alpha_d(-alpha_star, 0.75, 0.5) == pytest.approx(-math.pi / 2)
    assert alpha_d(alpha_star, 0.75, 2.0) == alpha_star
    assert normalised_distance_error(0.75, 0.75, 2.0) == 0.0
    assert normalised_distance_error(5.0, 0.75, 2.0) == -1.0  # saturated
    assert normalised_distance_error(1.375, 0.75, 2.0) == pytest.approx(-0.5)
    assert normalised_distance_error(1.0, 0.75, 0.75) == -1.0  # d0 = d*: no division by zero


def test_omega_is_zero_on_the_circle() -> None:
    law = latch(SPIRAL, 2.0)
    on_circle = spiral_omega(SPIRAL.d_star_m, math.pi / 2, law)
    assert on_circle == pytest.approx(SPIRAL.v_mps / SPIRAL.d_star_m)  # v/d: circling


def test_head_law_cancels_the_base_motion_and_centres_the_tag() -> None:
    """With the head law, the mean column feature's rate is -λ_h·Y0 whatever the base does:
    d(Y0)/dt = L_y·(J_b·q_b + J_h·ω_p) (App. D)."""
    robot = load_robot()
    rng = np.random.default_rng(3)
    for _ in range(20):
        y0, theta_p = rng.uniform(-0.4, 0.4), rng.uniform(-1.0, 1.0)
        v, omega = rng.uniform(0, 0.3), rng.uniform(-1, 1)
        omega_p = head_omega(
            y0, theta_p, v, omega, SPIRAL.lambda_head, robot.head_delta_m, SPIRAL.head_depth_m
        )
        z = SPIRAL.head_depth_m
        l_y = np.array([-1 / z, y0 / z, 1 + y0 * y0])
        y0_dot = l_y @ robot_jacobian(theta_p, robot.head_delta_m) @ np.array([v, omega, omega_p])
        assert y0_dot == pytest.approx(-SPIRAL.lambda_head * y0, abs=1e-12)


def test_side_towards_target_turns_the_spiral_towards_the_tag() -> None:
    towards = params.replace(SPIRAL, side="towards_target")
    assert latch(towards, 2.0, target_side=+1.0).alpha_star == pytest.approx(-math.pi / 2)
    assert latch(towards, 2.0, target_side=-1.0).alpha_star == pytest.approx(math.pi / 2)
    assert latch(SPIRAL, 2.0, target_side=+1.0).alpha_star == pytest.approx(math.pi / 2)


def test_spiral_command_saturates_omega_and_stands_without_obstacle() -> None:
    robot = load_robot()
    thesis = params.load(SpiralParams, PARAMS_FILE, profile="thesis")
    near_and_ahead = SpiralInputs(
        d=0.5, theta=0.0, y0=0.1, head_pan=0.2, mode=1, law=latch(SPIRAL, 0.8)
    )
    v, omega, _ = spiral_command(near_and_ahead, SPIRAL, robot)
    assert v == SPIRAL.v_mps and abs(omega) == robot.max_angular_radps
    _, omega, _ = spiral_command(replace(near_and_ahead, law=latch(thesis, 0.8)), thesis, robot)
    assert abs(omega) > robot.max_angular_radps  # the seed's ω is not saturated
    assert spiral_command(replace(near_and_ahead, d=math.nan), SPIRAL, robot) == (0.0, 0.0, 0.0)
    no_tag = replace(near_and_ahead, y0=None)
    assert spiral_command(no_tag, SPIRAL, robot)[2] == 0.0  # no features: the head holds


def test_the_law_latches_in_ibvs_mode_and_a_restarted_spiral_latches_mid_turn() -> None:
    ibvs = SpiralInputs(d=1.2, theta=0.3, mode=MODE_IBVS)
    law, mid_turn = latched(ibvs, SPIRAL)
    assert law == latch(SPIRAL, 1.2) and not mid_turn
    turning = replace(ibvs, d=0.9, mode=MODE_IBVS + 1, law=law)
    assert latched(turning, SPIRAL) == (law, False)  # kept: d(0) stays the entry distance
    restarted = replace(turning, law=None)  # a new process, the mixer already turning
    law, mid_turn = latched(restarted, SPIRAL)
    assert law == latch(SPIRAL, 0.9) and mid_turn
    assert spiral_command(replace(restarted, law=law), SPIRAL, load_robot())[0] == SPIRAL.v_mps
    assert latched(replace(restarted, d=math.nan), SPIRAL) == (None, False)  # no centre yet


def test_target_side_is_the_tags_bearing() -> None:
    assert target_side(SpiralInputs(y0=0.1, head_pan=0.0)) == 1.0
    assert target_side(SpiralInputs(y0=0.1, head_pan=-0.5)) == -1.0


def test_spiral_law_is_finite_with_o_s_at_or_inside_the_footprint() -> None:
    """O_s at d = 0 (inside the robot) divided (v/d)·sin α by zero and killed the spiral service;
    the law takes d no nearer than the footprint's edge."""
    robot = load_robot()
    for d in (0.0, 1e-4, robot.footprint_radius_m / 2):
        inputs = SpiralInputs(d=d, theta=0.3, y0=None, mode=1, law=latch(SPIRAL, 0.8))
        v, omega, omega_p = spiral_command(inputs, SPIRAL, robot)
        at_edge = spiral_command(replace(inputs, d=robot.footprint_radius_m), SPIRAL, robot)
        assert (v, omega, omega_p) == at_edge
        assert all(math.isfinite(x) for x in (v, omega, omega_p))


def test_spiral_error_is_wrapped_where_alpha_crosses_pi() -> None:
    """Just either side of α = ±π (O_s behind the robot) the task error is the same turn: ω
    is continuous there (unwrapped, it jumps by 2π·λ_s)."""
    law = latch(SPIRAL, 0.75)
    left = spiral_omega(0.75, math.pi - 1e-6, law)
    right = spiral_omega(0.75, -math.pi + 1e-6, law)
    assert left == pytest.approx(right, abs=1e-4)
    thesis = params.load(SpiralParams, PARAMS_FILE, profile="thesis")
    literal = latch(thesis, 0.75)
    jump = spiral_omega(0.75, math.pi - 1e-6, literal, wrap=False) - spiral_omega(
        0.75, -math.pi + 1e-6, literal, wrap=False
    )
    assert jump == pytest.approx(2 * math.pi * thesis.lambda_s, abs=1e-4)
