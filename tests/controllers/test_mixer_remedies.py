"""The default profile's remedies (docs/design.md#profiles), each alone, on the pure mixer step."""

import math
from dataclasses import replace

import numpy as np
import pytest

from common import params
from common.camera import (
    corners_to_features,
    goal_camera_pose,
    project,
    tag_corners_world,
    world_to_camera,
)
from common.odometry import Odometry, base_motion, move_point
from common.robot import load_robot
from services.mixer.approach import (
    GoalEstimate,
    PostureGains,
    at_goal,
    carry_pose,
    goal_in_robot_frame,
    posture_command,
    update_goal,
)
from services.mixer.compose import step, transition
from services.mixer.guard import forward_blocked, in_corridor, scan_points, way_clear
from services.mixer.leave import (
    leave_with_progress,
    position_at_goal,
    stuck_on_circle,
    track_circle,
)
from services.mixer.limits import MAX_TICK_GAP, base_turns_for_head
from services.mixer.model import (
    PARAMS_FILE,
    CircleTrack,
    Goal,
    LeaveMemory,
    MixerInputs,
    MixerParams,
    MixerState,
)
from services.mixer.tracking import (
    TagEstimate,
    pan_towards,
    tag_in_robot_frame,
    tag_pose_in_camera,
    update_estimate,
)

ROBOT = load_robot()
DEFAULT = params.load(MixerParams, PARAMS_FILE, {"criterion": "fixed"})
THESIS = params.load(MixerParams, PARAMS_FILE, {"criterion": "fixed"}, profile="thesis")
TAG, TAG_YAW, TAG_SIZE = np.array([4.0, 1.0, 1.1]), math.pi, 0.5
S_STAR = np.array([-0.2, 0.2, -0.2, -0.2, 0.2, -0.2, 0.2, 0.2])
GOAL = Goal(S_STAR, ROBOT.camera_f_px, math.pi / 2, TAG_SIZE)
NAN2 = (math.nan, math.nan)


def features_from(x: float, y: float, heading: float, pan: float) -> np.ndarray:
    """The tag's 8 features seen by the robot at (x, y, heading) with its head at ``pan``."""
    d = ROBOT.head_delta_m
    camera = np.array(
        [x + d * math.cos(heading), y + d * math.sin(heading), ROBOT.camera_z_m, heading + pan]
    )
    pixels = project(
        world_to_camera(tag_corners_world(TAG, TAG_YAW, TAG_SIZE), camera),
        ROBOT.camera_f_px,
        ROBOT.camera_cx_px,
        ROBOT.camera_cy_px,
    )
    return corners_to_features(pixels, ROBOT.camera_f_px, ROBOT.camera_cx_px, ROBOT.camera_cy_px)


def wheels_for(forward: float, turn: float, start: Odometry) -> Odometry:
    half = turn * ROBOT.wheel_separation_m / 2
    return Odometry(
        start.left_rad + (forward - half) / ROBOT.wheel_radius_m,
        start.right_rad + (forward + half) / ROBOT.wheel_radius_m,
    )


def inputs(
    t=0.0,
    center=NAN2,
    n=0,
    head=0.0,
    ibvs=(0.3, 0.0, 0.0),
    spiral=(0.2, 0.4, 0.0),
    features=None,
    visible=False,
    odometry=None,
    points=None,
) -> MixerInputs:
    return MixerInputs(
        t,
        np.array(ibvs),
        np.array(spiral),
        center,
        n,
        head,
        features,
        visible,
        odometry,
        np.zeros((0, 2)) if points is None else points,
    )


def test_the_tag_is_placed_in_the_robot_frame_from_its_image() -> None:
    for pan in (0.0, 0.3, -0.2):
        point = tag_in_robot_frame(
            features_from(0.0, 0.0, 0.0, pan), pan, TAG_SIZE, ROBOT.head_delta_m
        )
        assert point == pytest.approx((TAG[0], TAG[1]), abs=1e-9)


def test_odometry_carries_the_estimate_along_the_base_motion() -> None:
    start = Odometry(1.0, 2.0)
    moved = wheels_for(0.5, 0.4, start)
    assert base_motion(start, moved, ROBOT) == pytest.approx((0.5, 0.4))
    # the base moved 0.5 m along an arc turning by 0.4 rad: where is (4, 1) now?
    x, y = move_point((4.0, 1.0), 0.5, 0.4)
    c, s = math.cos(0.2), math.sin(0.2)
    base = np.array([0.5 * c, 0.5 * s])
    world = np.array([4.0, 1.0]) - base
    expected = (
        math.cos(0.4) * world[0] + math.sin(0.4) * world[1],
        -math.sin(0.4) * world[0] + math.cos(0.4) * world[1],
    )
    assert (x, y) == pytest.approx(expected)


def test_tag_lost_while_the_base_turns_sends_the_head_to_the_predicted_bearing() -> None:
    odometry = Odometry(0.0, 0.0)
    seen = features_from(0.0, 0.0, 0.0, 0.0)
    state, out = step(
        MixerState(state=2),
        inputs(0.0, (0.75, math.pi / 2), 1, features=seen, visible=True, odometry=odometry),
        DEFAULT,
        GOAL,
        ROBOT,
    )
    bearing_before = math.atan2(TAG[1], TAG[0] - ROBOT.head_delta_m)
    turned = wheels_for(0.0, -0.5, odometry)  # the base turned 0.5 rad to the right
    state, out = step(
        state, inputs(0.3, (0.75, math.pi / 2), 1, odometry=turned), DEFAULT, GOAL, ROBOT
    )
    assert out.controller == "search"
    predicted = pan_towards(
        move_point((TAG[0], TAG[1]), 0.0, -0.5), ROBOT.head_delta_m, ROBOT.head_pan_limit_rad
    )
    assert predicted > bearing_before + 0.4  # the head must turn left to keep the tag
    # the head moves from its last command at its top speed over the time since (0.3 s,
    # counted up to MAX_TICK_GAP ticks)
    elapsed = min(0.3, MAX_TICK_GAP * DEFAULT.period_s)
    step_limit = ROBOT.head_max_pan_speed_radps * elapsed
    assert out.head_target == pytest.approx(min(predicted, step_limit), abs=0.05)


