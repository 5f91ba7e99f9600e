"""IBVS (eq. 8, App. E) on a pinhole model of the head camera with docs/design.md#robot's
kinematics."""

import math

import numpy as np
import pytest

from common import params
from common.camera import (
    corners_to_features,
    depth_from_tag,
    project,
    reference_features,
    tag_corners_world,
    world_to_camera,
)
from common.robot import load_robot
from services.ibvs.law import (
    PARAMS_FILE,
    IbvsParams,
    adaptive_gain,
    damped_pinv,
    ibvs_command,
    interaction_matrix,
    robot_jacobian,
)

ROBOT = load_robot()
IBVS = params.load(IbvsParams, PARAMS_FILE)  # default profile: depth from the tag's size
THESIS = params.load(IbvsParams, PARAMS_FILE, profile="thesis")  # z = 1, as the seed
TAG, TAG_YAW, TAG_SIZE, STANDOFF = np.array([6.0, 0.0, 1.1]), math.pi, 0.5, 1.2
CORNERS = tag_corners_world(TAG, TAG_YAW, TAG_SIZE)
S_STAR = reference_features(
    TAG,
    TAG_YAW,
    TAG_SIZE,
    STANDOFF,
    ROBOT.camera_z_m,
    ROBOT.camera_f_px,
    ROBOT.camera_cx_px,
    ROBOT.camera_cy_px,
)


def camera_pose(q: np.ndarray) -> np.ndarray:
    """The camera of a robot at q = (x, y, θ, θ_p): on the pan axis, Δ ahead of the base."""
    x, y, th, thp = q
    d = ROBOT.head_delta_m
    return np.array([x + d * math.cos(th), y + d * math.sin(th), ROBOT.camera_z_m, th + thp])


def features(q: np.ndarray) -> np.ndarray:
    pixels = project(
        world_to_camera(CORNERS, camera_pose(q)),
        ROBOT.camera_f_px,
        ROBOT.camera_cx_px,
        ROBOT.camera_cy_px,
    )
    return corners_to_features(pixels, ROBOT.camera_f_px, ROBOT.camera_cx_px, ROBOT.camera_cy_px)


def corner_error_px(s: np.ndarray) -> float:
    diff = ((s - S_STAR) * ROBOT.camera_f_px).reshape(4, 2)
    return float(np.max(np.hypot(diff[:, 0], diff[:, 1])))


def in_view(s: np.ndarray) -> bool:
    pixels = s.reshape(4, 2) * ROBOT.camera_f_px
    return bool(np.all(np.abs(pixels[:, 1]) < 320) and np.all(np.abs(pixels[:, 0]) < 240))


@pytest.mark.parametrize(
    "start",
    [
        (0.0, 0.0, 0.0, 0.0),
        (0.0, 1.0, -0.1, 0.0),
        (1.0, -1.0, 0.2, 0.0),
        (2.0, 0.5, 0.0, 0.15),
        (-1.0, 0.0, 0.05, 0.0),
        (3.0, -1.5, 0.3, 0.1),
    ],
)
@pytest.mark.parametrize(
    "ibvs",
    [THESIS, IBVS, params.replace(IBVS, damping=0.01)],
    ids=["thesis", "default", "default+damping"],
)
def test_every_corner_converges_within_2px_with_saturations(start, ibvs) -> None:
    q = np.array(start, float)
    dt, limits = 0.02, ibvs.limits
    assert in_view(features(q))
    for _ in range(int(200 / dt)):
        s = features(q)
        assert in_view(s)
        q_dot = ibvs_command(s, S_STAR, q[3], ROBOT.head_delta_m, ibvs, TAG_SIZE)
        assert np.all(np.abs(q_dot) <= limits + 1e-12)
        v, omega, omega_p = q_dot
        q += dt * np.array([v * math.cos(q[2]), v * math.sin(q[2]), omega, omega_p])
        if corner_error_px(s) < 2.0:
            break
    assert corner_error_px(features(q)) < 2.0


