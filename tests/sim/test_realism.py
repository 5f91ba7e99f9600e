"""Realism (sim_bridge/realism.py): each error a real robot has, shown by its effect. The pure
functions on arrays, then each through the sim: the scan of a turned laser, the tag of a camera
whose focal length is off and of a tag printed small, the odometry of a slipping wheel, a
delayed command; and a run with all of it on stays bit-identical."""

from __future__ import annotations

import math

import numpy as np
import pytest

from common import params
from common.odometry import Odometry, base_motion
from services.detector.detection import (
    PARAMS_FILE,
    DetectorParams,
    detect_tag,
    make_detector,
    to_gray,
)
from sim_bridge import realism
from sim_bridge.actuation import BaseDrive
from sim_bridge.params import PARAMS_FILE as PARAMS_FILE_SIM
from sim_bridge.scenario import load_scenario

BOX = {"type": "box", "position": [2.0, 0.4], "yaw_deg": 20.0, "size": [0.8, 0.6, 0.7]}


def test_the_random_streams_repeat_for_a_stamp_and_differ_between_stamps() -> None:
    a = realism.rng_at(3, "laser", 10_000_000).random(5)
    np.testing.assert_array_equal(a, realism.rng_at(3, "laser", 10_000_000).random(5))
    assert not np.array_equal(a, realism.rng_at(3, "laser", 20_000_000).random(5))
    assert not np.array_equal(a, realism.rng_at(3, "image", 10_000_000).random(5))
    assert not np.array_equal(a, realism.rng_at(4, "laser", 10_000_000).random(5))


def test_dropped_beams_return_nothing_at_the_rate_asked() -> None:
    ranges = np.full(100_000, 2.0)
    dropped = realism.drop_beams(ranges, 0.03, np.random.default_rng(0))
    assert set(np.unique(dropped)) == {2.0, math.inf}
    assert np.mean(np.isinf(dropped)) == pytest.approx(0.03, abs=0.003)
    assert realism.drop_beams(ranges, 0.0, np.random.default_rng(0)) is ranges


def test_pixel_noise_has_the_asked_spread_and_stays_in_range() -> None:
    grey = np.full((480, 640, 3), 128, np.uint8)
    noisy = realism.pixel_noise(grey, 4.0, np.random.default_rng(1))
    diff = noisy.astype(float) - 128
    assert noisy.dtype == np.uint8
    assert np.std(diff) == pytest.approx(4.0, rel=0.05) and abs(np.mean(diff)) < 0.05
    white = realism.pixel_noise(np.full((10, 10, 3), 255, np.uint8), 4.0, np.random.default_rng(1))
    assert white.max() == 255  # clipped, not wrapped round to black


def test_motion_blur_smears_an_edge_over_the_distance_the_scene_slides() -> None:
    # f·|ω|·T: 522 px · 1 rad/s · 10 ms ≈ 5 px
    assert realism.blur_length_px(1.0, 0.01, 522.0) == 5
    assert realism.blur_length_px(-1.0, 0.01, 522.0) == 5  # either way round
    edge = np.zeros((4, 40, 3), np.uint8)
    edge[:, 20:] = 255
    for length in (5, 9):
        row = realism.motion_blur(edge, length)[0, :, 0]
        ramp = np.flatnonzero((row > 0) & (row < 255))
        assert len(ramp) == length - 1  # the step spreads over the kernel's width
    assert realism.motion_blur(edge, 1) is edge


def test_a_slipping_wheel_makes_the_odometry_turn_while_the_base_drives_straight(
    make_sim, sim_params, robot
) -> None:
    """Both wheels roll alike (the base goes straight, by the truth), but the left one's
    encoder runs 2 % long: the odometry integrates a turn to the right of about
    0.02·d/b rad over the d metres driven (b the wheel separation)."""
    slipping = params.replace(sim_params, wheel_slip=[0.02, 0.0])
    sim = make_sim(load_scenario("empty"), params=slipping)

    def odometry() -> Odometry:
        state = sim.joint_states()
        at = {n: p for n, p in zip(state.name, state.position, strict=True)}
        return Odometry(at[robot.wheel_left_joint], at[robot.wheel_right_joint])

    start, yaw0 = odometry(), sim.truth().pose[2]
    for _ in range(300):
        sim.set_cmd_vel(0.5, 0.0)
        sim.advance()
    forward, turn = base_motion(start, odometry(), robot)
    assert forward > 1.0
    assert abs(sim.truth().pose[2] - yaw0) < 0.01  # truly straight
    rolled = forward / 1.01  # the mean of the two encoders, one 2 % long
    assert turn == pytest.approx(-0.02 * rolled / robot.wheel_separation_m, rel=0.05)