def test_search_sweeps_then_turns_the_base_and_only_then_gives_up() -> None:
    state, _ = step(
        MixerState(),
        inputs(0.0, features=S_STAR, visible=True, odometry=Odometry(0, 0)),
        DEFAULT,
        GOAL,
        ROBOT,
    )
    controllers, turns = set(), []
    t = 0.0
    while t < DEFAULT.search_timeout_s - 0.1:
        t += 0.1
        state, out = step(state, inputs(t, odometry=Odometry(0, 0)), DEFAULT, GOAL, ROBOT)
        controllers.add(out.controller)
        turns.append(out.omega)
        assert not out.target_lost and out.v == 0.0  # no stale IBVS motion
    assert controllers == {"search"}
    assert turns[0] == 0.0 and abs(turns[-1]) == pytest.approx(DEFAULT.search_turn_radps)
    state, out = step(
        state, inputs(DEFAULT.search_timeout_s, odometry=Odometry(0, 0)), DEFAULT, GOAL, ROBOT
    )
    assert out.target_lost


def test_the_thesis_profile_acts_on_stale_commands_and_gives_up_at_the_timeout() -> None:
    state, _ = step(MixerState(), inputs(0.0, features=S_STAR, visible=True), THESIS, GOAL, ROBOT)
    state, out = step(state, inputs(1.0, ibvs=(math.nan,) * 3), THESIS, GOAL, ROBOT)
    assert out.v == 0.3 and out.controller == "ibvs"
    state, out = step(state, inputs(THESIS.lost_timeout_s), THESIS, GOAL, ROBOT)
    assert out.target_lost


def test_stale_features_do_not_move_the_base_nor_end_the_spiral() -> None:
    _, out = step(MixerState(), inputs(0.0, ibvs=(math.nan,) * 3), DEFAULT, GOAL, ROBOT)
    assert (out.v, out.omega) == (0.0, 0.0)
    aligned_but_lost = inputs(0.0, (0.75, math.pi / 2), 1, head=0.0, visible=False)
    assert transition(2, aligned_but_lost, (0, 0, 0), DEFAULT, GOAL, ROBOT) == 2
    assert transition(2, aligned_but_lost, (0, 0, 0), THESIS, GOAL, ROBOT) == 3


def test_an_obstacle_ahead_in_state_3_sends_back_to_the_spiral() -> None:
    ahead = inputs(center=(0.4, 0.1), n=1)
    assert transition(3, ahead, (0.3, 0, 0), DEFAULT, GOAL, ROBOT) == 1
    assert transition(3, ahead, (0.3, 0, 0), THESIS, GOAL, ROBOT) == 3
    beside = inputs(center=(0.75, math.pi / 2), n=1)
    assert transition(3, beside, (0.3, 0, 0), DEFAULT, GOAL, ROBOT) == 3
    closing = inputs(center=(0.5, math.radians(60)), n=1)  # near, to the side, IBVS turns in
    assert transition(3, closing, (0.2, 0.2, 0), DEFAULT, GOAL, ROBOT) == 1
    passing = inputs(center=(0.58, math.radians(60)), n=1)  # passed at a safe distance
    assert transition(3, passing, (0.2, 0.0, 0), DEFAULT, GOAL, ROBOT) == 3
    behind = inputs(center=(0.5, math.radians(100)), n=1)  # near, but left behind
    assert transition(3, behind, (0.2, -0.25, 0), DEFAULT, GOAL, ROBOT) == 3


def test_no_obstacle_left_ends_the_spiral_after_clear_exit_s() -> None:
    turned = {"features": S_STAR + 0.05, "visible": True, "head": 0.5}  # not aligned: in 2
    state, out = step(MixerState(state=2), inputs(0.0, **turned), DEFAULT, GOAL, ROBOT)
    assert out.state == 2
    state, out = step(state, inputs(DEFAULT.clear_exit_s, **turned), DEFAULT, GOAL, ROBOT)
    assert out.state == 0
    _, out = step(MixerState(state=2), inputs(50.0, **turned), THESIS, GOAL, ROBOT)
    assert out.state == 2


def test_a_turn_that_never_reaches_alpha_star_counts_as_on_the_circle_after_a_while() -> None:
    """Round another robot circling too, the centre's bearing settles away from α*: after
    ``on_circle_after_s`` in state 1 the robot is in state 2 (where the leave rules apply),
    driving the same spiral command; the thesis stays in 1 for ever."""
    off_alpha = {"center": (1.0, math.radians(60)), "n": 1}  # |α| 30° from α* = 90°
    state, out = step(MixerState(state=1), inputs(0.0, **off_alpha), DEFAULT, GOAL, ROBOT)
    assert out.state == 1 and state.turn_since_s == 0.0
    before = DEFAULT.on_circle_after_s - 0.01
    state, out = step(state, inputs(before, **off_alpha), DEFAULT, GOAL, ROBOT)
    assert out.state == 1 and state.turn_since_s == 0.0
    spiral_command = (out.v, out.omega)
    state, out = step(state, inputs(DEFAULT.on_circle_after_s, **off_alpha), DEFAULT, GOAL, ROBOT)
    assert out.state == 2 and state.turn_since_s is None
    assert (out.v, out.omega) == spiral_command  # the drive is the spiral's in both
    thesis = MixerState(state=1)
    for t in (0.0, 50.0, 100.0):
        thesis, out = step(thesis, inputs(t, **off_alpha), THESIS, GOAL, ROBOT)
        assert out.state == 1