def test_the_adaptive_gain_runs_from_lambda_zero_to_lambda_inf() -> None:
    lam0, lam_inf, slope = 0.6, 0.1, 6.0
    assert adaptive_gain(0.0, lam0, lam_inf, slope) == pytest.approx(lam0)
    assert adaptive_gain(10.0, lam0, lam_inf, slope) == pytest.approx(lam_inf)
    h = 1e-6  # its slope at zero is -λ'0, as ViSP's vpAdaptiveGain
    assert (adaptive_gain(h, lam0, lam_inf, slope) - lam0) / h == pytest.approx(-slope, rel=1e-4)
    errors = np.linspace(0.0, 2.0, 50)
    gains = [adaptive_gain(x, lam0, lam_inf, slope) for x in errors]
    assert np.all(np.diff(gains) < 0)  # falls with the error


def test_the_adaptive_gains_keep_their_ratios_and_the_constant_ones_at_large_errors() -> None:
    ibvs = params.replace(IBVS, lambda_v=0.1, lambda_omega=0.05, lambda_pan=0.1)
    far, near = np.full(8, 5.0), np.zeros(8)
    assert ibvs.gains_at(far) == pytest.approx(ibvs.gains, rel=1e-6)
    assert ibvs.gains_at(near) == pytest.approx(ibvs.gains * IBVS.lambda_zero / 0.1)
    assert THESIS.gains_at(near) == pytest.approx(THESIS.gains)  # the seed's constant Λ


def test_an_adaptive_gain_below_the_constant_ones_is_refused() -> None:
    with pytest.raises(params.ParamError, match="lambda_zero"):
        params.load(IbvsParams, PARAMS_FILE, {"lambda_zero": 0.05})


def test_the_adaptive_gain_converges_in_half_the_time_of_the_constant_one() -> None:
    """From 3.8 m ahead of the goal (kinematic model, the saturations on): the last pixels
    come quickly where the constant gain creeps."""

    def seconds_to_5px(ibvs: IbvsParams) -> float:
        q, dt = np.array([3.8, 0.0, 0.0, 0.0]), 0.01
        for step in range(int(100 / dt)):
            s = features(q)
            if corner_error_px(s) < 5.0:
                return step * dt
            v, omega, omega_p = ibvs_command(s, S_STAR, q[3], ROBOT.head_delta_m, ibvs, TAG_SIZE)
            q += dt * np.array([v * math.cos(q[2]), v * math.sin(q[2]), omega, omega_p])
        return math.inf

    constant = seconds_to_5px(params.replace(IBVS, gain="constant"))
    adaptive = seconds_to_5px(IBVS)
    assert adaptive < 0.5 * constant, (adaptive, constant)


def test_a_damped_inverse_keeps_corner_noise_out_of_the_base_and_head() -> None:
    """With the tag 6 m away, half a pixel of noise on the corners: the pseudo-inverse of
    L·J amplifies it along its weakest direction (the base one way, the head the other) into
    ω swinging by ~0.2 rad/s; the damped inverse (μ = 0.01) keeps it under a fifth of that,
    and its command without noise stays the pseudo-inverse's within the weak direction's
    share. Damping 0 is the pseudo-inverse exactly."""
    s = features(np.array([0.0, 0.3, 0.05, 0.0]))
    rng = np.random.default_rng(0)
    noisy = [s + rng.normal(0.0, 0.5 / ROBOT.camera_f_px, 8) for _ in range(200)]
    damped = params.replace(IBVS, damping=0.01)

    def spread(ibvs: IbvsParams) -> float:
        commands = [ibvs_command(n, S_STAR, 0.0, ROBOT.head_delta_m, ibvs, TAG_SIZE) for n in noisy]
        return float(np.std(np.array(commands)[:, 1]))

    assert spread(IBVS) > 0.1 and spread(damped) < spread(IBVS) / 5
    a = ibvs_command(s, S_STAR, 0.0, ROBOT.head_delta_m, IBVS, TAG_SIZE)
    b = ibvs_command(s, S_STAR, 0.0, ROBOT.head_delta_m, damped, TAG_SIZE)
    assert b[0] == pytest.approx(a[0])  # forward: the strong direction, untouched
    matrix = np.random.default_rng(1).normal(size=(8, 3))
    np.testing.assert_array_equal(damped_pinv(matrix, 0.0), np.linalg.pinv(matrix))