def test_a_delayed_command_moves_the_base_one_tick_later(robot) -> None:
    dt = 0.01
    prompt, delayed = BaseDrive(robot), BaseDrive(robot, delay_s=dt)
    speeds = {"prompt": [], "delayed": []}
    for tick in range(4):
        t = tick * dt
        for name, drive in (("prompt", prompt), ("delayed", delayed)):
            drive.command(0.5, 0.0, t)
            drive.update(t, dt)
            speeds[name].append(drive.v_mps)
    assert speeds["prompt"][0] > 0 and speeds["delayed"][0] == 0
    assert speeds["delayed"][1:] == speeds["prompt"][:-1]  # the same ramp, a tick late


def test_a_turned_laser_reports_the_scan_shifted_by_its_mount_error(
    make_sim, sim_params, scenario_of, robot
) -> None:
    """Mounted k beams' worth to the left, beam i sees what the nominal laser's beam i + k
    sees, and reports it at beam i's angle: the controllers place every return k beams off."""
    k = 3
    turned = params.replace(
        sim_params, laser_yaw_error_deg=math.degrees(k * robot.laser_angle_increment_rad)
    )
    scenario = scenario_of([BOX])
    nominal = make_sim(scenario).cast_scan().ranges.astype(float)
    shifted = make_sim(scenario, params=turned).cast_scan().ranges.astype(float)
    hit = np.isfinite(nominal[k:]) & np.isfinite(shifted[:-k])
    assert hit.sum() > 50
    np.testing.assert_allclose(shifted[:-k][hit], nominal[k:][hit], atol=1e-4)
    assert np.abs(shifted[hit.nonzero()[0]] - nominal[hit.nonzero()[0]]).max() > 0.01


def tag_side_px(sim) -> float:
    p = params.load(DetectorParams, PARAMS_FILE)
    gray = to_gray(sim.render_image().to_array())
    corners = detect_tag(make_detector(p), gray, p, sim.scenario.target.id)
    assert corners is not None
    return float(np.mean(np.linalg.norm(corners - np.roll(corners, 1, axis=0), axis=1)))


@pytest.mark.parametrize(
    ("change", "ratio"), [({"camera_f_error": 0.04}, 1.04), ({"tag_scale": 0.95}, 0.95)]
)
def test_a_miscalibrated_camera_or_a_small_print_changes_the_tags_image(
    make_sim, sim_params, scenario_of, change, ratio
) -> None:
    """The controllers keep robot.toml's focal length and the declared tag size; the image
    they get shows the tag that many percent larger (a longer real focal length) or smaller
    (a smaller print), which is what they will misjudge its distance by."""
    scenario = scenario_of(pose=(2.0, 0.0, 0.0))
    exact = tag_side_px(make_sim(scenario, camera=True))
    changed = tag_side_px(
        make_sim(scenario, camera=True, params=params.replace(sim_params, **change))
    )
    assert changed / exact == pytest.approx(ratio, abs=0.004)


def test_pixel_noise_and_blur_reach_the_sims_frames(make_sim, sim_params) -> None:
    """A frame of a camera turning at 1 rad/s with noise on differs from the clean one; the
    same stamp renders the same noisy frame again."""
    scenario = load_scenario("empty")
    real = params.replace(sim_params, image_noise_std=3.0, motion_blur_exposure_s=0.01)
    frames = []
    for p in (sim_params, real, real):
        sim = make_sim(scenario, camera=True, params=p)
        sim.set_cmd_vel(0.0, 1.0)
        for _ in range(100):  # 1 s: the base turning at its full 1 rad/s
            sim.advance()
        frames.append(sim.render_image().to_array().astype(float))
    clean, noisy, again = frames
    np.testing.assert_array_equal(noisy, again)
    assert 2.0 < np.std(noisy - clean) < 30.0
    # the blur: the clean frame's sharpest column step is gone
    assert (
        np.abs(np.diff(noisy.mean(axis=(0, 2)))).max()
        < np.abs(np.diff(clean.mean(axis=(0, 2)))).max()
    )


def test_the_realism_set_turns_every_error_on(sim_params) -> None:
    real = params.load(type(sim_params), PARAMS_FILE_SIM, realism.settings())
    errors = [n for n in realism.settings() if n != "realism_seed"]
    assert len(errors) == 9
    for name in errors:
        assert getattr(real, name) != getattr(sim_params, name), name
    assert realism.overrides()[0].startswith("sim.")  # as --set takes them