def test_prediction_enters_only_when_near() -> None:
    prediction = params.replace(DEFAULT, criterion="prediction")
    far, near = inputs(center=(2.5, 0.0), n=1), inputs(center=(1.2, 0.0), n=1)
    assert transition(0, far, (0.3, 0, 0), prediction, GOAL, ROBOT) == 0
    assert transition(0, near, (0.3, 0, 0), prediction, GOAL, ROBOT) == 1
    thesis = params.replace(THESIS, criterion="prediction")
    assert transition(0, far, (0.3, 0, 0), thesis, GOAL, ROBOT) == 1


def wall_points(x: float) -> np.ndarray:
    """A wall across the path at ``x`` (m), as laser returns."""
    return np.column_stack([np.full(41, x), np.linspace(-1, 1, 41)])


def test_guard_blocks_forward_motion_into_what_the_laser_sees() -> None:
    r, margin = ROBOT.footprint_radius_m, DEFAULT.guard_margin_m
    args = (r, margin, ROBOT.max_linear_accel_mps2, DEFAULT.guard_latency_s)
    assert forward_blocked(wall_points(r + 0.1), 0.3, 0.0, *args)
    assert not forward_blocked(wall_points(1.5), 0.3, 0.0, *args)
    assert not forward_blocked(wall_points(r + 0.1), 0.0, 0.5, *args)  # turning in place
    assert not forward_blocked(-wall_points(r + 0.02), 0.3, 0.0, *args)  # leaving it behind
    _, out = step(
        MixerState(),
        inputs(features=S_STAR, visible=True, points=wall_points(r + 0.1)),
        DEFAULT,
        GOAL,
        ROBOT,
    )
    assert out.guard and out.v == 0.0
    _, out = step(
        MixerState(),
        inputs(features=S_STAR, visible=True, points=wall_points(r + 0.1)),
        THESIS,
        GOAL,
        ROBOT,
    )
    assert not out.guard and out.v == 0.3


def test_scan_points_are_in_the_robot_frame() -> None:
    ranges = np.array([1.0, np.inf, np.nan, 0.01, 2.0])
    points = scan_points(ranges, -math.pi / 2, math.pi / 4, 0.05, 10.0, ROBOT.laser_x_m)
    assert points == pytest.approx(
        np.array([[ROBOT.laser_x_m, -1.0], [ROBOT.laser_x_m, 2.0]]), abs=1e-9
    )


def test_every_command_within_the_robots_limits() -> None:
    wild = inputs(features=S_STAR, visible=True, ibvs=(3.0, -4.0, 9.0))
    _, out = step(MixerState(), wild, DEFAULT, GOAL, ROBOT)
    assert abs(out.v) <= ROBOT.max_linear_mps and abs(out.omega) <= ROBOT.max_angular_radps
    assert abs(out.head_target) <= ROBOT.head_max_pan_speed_radps * DEFAULT.period_s + 1e-12
    _, out = step(MixerState(), wild, THESIS, GOAL, ROBOT)
    assert out.v == 3.0


def test_estimate_without_features_follows_the_odometry() -> None:
    start = update_estimate(
        TagEstimate(), 0.0, Odometry(0, 0), features_from(0.0, 0.0, 0.0, 0.0), 0.0, TAG_SIZE, ROBOT
    )
    later = update_estimate(
        start, 1.0, wheels_for(1.0, 0.0, Odometry(0, 0)), None, 0.0, TAG_SIZE, ROBOT
    )
    assert later.point == pytest.approx((TAG[0] - 1.0, TAG[1]), abs=0.02)
    assert later.seen_s == 0.0


def test_the_base_turns_for_a_head_at_its_stop() -> None:
    limit = ROBOT.head_pan_limit_rad
    assert base_turns_for_head(0.1, -0.2, -limit, ROBOT) == pytest.approx((-0.1, 0.0))
    assert base_turns_for_head(0.1, 0.2, -limit, ROBOT) == (0.1, 0.2)  # back from the stop
    assert base_turns_for_head(0.1, -0.2, 0.0, ROBOT) == (0.1, -0.2)  # nowhere near it


def run_lagging_head(mixer: MixerParams, lag_ticks: int, ticks: int, omega_p: float) -> float:
    """Steps the mixer in IBVS mode asking the head for ``omega_p`` while the measured pan is
    the command of ``lag_ticks`` ticks ago (the transport delay of realtime); the last
    command sent."""
    state, sent = MixerState(), [0.0]
    for k in range(ticks):
        measured = sent[max(len(sent) - 1 - lag_ticks, 0)]
        tick = inputs(k * mixer.period_s, head=measured, ibvs=(0.0, 0.0, omega_p))
        tick = replace(tick, features=S_STAR, tag_visible=True)
        state, out = step(state, tick, mixer, GOAL, ROBOT)
        sent.append(out.head_target)
    return sent[-1]