def test_saturations_are_applied() -> None:
    far = features(np.array([-10.0, 0.0, 0.4, 0.0]))
    q_dot = ibvs_command(far, S_STAR, 0.0, ROBOT.head_delta_m, IBVS, TAG_SIZE)
    assert np.any(np.isclose(np.abs(q_dot), IBVS.limits))
    assert np.all(np.abs(q_dot) <= IBVS.limits)


def test_robot_jacobian_matches_finite_differences_of_the_kinematics() -> None:
    """J·q̇ equals the camera's (lateral-left, forward, -yaw rate) in its heading frame."""
    rng = np.random.default_rng(7)
    h = 1e-7
    for _ in range(25):
        q = np.array([*rng.uniform(-2, 2, 2), *rng.uniform(-math.pi, math.pi, 2)])
        q_dot = rng.uniform(-1, 1, 3)
        v, omega, omega_p = q_dot
        q_next = q + h * np.array([v * math.cos(q[2]), v * math.sin(q[2]), omega, omega_p])
        c0, c1 = camera_pose(q), camera_pose(q_next)
        heading = c0[3]
        dx, dy = (c1[:2] - c0[:2]) / h
        lateral_left = -dx * math.sin(heading) + dy * math.cos(heading)
        forward = dx * math.cos(heading) + dy * math.sin(heading)
        measured = np.array([lateral_left, forward, -(c1[3] - c0[3]) / h])
        np.testing.assert_allclose(
            robot_jacobian(q[3], ROBOT.head_delta_m) @ q_dot, measured, atol=1e-6
        )


def test_interaction_matrix_predicts_feature_motion() -> None:
    """L·J·q̇ with the true depths equals the features' finite-difference rate."""
    q = np.array([1.0, 0.3, 0.1, -0.05])
    depth = world_to_camera(CORNERS, camera_pose(q))[:, 2]
    q_dot = np.array([0.2, 0.1, -0.05])
    h = 1e-6
    v, omega, omega_p = q_dot
    q_next = q + h * np.array([v * math.cos(q[2]), v * math.sin(q[2]), omega, omega_p])
    s_dot = (features(q_next) - features(q)) / h
    predicted = interaction_matrix(features(q), depth) @ robot_jacobian(q[3], ROBOT.head_delta_m)
    np.testing.assert_allclose(predicted @ q_dot, s_dot, atol=1e-5)


def test_depth_from_tag_size() -> None:
    q = np.array([3.0, 0.0, 0.0, 0.0])
    true_depth = TAG[0] - camera_pose(q)[0]
    assert depth_from_tag(features(q), TAG_SIZE) == pytest.approx(true_depth, rel=1e-6)
    estimated = params.replace(IBVS, depth="tag_size")
    q_dot = ibvs_command(features(q), S_STAR, 0.0, ROBOT.head_delta_m, estimated, TAG_SIZE)
    assert q_dot[0] > 0  # drives towards the tag


# Features no tag can give (issue 18): every corner at the centre, a flat quadrilateral, corners
# beyond any camera's view. Each is "no depth" and no command, never an exception.
NO_TAG = [
    np.zeros(8),
    np.array([0.1, 0.1, 0.1, 0.2, 0.1, 0.2, 0.1, 0.1]),
    np.array([-1e200, 0.0, -1e200, 0.1, 1e200, 0.1, 1e200, 0.0]),
]


@pytest.mark.parametrize("s", NO_TAG, ids=["zeros", "flat", "huge"])
def test_no_depth_from_features_no_tag_gives(s: np.ndarray) -> None:
    assert depth_from_tag(s, TAG_SIZE) is None


@pytest.mark.parametrize("ibvs", [IBVS, THESIS], ids=["tag_size", "fixed"])
@pytest.mark.parametrize("s", NO_TAG, ids=["zeros", "flat", "huge"])
def test_no_command_from_features_no_tag_gives(s: np.ndarray, ibvs: IbvsParams) -> None:
    q_dot = ibvs_command(s, S_STAR, 0.0, ROBOT.head_delta_m, ibvs, TAG_SIZE)
    assert q_dot.shape == (3,) and np.all(np.isnan(q_dot))
