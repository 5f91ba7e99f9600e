"""The stepping API: tick schedule, stamps, determinism, life."""

from __future__ import annotations

import logging

import numpy as np
import pytest

from common import params
from sim_bridge import realism
from sim_bridge.node import CommandWatch
from sim_bridge.params import PARAMS_FILE as SIM_PARAMS_FILE
from sim_bridge.params import SimParams
from sim_bridge.scenario import load_scenario


def run(sim, ticks: int) -> list:
    out = []
    for k in range(ticks):
        sim.set_cmd_vel(0.4, 0.3 if k < ticks // 2 else -0.3)
        sim.set_head_target(0.01 * k)
        out.append(sim.step())
    return out


def test_ticks_and_sensor_rates(make_sim, robot) -> None:
    sim = make_sim(load_scenario("box"), camera=True)
    first = sim.sample()
    assert first.clock.tick == 0 and first.clock.scan and first.clock.image
    ticks = run(sim, 300)  # 3 s
    period_ns = sim.params.control_period_ns
    for k, tick in enumerate(ticks, start=1):
        assert tick.clock.tick == k and tick.clock.period_ns == period_ns
        stamp = k * period_ns
        assert tick.clock.ns == stamp == tick.joint_states.header.stamp.ns
        assert tick.truth.header.stamp.ns == stamp
        assert tick.clock.scan == (tick.scan is not None)
        assert tick.clock.image == (tick.image is not None)
        if tick.scan is not None:
            assert tick.scan.header.stamp.ns == stamp
        if tick.image is not None:
            assert tick.image.header.stamp.ns == stamp
    seconds = 300 * sim.params.control_period_s
    scans = [t.clock.ns for t in ticks if t.scan is not None]
    images = [t.clock.ns for t in ticks if t.image is not None]
    # tick 0 took the sample due at 0; then one per 1/rate, to the tick.
    assert len(scans) == int(seconds * robot.laser_rate_hz)
    assert len(images) == int(seconds * robot.camera_rate_hz)
    gaps = np.diff(scans) / period_ns
    assert set(gaps) <= {6, 7}  # 1/15 s = 6.67 ticks
    assert set(np.diff(images) / period_ns) <= {3, 4}
    for k, stamp in enumerate(scans, start=1):  # each at the first tick past k/rate
        due_ns = k * 1e9 / robot.laser_rate_hz
        assert due_ns <= stamp < due_ns + period_ns


def encoded(ticks: list) -> list[bytes]:
    out = []
    for t in ticks:
        out += [t.clock.encode(), t.joint_states.encode(), t.truth.encode()]
        out += [m.encode() for m in (t.scan, t.image) if m is not None]
    return out


@pytest.mark.parametrize("errors", ["laser_noise", "realism"])
def test_same_inputs_give_bit_identical_outputs(make_sim, sim_params, errors) -> None:
    """Seeded: the same run twice, with the laser's noise or the whole ``--realism`` set (its
    noise drawn per stamp, the commands delayed, the wheels slipping), gives the same bytes."""
    noisy = (
        params.replace(sim_params, laser_noise_std_m=0.01)
        if errors == "laser_noise"
        else params.load(SimParams, SIM_PARAMS_FILE, realism.settings())
    )
    scenario = load_scenario("armchair")
    a = encoded(run(make_sim(scenario, camera=True, params=noisy), 60))
    b = encoded(run(make_sim(scenario, camera=True, params=noisy), 60))
    assert a == b


def test_render_needs_the_camera_and_close_is_idempotent(make_sim) -> None:
    sim = make_sim(load_scenario("empty"))
    assert sim.step().image is None
    with pytest.raises(RuntimeError, match="renders no image in line"):
        sim.render_image()
    sim.close()
    sim.close()


def test_deadline_misses_reach_the_truth(make_sim) -> None:
    sim = make_sim(load_scenario("empty"))
    sim.record_deadline_miss()
    sim.record_deadline_miss()
    assert sim.step().truth.deadline_misses == 2


def test_the_sim_says_when_its_command_went_stale_and_when_the_base_then_stood_still(
    make_sim, robot, caplog
) -> None:
    """The sim's own account of a stop (sim_bridge/node.py CommandWatch): the command's
    timeout, then the base still within its braking time, from the truth, never before."""
    sim, watch = make_sim(load_scenario("empty")), CommandWatch(robot.cmd_vel_timeout_s)
    caplog.set_level(logging.INFO, logger="sim_bridge.node")
    for _ in range(100):  # 1 s at 0.5 m/s, then silence
        sim.set_cmd_vel(0.5, 0.0)
        watch.check(sim, sim.step().truth)
    for _ in range(200):
        watch.check(sim, sim.step().truth)
    said = [r.getMessage() for r in caplog.records]
    stale = next(float(m.split("t=")[1].split(" ")[0]) for m in said if "stale" in m)
    still = next(float(m.split("t=")[1].split(" ")[0]) for m in said if "still" in m)
    assert stale == pytest.approx(0.99 + robot.cmd_vel_timeout_s, abs=0.02)
    braking_s = 0.5 / robot.max_linear_accel_mps2
    assert stale < still <= stale + braking_s + 0.2