def test_the_head_command_integrates_despite_a_lagging_measurement() -> None:
    """A head that follows its commands two ticks late still turns at ω_p (1 s ⇒ ω_p·1 s);
    the seed's "measured + ω_p/hz" turns it at a third of that."""
    no_remedy = replace(DEFAULT, head_integrates_command=False)
    assert run_lagging_head(DEFAULT, 2, 101, 0.2) == pytest.approx(0.2, abs=0.005)
    assert run_lagging_head(no_remedy, 2, 101, 0.2) == pytest.approx(0.2 / 3, abs=0.005)


def test_a_head_that_cannot_follow_resyncs_to_the_measured_angle() -> None:
    """Blocked at 0 (say, on its stop), the command never runs further ahead than
    head_resync_deg plus a tick's travel."""
    state = MixerState()
    for k in range(200):
        tick = replace(
            inputs(k * DEFAULT.period_s, ibvs=(0.0, 0.0, 0.25)), features=S_STAR, tag_visible=True
        )
        state, out = step(state, tick, DEFAULT, GOAL, ROBOT)
        assert out.head_target <= math.radians(DEFAULT.head_resync_deg) + 0.25 * DEFAULT.period_s


def goal_seen_from(x: float, y: float, heading: float) -> tuple[float, float, float]:
    """The goal base pose (the camera GOAL.standoff_m in front of TAG) in the frame of a robot
    at (x, y, heading)."""
    camera = goal_camera_pose(TAG, TAG_YAW, GOAL.standoff_m, ROBOT.camera_z_m)
    d = ROBOT.head_delta_m
    gx, gy = camera[0] - d * math.cos(camera[3]), camera[1] - d * math.sin(camera[3])
    c, s = math.cos(heading), math.sin(heading)
    dx, dy = gx - x, gy - y
    return c * dx + s * dy, -s * dx + c * dy, math.remainder(camera[3] - heading, math.tau)


@pytest.mark.parametrize(
    "pose",
    [(0.0, 0.0, 0.0, 0.2), (1.0, -1.0, 1.2, -0.9), (2.5, 0.3, 0.8, -1.3), (3.5, 2.5, 0.0, -1.3)],
)
def test_the_goal_pose_is_placed_from_the_tags_corners(pose) -> None:
    x, y, heading, pan = pose
    placed = goal_in_robot_frame(
        features_from(x, y, heading, pan), pan, TAG_SIZE, GOAL.standoff_m, ROBOT.head_delta_m
    )
    assert placed == pytest.approx(goal_seen_from(x, y, heading), abs=1e-6)


@pytest.mark.parametrize(
    "goal", [(1.0, 0.0, 0.0), (0.2, 0.8, -1.6), (-0.5, 0.3, 0.5), (0.3, -0.7, 1.5), (-1, -1, 3.0)]
)
def test_the_posture_law_brings_a_unicycle_to_the_goal_forward_only(goal) -> None:
    gains, dt = (
        PostureGains(DEFAULT.pose_gain_rho, DEFAULT.pose_gain_alpha, DEFAULT.pose_gain_beta),
        0.01,
    )
    handoff = (DEFAULT.pose_handoff_m, math.radians(DEFAULT.pose_handoff_deg))
    target = goal
    for _ in range(int(60 / dt)):
        if at_goal(target, *handoff):
            return
        v, omega = posture_command(target, gains, DEFAULT.pose_handoff_m)
        assert v >= 0.0
        v = min(v, ROBOT.max_linear_mps)
        omega = float(np.clip(omega, -ROBOT.max_angular_radps, ROBOT.max_angular_radps))
        target = carry_pose(target, v * dt, omega * dt)
    pytest.fail(f"not at the goal after 60 s: {target}")


def test_on_the_goal_position_the_posture_law_turns_in_place_to_its_heading() -> None:
    """The base on the goal's position, 60° off its heading, the estimate jittering by 2 cm:
    the polar law's α (the bearing of a point under the base) flips with the jitter and ω
    with it, between the base's limits; within pose_handoff_m the base turns in place,
    steadily, to the heading, and the approach hands over."""
    gains, handoff_m = DEFAULT.posture_gains, DEFAULT.pose_handoff_m
    jitter = [(0.02, 0.01), (-0.015, 0.02), (0.01, -0.02), (-0.02, -0.01)]
    heading = math.radians(60.0)
    polar = [limited(*posture_command((x, y, heading), gains))[1] for x, y in jitter]
    assert max(polar) > 0.5 and min(polar) < -0.5  # bang-bang on the noise
    in_place = [posture_command((x, y, heading), gains, handoff_m) for x, y in jitter]
    assert all(v == 0.0 and omega == pytest.approx(gains.alpha * heading) for v, omega in in_place)
    target, dt = (0.02, 0.01, heading), 0.01
    for _ in range(int(10 / dt)):
        if at_goal(target, handoff_m, math.radians(DEFAULT.pose_handoff_deg)):
            return
        v, omega = limited(*posture_command(target, gains, handoff_m))
        target = carry_pose(target, v * dt, omega * dt)
    pytest.fail(f"not turned to the goal's heading in 10 s: {target}")


