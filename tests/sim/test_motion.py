"""Actuation: base and head follow their commands within the robot's limits (docs/design.md#robot),
and the camera moves as the IBVS robot Jacobian predicts (docs/design.md#ibvs, App. E)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sim_bridge.scenario import load_scenario


def drive(sim, v: float, omega: float, seconds: float, resend: bool = True) -> list:
    """Send (v, ω) every tick for ``seconds`` (once at the start unless ``resend``)."""
    ticks = []
    sim.set_cmd_vel(v, omega)
    for _ in range(round(seconds / sim.params.control_period_s)):
        if resend:
            sim.set_cmd_vel(v, omega)
        ticks.append(sim.step())
    return ticks


def settle(sim, seconds: float = 1.0) -> list:
    return drive(sim, 0.0, 0.0, seconds)


def peak_rate(values: np.ndarray, sim, window_s: float = 0.1) -> float:
    """The largest |d values / dt| over windows of ``window_s`` (s)."""
    n = round(window_s / sim.params.control_period_s)
    return float(np.abs(values[n:] - values[:-n]).max() / window_s)


@pytest.fixture
def empty(make_sim):
    return make_sim(load_scenario("empty"))


def test_driving_0p2_for_5s_moves_1m(empty) -> None:
    drive(empty, 0.2, 0.0, 5.0)
    x, y, yaw = settle(empty)[-1].truth.pose
    assert x == pytest.approx(1.0, abs=0.02)
    assert abs(y) < 1e-3 and abs(yaw) < 1e-3
    assert empty.truth().velocity == pytest.approx([0.0, 0.0], abs=1e-3)


def test_turning_0p5_for_pi_s_turns_90deg(empty) -> None:
    drive(empty, 0.0, 0.5, math.pi)
    x, y, yaw = settle(empty)[-1].truth.pose
    assert math.degrees(yaw) == pytest.approx(90.0, abs=2.0)
    assert math.hypot(x, y) < 0.01  # on the spot


def test_base_speed_and_acceleration_limits(empty, robot) -> None:
    ticks = drive(empty, 5.0, 0.0, 2.0) + settle(empty)
    v = np.array([t.truth.velocity[0] for t in ticks])
    assert v.max() == pytest.approx(robot.max_linear_mps, rel=0.02)  # a brief overshoot
    assert peak_rate(v, empty) < 1.1 * robot.max_linear_accel_mps2
    ticks = drive(empty, 0.0, -5.0, 2.0) + settle(empty)
    omega = np.array([t.truth.velocity[1] for t in ticks])
    assert omega.min() == pytest.approx(-robot.max_angular_radps, rel=0.02)
    assert peak_rate(omega, empty) < 1.1 * robot.max_angular_accel_radps2


def test_cmd_vel_timeout_stops_the_base(empty, robot) -> None:
    """One command, never repeated: after cmd_vel_timeout_s the base decelerates to rest."""
    ticks = drive(empty, 0.5, 0.0, 2.0, resend=False)
    times = np.array([t.clock.ns for t in ticks]) / 1e9
    v = np.array([t.truth.velocity[0] for t in ticks])
    timeout = robot.cmd_vel_timeout_s
    assert v[times <= timeout].max() == pytest.approx(0.5, abs=0.01)
    stop_by = timeout + 0.5 / robot.max_linear_accel_mps2 + 0.1  # the wheels' lag
    assert np.abs(v[times > stop_by]).max() < 1e-3
    assert peak_rate(v, empty) < 1.1 * robot.max_linear_accel_mps2


def pan_trace(sim, target_rad: float, seconds: float) -> np.ndarray:
    sim.set_head_target(target_rad)
    ticks = [sim.step() for _ in range(round(seconds / sim.params.control_period_s))]
    return np.array([t.joint_states.position_of(sim.robot.head_pan_joint) for t in ticks])


def test_pan_command_is_reached_within_1deg_at_bounded_speed(empty, robot) -> None:
    pan = pan_trace(empty, math.radians(50.0), 1.5)
    assert math.degrees(pan[-1]) == pytest.approx(50.0, abs=1.0)
    speed = np.abs(np.diff(pan)) / empty.params.control_period_s
    assert speed.max() <= robot.head_max_pan_speed_radps * 1.01
    tilt = empty.joint_states().position_of(robot.head_tilt_joint)
    assert abs(tilt) < 1e-4  # held at 0 by its servo (within 0.006°)


def test_pan_command_past_the_limit_is_clamped(empty, robot) -> None:
    pan = pan_trace(empty, math.radians(120.0), 2.0)
    assert math.degrees(pan.max()) <= robot.head_pan_limit_deg + 0.1
    assert math.degrees(pan[-1]) == pytest.approx(robot.head_pan_limit_deg, abs=1.0)
    pan = pan_trace(empty, -math.radians(120.0), 2.0)
    assert math.degrees(pan[-1]) == pytest.approx(-robot.head_pan_limit_deg, abs=1.0)


def test_joint_states_name_every_joint(empty, robot) -> None:
    drive(empty, 0.3, 0.2, 1.0)
    js = empty.joint_states()
    assert js.name == [
        robot.head_pan_joint,
        robot.head_tilt_joint,
        robot.wheel_left_joint,
        robot.wheel_right_joint,
    ]
    v, omega = 0.3, 0.2
    half = robot.wheel_separation_m / 2
    left = js.velocity_of(robot.wheel_left_joint) * robot.wheel_radius_m
    right = js.velocity_of(robot.wheel_right_joint) * robot.wheel_radius_m
    assert left == pytest.approx(v - omega * half, abs=1e-3)
    assert right == pytest.approx(v + omega * half, abs=1e-3)
    assert js.position_of(robot.wheel_right_joint) > js.position_of(robot.wheel_left_joint) > 0


def robot_jacobian(pan_rad: float, delta_m: float) -> np.ndarray:
    """App. E's J with c_x = c_y = 0: [lateral-left, forward, -yaw rate] of the camera from
    [v, ω, ω_p]."""
    s, c = math.sin(pan_rad), math.cos(pan_rad)
    return np.array([[-s, delta_m * c, 0.0], [c, delta_m * s, 0.0], [0.0, -1.0, -1.0]])


@pytest.mark.parametrize(
    ("pan_deg", "v", "omega", "omega_p"),
    [
        (30.0, 0.1, 0.2, 0.15),
        (-50.0, 0.2, -0.1, 0.0),
        (0.0, 0.0, 0.3, -0.2),
        (10.0, 0.15, 0.0, 0.1),
    ],
)
def test_camera_moves_as_the_ibvs_jacobian_predicts(
    make_sim, scenario_of, robot, pan_deg, v, omega, omega_p
) -> None:
    """Finite differences of the truth camera pose under steady commands, expressed in the
    camera's heading frame, against J(θp)·[v, ω, ω_p]: with the commanded rates, and with the
    base's and head's measured rates (which isolates the camera's mounting from the drives'
    tracking)."""
    sim = make_sim(scenario_of(head_deg=pan_deg))
    dt = sim.params.control_period_s
    pan_target = math.radians(pan_deg)

    def tick():
        nonlocal pan_target
        pan_target += omega_p * dt  # as the mixer integrates θp += ω_p·dt
        sim.set_head_target(pan_target)
        sim.set_cmd_vel(v, omega)
        return sim.step().truth

    for _ in range(100):  # past the ramps and the head's lag
        tick()
    first = tick()
    for _ in range(10):
        last = tick()
    interval = 10 * dt
    (x0, y0, z0, h0), (x1, y1, z1, h1) = first.camera, last.camera
    heading = (h0 + h1) / 2
    camera_rates = np.array(
        [
            (-math.sin(heading) * (x1 - x0) + math.cos(heading) * (y1 - y0)) / interval,
            (math.cos(heading) * (x1 - x0) + math.sin(heading) * (y1 - y0)) / interval,
            -(h1 - h0) / interval,
        ]
    )
    bx0, by0, yaw0 = first.pose
    bx1, by1, yaw1 = last.pose
    yaw = (yaw0 + yaw1) / 2
    measured = np.array(
        [
            (math.cos(yaw) * (bx1 - bx0) + math.sin(yaw) * (by1 - by0)) / interval,
            (yaw1 - yaw0) / interval,
            (last.head_pan - first.head_pan) / interval,
        ]
    )
    pan = (first.head_pan + last.head_pan) / 2
    jacobian = robot_jacobian(pan, robot.head_delta_m)
    np.testing.assert_allclose(camera_rates, jacobian @ [v, omega, omega_p], atol=1e-3)
    np.testing.assert_allclose(camera_rates, jacobian @ measured, atol=2e-4)
    np.testing.assert_allclose(measured, [v, omega, omega_p], atol=1e-3)
    assert abs(z1 - robot.camera_z_m) < 1e-3 and abs(z1 - z0) < 1e-4


def test_seed_style_head_commands_move_the_head_at_the_commanded_rate(empty, robot) -> None:
    """App. F sends, at 100 Hz, "the measured pan plus ω_p/100, within 0.01 s": the head must
    then turn at ω_p, as a trajectory controller makes it on the robot."""
    dt = empty.params.control_period_s
    omega_p = 0.4
    tick = empty.step()
    pans = []
    for _ in range(100):
        pan = tick.joint_states.position_of(robot.head_pan_joint)
        pans.append(pan)
        empty.set_head_target(pan + omega_p * dt, dt)
        tick = empty.step()
    rate = (pans[-1] - pans[20]) / (dt * (len(pans) - 21))
    assert rate == pytest.approx(omega_p, rel=0.03)