def test_turning_in_place_the_base_stays_on_the_goal_position_through_the_estimates_jitter() -> (
    None
):
    """On the goal's position, 40° off its heading: the mixer turns the base in place. The
    estimate then jitters 0.15 m off (past pose_handoff_m, within twice it): it keeps
    turning in place, where without the hysteresis the polar law would take one tick."""
    odometry = Odometry(0.0, 0.0)
    heading = math.radians(40.0)
    state = MixerState(goal_pose=GoalEstimate((0.05, 0.0, heading), odometry), approaching=True)
    tick = replace(inputs(0.0, head=0.3), odometry=odometry)
    state, out = step(state, tick, DEFAULT, GOAL, ROBOT)
    assert state.turning_in_place and out.v == 0.0
    assert out.omega == pytest.approx(DEFAULT.pose_gain_alpha * heading)
    jittered = replace(state, goal_pose=GoalEstimate((-0.15, 0.02, heading), odometry))
    state, out = step(jittered, replace(tick, t_s=0.01), DEFAULT, GOAL, ROBOT)
    assert state.turning_in_place and out.v == 0.0
    assert out.omega == pytest.approx(DEFAULT.pose_gain_alpha * heading)
    fresh = replace(jittered, turning_in_place=False)  # not yet turning: the polar law
    _, polar = step(fresh, replace(tick, t_s=0.01), DEFAULT, GOAL, ROBOT)
    assert polar.omega != pytest.approx(DEFAULT.pose_gain_alpha * heading)


def limited(v: float, omega: float) -> tuple[float, float]:
    return (
        float(np.clip(v, -ROBOT.max_linear_mps, ROBOT.max_linear_mps)),
        float(np.clip(omega, -ROBOT.max_angular_radps, ROBOT.max_angular_radps)),
    )


def test_a_head_pinned_on_its_stop_starts_the_pose_approach_which_survives_losing_the_tag() -> None:
    """Beside the tag, the head on its stop: IBVS drives for pose_approach_after_s, then the
    posture law towards the goal placed from the corners; once the tag is out of view the leg
    goes on towards the goal carried by odometry, with no search."""
    pan, odometry = -ROBOT.head_pan_limit_rad, Odometry(0.0, 0.0)
    seen = features_from(3.5, 2.5, 0.0, pan)
    ibvs = (0.05, 0.0, -0.1)
    tick = replace(inputs(0.0, head=pan, ibvs=ibvs, features=seen, visible=True), odometry=odometry)
    state, out = step(MixerState(), tick, DEFAULT, GOAL, ROBOT)
    assert out.v == pytest.approx(0.05)  # IBVS's, until the head has been pinned long enough
    tick = replace(tick, t_s=DEFAULT.pose_approach_after_s)
    state, out = step(state, tick, DEFAULT, GOAL, ROBOT)
    goal = goal_in_robot_frame(seen, pan, TAG_SIZE, GOAL.standoff_m, ROBOT.head_delta_m)
    assert (out.v, out.omega) == pytest.approx(
        limited(*posture_command(goal, DEFAULT.posture_gains, DEFAULT.pose_handoff_m))
    )
    assert out.v != pytest.approx(0.05)
    moved = wheels_for(0.2, 0.3, odometry)
    lost = replace(tick, t_s=tick.t_s + 0.5, features=None, tag_visible=False, odometry=moved)
    state, out = step(state, lost, DEFAULT, GOAL, ROBOT)
    assert not out.searching
    carried = carry_pose(goal, 0.2, 0.3)
    assert (out.v, out.omega) == pytest.approx(
        limited(*posture_command(carried, DEFAULT.posture_gains, DEFAULT.pose_handoff_m))
    )
    _, thesis_out = step(MixerState(), tick, THESIS, GOAL, ROBOT)
    assert thesis_out.v == pytest.approx(0.05)  # the thesis profile has no pose approach


def test_the_pose_approach_gives_the_image_back_to_ibvs_at_the_goal() -> None:
    camera = goal_camera_pose(TAG, TAG_YAW, GOAL.standoff_m, ROBOT.camera_z_m)
    d = ROBOT.head_delta_m
    x, y = camera[0] - d * math.cos(camera[3]), camera[1] - d * math.sin(camera[3])
    seen = features_from(x, y, camera[3], 0.0)  # the robot on the goal pose, the head straight
    odometry = Odometry(0.0, 0.0)
    state = MixerState(goal_pose=GoalEstimate((0.5, 0.0, 0.0), odometry), approaching=True)
    tick = replace(
        inputs(0.0, ibvs=(0.01, 0.02, 0.0), features=seen, visible=True), odometry=odometry
    )
    state, out = step(state, tick, DEFAULT, GOAL, ROBOT)
    assert not state.approaching
    assert (out.v, out.omega) == pytest.approx((0.01, 0.02))


def test_the_circle_is_left_for_the_goal_when_the_base_heads_at_it_down_a_clear_corridor() -> None:
    """State 2, the tag out of view: the goal known from an earlier detection lies straight
    ahead. With nothing in the corridor the mixer leaves for it (state 3, the pose approach);
    with a return 1 m ahead in it, or in the thesis profile, it stays on the circle."""
    odometry = Odometry(0.0, 0.0)
    state = MixerState(state=2, goal_pose=GoalEstimate((3.0, 0.05, 0.5), odometry))
    tick = replace(inputs(0.0, (0.75, math.pi / 2), 1, head=0.5), odometry=odometry)
    left, out = step(state, tick, DEFAULT, GOAL, ROBOT)
    assert (out.state, left.approaching) == (3, True)
    assert (out.v, out.omega) == pytest.approx(
        limited(*posture_command((3.0, 0.05, 0.5), DEFAULT.posture_gains, DEFAULT.pose_handoff_m))
    )
    blocked = replace(tick, points=np.array([[1.0, 0.1], [0.0, 0.75]]))
    assert step(state, blocked, DEFAULT, GOAL, ROBOT)[1].state == 2
    aside = replace(state, goal_pose=GoalEstimate((3.0, 1.0, 0.5), odometry))
    assert step(aside, tick, DEFAULT, GOAL, ROBOT)[1].state == 2
    assert step(state, tick, THESIS, GOAL, ROBOT)[1].state == 2


def test_the_circle_is_left_when_it_passes_by_the_goal() -> None:
    """State 2 with the goal 0.4 m to the right and behind the heading: leave for it (the
    pose approach turns in place towards it); 1 m away, or in the thesis profile, stay."""
    odometry = Odometry(0.0, 0.0)
    tick = replace(inputs(0.0, (0.75, math.pi / 2), 1, head=0.5), odometry=odometry)
    by = MixerState(state=2, goal_pose=GoalEstimate((-0.1, -0.38, 0.0), odometry))
    left, out = step(by, tick, DEFAULT, GOAL, ROBOT)
    assert (out.state, left.approaching) == (3, True)
    assert out.v == 0.0 and out.omega < 0
    far = replace(by, goal_pose=GoalEstimate((-0.3, -0.95, 0.0), odometry))
    assert step(far, tick, DEFAULT, GOAL, ROBOT)[1].state == 2
    assert step(by, tick, THESIS, GOAL, ROBOT)[1].state == 2


def post_points(x: float, y: float, radius: float = 0.1) -> np.ndarray:
    """A post at (x, y) as laser returns: its near half circle."""
    angles = np.linspace(math.pi / 2, 3 * math.pi / 2, 9)
    return np.column_stack([x + radius * np.cos(angles), y + radius * np.sin(angles)])


def test_an_ibvs_state_enters_the_spiral_only_for_an_obstacle_in_the_way_to_the_goal() -> None:
    prediction = params.replace(DEFAULT, criterion="prediction")
    post = post_points(0.6, 0.1)
    near = inputs(center=(0.5, 0.1), n=1, points=post)  # within ibvs_safety_m, ahead, nearer
    home = Odometry(0.0, 0.0)
    behind_it = GoalEstimate((1.5, 0.0, 0.0), home)  # the post between the robot and the goal
    before_it = GoalEstimate((0.4, 0.1, 0.0), home)  # the goal this side of the post
    aside = GoalEstimate((-0.5, -2.5, 0.0), home)  # the way to the goal leads off, right
    for mixer in (DEFAULT, prediction):
        for machine in (0, 3):
            assert transition(machine, near, (0.3, 0, 0), mixer, GOAL, ROBOT, behind_it) == 1
            assert transition(machine, near, (0.3, 0, 0), mixer, GOAL, ROBOT, before_it) != 1
            assert transition(machine, near, (0.3, 0, 0), mixer, GOAL, ROBOT, aside) != 1
            assert transition(machine, near, (0.3, 0, 0), mixer, GOAL, ROBOT) == 1
    thesis = params.replace(THESIS, criterion="prediction")
    assert transition(0, near, (0.3, 0, 0), thesis, GOAL, ROBOT, before_it) == 1


def test_table_legs_either_side_of_the_way_keep_it_blocked() -> None:
    """A 1.6 m table across the way, seen as its legs only (0.74 m either side): the way
    under its top is not clear, so the spiral still takes the robot round it."""
    legs = np.vstack([post_points(x, y, 0.03) for x in (1.0, 1.88) for y in (-0.74, 0.74)])
    near = inputs(center=(1.2, -0.66), n=1, points=legs)
    goal = GoalEstimate((3.5, 0.0, 0.0), Odometry(0.0, 0.0))
    prediction = params.replace(DEFAULT, criterion="prediction")
    assert transition(0, near, (0.3, 0, 0), prediction, GOAL, ROBOT, goal) == 1
    assert way_clear(legs, (3.5, 0.0), 0.5)  # what a footprint-wide way would say


def test_turning_in_place_enters_no_spiral() -> None:
    prediction = params.replace(DEFAULT, criterion="prediction")
    ahead = inputs(center=(0.5, 0.0), n=1, points=post_points(0.6, 0.0))
    for mixer in (DEFAULT, prediction):
        assert transition(0, ahead, (0.0, 0.4, 0), mixer, GOAL, ROBOT) == 0
        assert transition(0, ahead, (0.2, 0.4, 0), mixer, GOAL, ROBOT) == 1
    thesis = params.replace(THESIS, criterion="prediction")
    assert transition(0, ahead, (0.0, 0.4, 0), thesis, GOAL, ROBOT) == 0  # d(t_s) = d: literal
    searching = inputs(center=(0.5, 0.0), n=1, ibvs=(math.nan,) * 3, points=post_points(0.6, 0.0))
    _, out = step(MixerState(last_seen_s=-20.0), searching, DEFAULT, GOAL, ROBOT)
    assert out.searching and out.state == 0
    assert out.v == 0.0 and out.omega != 0.0


def test_the_pose_approach_leg_is_judged_on_its_own_command() -> None:
    """While the leg runs, an obstacle ahead sends the robot to the spiral though IBVS,
    which is not driving, says stand still."""
    home = Odometry(0.0, 0.0)
    goal = GoalEstimate((2.0, 0.0, 0.0), home)
    ahead = inputs(center=(0.5, 0.0), n=1, ibvs=(0.0, 0.0, 0.0), odometry=home)
    ahead = replace(ahead, points=post_points(0.6, 0.0))
    leg = MixerState(state=3, approaching=True, goal_pose=goal, last_seen_s=0.0)
    _, out = step(leg, ahead, DEFAULT, GOAL, ROBOT)
    assert out.state == 1
    _, out = step(replace(leg, approaching=False), ahead, DEFAULT, GOAL, ROBOT)
    assert out.state == 3


# Payloads that decode yet no algorithm can take (issue 18): features no tag gives, a centre
# with an infinite bearing. The decoders refuse them (tests/common/test_payload_limits.py);
# the algorithms take them as "no measurement" all the same, never raising.
ZERO_FEATURES = np.zeros(8)


def test_features_no_tag_gives_place_no_tag_and_no_goal() -> None:
    assert tag_in_robot_frame(ZERO_FEATURES, 0.0, TAG_SIZE, ROBOT.head_delta_m) is None
    assert tag_pose_in_camera(ZERO_FEATURES, TAG_SIZE) is None
    assert goal_in_robot_frame(ZERO_FEATURES, 0.0, TAG_SIZE, 1.0, ROBOT.head_delta_m) is None
    odometry = Odometry(0.0, 0.0)
    known = TagEstimate((3.0, 1.0), 0.0, odometry)
    kept = update_estimate(known, 0.1, odometry, ZERO_FEATURES, 0.0, TAG_SIZE, ROBOT)
    assert kept.point == pytest.approx((3.0, 1.0)) and kept.seen_s == 0.0
    goal = GoalEstimate((2.0, 0.5, 0.1), odometry)
    carried = update_goal(goal, odometry, ZERO_FEATURES, 0.0, TAG_SIZE, 1.0, ROBOT)
    assert carried is not None and carried.pose == pytest.approx(goal.pose)


def test_the_mixer_takes_features_no_tag_gives() -> None:
    state, odometry = MixerState(), Odometry(0.0, 0.0)
    for t in (0.0, 0.01):
        state, out = step(
            state,
            inputs(t=t, features=ZERO_FEATURES, visible=True, odometry=odometry),
            DEFAULT,
            GOAL,
            ROBOT,
        )
    assert math.isfinite(out.v) and math.isfinite(out.omega) and math.isfinite(out.head_target)


def test_a_centre_with_an_infinite_bearing_is_no_obstacle() -> None:
    assert not in_corridor(0.5, math.inf, 0.4, 1.0)
    for mixer in (DEFAULT, THESIS, replace(DEFAULT, criterion="prediction")):
        for start in range(4):
            _, out = step(
                MixerState(state=start),
                inputs(center=(0.5, math.inf), n=1, odometry=Odometry(0.0, 0.0)),
                mixer,
                GOAL,
                ROBOT,
            )
            assert math.isfinite(out.v)


def test_the_robots_place_in_the_goal_frame() -> None:
    """The goal 3 m ahead and 1 m left, facing the robot's left: in the goal's frame the robot
    stands 1 m behind it and 3 m to its left, (-1, 3), at the goal's distance."""
    here = position_at_goal(GoalEstimate((3.0, 1.0, math.pi / 2), Odometry(0.0, 0.0)))
    assert here == pytest.approx((-1.0, 3.0))
    assert math.hypot(*here) == pytest.approx(math.hypot(3.0, 1.0))


def goal_from(place: tuple[float, float]) -> GoalEstimate:
    """The goal pose seen by a robot at ``place`` in the goal's frame, heading along its x."""
    return GoalEstimate((-place[0], -place[1], 0.0), Odometry(0.0, 0.0))


def test_a_second_leave_at_the_same_place_is_a_loop_and_then_a_leave_needs_progress() -> None:
    first, again, round_it, nearer = (-2.8, 0.5), (-2.78, 0.45), (-2.0, 1.9), (-2.2, 0.3)
    ok, memory = leave_with_progress(LeaveMemory(), goal_from(first), 10.0, DEFAULT)
    assert ok and memory.points == (pytest.approx(first),) and memory.needs_m is None
    ok, memory = leave_with_progress(memory, goal_from(again), 20.0, DEFAULT)
    needs = math.hypot(*first) - DEFAULT.loop_progress_m
    assert not ok and memory.needs_m == pytest.approx(needs) and memory.since_s == 20.0
    # elsewhere on the way round, no nearer than that: still held
    ok, memory = leave_with_progress(memory, goal_from(round_it), 25.0, DEFAULT)
    assert not ok and math.hypot(*round_it) >= needs and memory.since_s == 20.0
    # nearer the goal by the progress: it may leave, and is remembered
    ok, memory = leave_with_progress(memory, goal_from(nearer), 30.0, DEFAULT)
    assert ok and memory.points[-1] == pytest.approx(nearer)


def test_the_need_for_progress_lapses_and_spares_the_goals_neighbourhood() -> None:
    held = LeaveMemory(points=((-2.8, 0.5),), needs_m=2.5, since_s=0.0)
    assert not leave_with_progress(held, goal_from((-2.8, 0.5)), DEFAULT.loop_hold_s - 1, DEFAULT)[
        0
    ]
    ok, memory = leave_with_progress(held, goal_from((-2.8, 0.5)), DEFAULT.loop_hold_s, DEFAULT)
    assert ok and memory.needs_m is None and len(memory.points) == 1
    by_the_goal = LeaveMemory(points=((-0.3, 0.1),), needs_m=0.1, since_s=0.0)
    assert leave_with_progress(by_the_goal, goal_from((-0.3, 0.12)), 1.0, DEFAULT)[0]
    assert leave_with_progress(held, None, 1.0, DEFAULT) == (True, held)  # no goal known


def test_a_loop_keeps_the_robot_on_the_circle_in_the_default_profile_only() -> None:
    """The leave for the goal down a clear corridor (the test above), where the robot left
    before: the default profile stays on the circle; without the rule it leaves."""
    odometry = Odometry(0.0, 0.0)
    goal_pose = GoalEstimate((3.0, 0.05, 0.5), odometry)
    before = LeaveMemory(points=(position_at_goal(goal_pose),))
    state = MixerState(state=2, goal_pose=goal_pose, leaves=before)
    tick = replace(inputs(0.0, (0.75, math.pi / 2), 1, head=0.5), odometry=odometry)
    held, out = step(state, tick, DEFAULT, GOAL, ROBOT)
    assert (out.state, held.approaching) == (2, False) and held.leaves.needs_m is not None
    no_rule = params.replace(DEFAULT, loop_radius_m=0.0)
    assert step(state, tick, no_rule, GOAL, ROBOT)[1].state == 3


def wheels_on_circle(radius_m: float, v_mps: float, t_s: float) -> Odometry:
    """The wheel angles after driving ``t_s`` at ``v_mps`` round a circle of ``radius_m``
    (turning left)."""
    omega = v_mps / radius_m
    half = omega * ROBOT.wheel_separation_m / 2
    return Odometry(
        (v_mps - half) * t_s / ROBOT.wheel_radius_m, (v_mps + half) * t_s / ROBOT.wheel_radius_m
    )


def drive_circle(radius_m: float, seconds: float, machine: int = 2) -> CircleTrack:
    """The path tracked while the base drives a circle at the spiral's 0.2 m/s, ticks of 0.01 s."""
    track = CircleTrack()
    for k in range(int(seconds * 100) + 1):
        t = k / 100
        track = track_circle(track, machine, wheels_on_circle(radius_m, 0.2, t), t, DEFAULT, ROBOT)
    return track


def test_the_circle_is_tracked_by_the_wheels_sampled_and_kept_over_its_window() -> None:
    track = drive_circle(0.5, 40.0)
    # the pose from the wheels lies on the circle of 0.5 m about (0, 0.5), turned by v·t/r
    x, y, heading = track.pose
    assert math.hypot(x, y - 0.5) == pytest.approx(0.5, abs=1e-6)
    assert heading == pytest.approx(0.2 * 40.0 / 0.5, abs=1e-6)
    times = [sample[0] for sample in track.samples]
    assert times[-1] == pytest.approx(40.0)
    assert times[-1] - times[0] <= DEFAULT.stuck_window_s
    assert np.diff(times) == pytest.approx(DEFAULT.stuck_sample_s)
    # off the circle (any state but 2) or without wheels, the path starts again
    assert track_circle(track, 3, Odometry(0.0, 0.0), 40.01, DEFAULT, ROBOT) == CircleTrack()
    assert track_circle(track, 2, None, 40.01, DEFAULT, ROBOT) == CircleTrack()


def seen_from(track: CircleTrack, point: tuple[float, float]) -> np.ndarray:
    """A return at ``point`` of the path's frame, in the robot frame at the path's end."""
    x, y, heading = track.pose
    dx, dy = point[0] - x, point[1] - y
    c, s = math.cos(heading), math.sin(heading)
    return np.array([[c * dx + s * dy, -s * dx + c * dy]])


def test_a_small_circle_round_nothing_is_stuck_one_round_an_obstacle_is_not() -> None:
    window, none = DEFAULT.stuck_window_s, np.zeros((0, 2))
    in_place = drive_circle(0.4, window)  # circling free space: the robot turns about itself
    assert stuck_on_circle(in_place, none, window, DEFAULT)
    too_soon = drive_circle(0.4, window - 1.0)
    assert not stuck_on_circle(too_soon, none, window - 1.0, DEFAULT)
    # a return near the middle: the circle goes round it
    assert not stuck_on_circle(in_place, seen_from(in_place, (0.0, 0.5)), window, DEFAULT)
    assert stuck_on_circle(in_place, seen_from(in_place, (0.0, 1.4)), window, DEFAULT)
    # round a post 0.1 m in radius at d* = 0.75 m: a circle of 0.85 m, the post at its middle
    round_a_post = drive_circle(0.1 + 0.75, window)
    post = seen_from(round_a_post, (0.0, 0.85 - 0.1))
    assert not stuck_on_circle(round_a_post, post, window, DEFAULT)
    # a wide circle is never stuck, free middle or not
    assert not stuck_on_circle(drive_circle(1.2, window), none, window, DEFAULT)
    assert not stuck_on_circle(CircleTrack(), none, window, DEFAULT)


def test_stuck_on_the_circle_leaves_even_after_a_loop_in_the_default_profile_only() -> None:
    """A loop holds the robot on the circle (the test above); stuck there, it leaves for the
    goal all the same, and the path starts again. The thesis profile has no such rule."""
    window = DEFAULT.stuck_window_s
    odometry = wheels_on_circle(0.4, 0.2, window)
    goal_pose = GoalEstimate((3.0, 1.5, 0.5), odometry)
    held = LeaveMemory(points=(position_at_goal(goal_pose),), needs_m=0.5, since_s=window - 1)
    state = MixerState(state=2, goal_pose=goal_pose, leaves=held, circle=drive_circle(0.4, window))
    tick = replace(inputs(window + 0.01, (0.75, math.pi / 2), 1, head=0.5), odometry=odometry)
    new, out = step(state, tick, DEFAULT, GOAL, ROBOT)
    assert (out.state, new.approaching, new.circle) == (3, True, CircleTrack())
    no_rule = params.replace(DEFAULT, stuck_window_s=0.0)
    assert step(state, tick, no_rule, GOAL, ROBOT)[1].state == 2
    thesis = params.load(MixerParams, PARAMS_FILE, {"criterion": "fixed"}, "thesis")
    assert thesis.stuck_window_s == 0
