"""Fault injection's pieces without a deployment (issue 13, item 1): the --fault syntax, the
table's faults, and the times read off a record (the first zero command, the base still)."""

from __future__ import annotations

from datetime import datetime
from pathlib import Path

import pytest

from common import params
from common.robot import load_robot
from deploy.faults import (
    BREAK_S,
    HANG_S,
    Fault,
    FaultResult,
    fault_time,
    first_ready,
    first_spawn,
    first_stale,
    first_still,
    first_zero_command,
    log_time,
    run_fault,
    silence_start,
    stale_since,
    still_after,
    table_faults,
)
from deploy.record import Record
from deploy.services import SERVICE_MODULES
from services.mixer.model import PARAMS_FILE as MIXER_PARAMS
from services.mixer.model import MixerParams

# sim s: on a loaded CI machine a stage's check runs late, and the truth reaches the recorder
# late, so the fault's sim time reads early (the table measures the figures idle)
LOADED_SLACK_S = 0.5
LOG_TAIL = 15  # lines of each service's log in a failed run's message


def told(result: FaultResult) -> str:
    """A failed pipeline test's message: the result and the tail of every log of the run."""
    lines = [repr(result)]
    for log in sorted(Path(result.run_dir or "/nonexistent").glob("logs/*.log")):
        lines += [f"--- {log.name}", *log.read_text().splitlines()[-LOG_TAIL:]]
    return "\n".join(lines)


def test_a_fault_parses_and_prints_back() -> None:
    assert Fault.parse("kill:mixer@20") == Fault("kill", "mixer", 20.0)
    assert Fault.parse("hang:detector@15+3") == Fault("hang", "detector", 15.0, 3.0)
    assert Fault.parse("hang:sim@7.5") == Fault("hang", "sim", 7.5, HANG_S)
    assert str(Fault.parse("hang:detector@15+3")) == "hang:detector@15+3"
    assert Fault.parse("break:network@15") == Fault("break", "network", 15.0, BREAK_S)


@pytest.mark.parametrize(
    ("text", "says"),
    [
        ("kill mixer", "expected KIND:TARGET@T"),
        ("stop:mixer@2", "kind 'stop'"),
        ("kill:router@2", "not 'router'"),
        ("break:mixer@2", "break takes one of \\('network',\\)"),
        ("kill:mixer@2+3", "a kill has no duration"),
    ],
)
def test_a_bad_fault_says_what_is_wrong(text: str, says: str) -> None:
    with pytest.raises(ValueError, match=says):
        Fault.parse(text)


def test_the_table_kills_then_hangs_every_service_then_breaks_the_network() -> None:
    faults = table_faults()
    assert [f.target for f in faults] == [*SERVICE_MODULES, *SERVICE_MODULES, "network"]
    assert {f.kind for f in faults[: len(SERVICE_MODULES)]} == {"kill"}
    assert all(f.duration_s == HANG_S for f in faults if f.kind == "hang")
    assert faults[-1] == Fault("break", "network", faults[0].at_s, BREAK_S)


def truth(t: float, v: float, omega: float) -> tuple:
    return (t, 1.0, 2.0, 0.3, 0.0, v, omega, 0.5, 0)


def test_the_base_is_still_at_the_first_slow_truth_after_the_fault() -> None:
    # a row every 0.05 s, braking from 0.3 m/s from t = 10.2 s at 0.5 m/s²
    rows = [truth(round(9.9 + 0.05 * i, 2), 0.0 if i < 2 else 0.3, 0.0) for i in range(7)]
    rows += [truth(round(10.25 + 0.05 * i, 2), 0.3 - 0.025 * (i + 1), 0.0) for i in range(12)]
    assert first_still(rows, 10.0) == pytest.approx(0.8)  # 0.3 - 0.025·12 = 0 at 10.8
    assert first_still(rows[:-1], 10.0) is None  # it never stood still after
    lost = rows[:6] + rows[10:]  # rows 10.2-10.35 lost: the gap may hide a stop
    assert first_still(lost, 10.0) is None


def test_the_sim_log_says_when_the_base_began_to_brake() -> None:
    log = (
        "sim[1] INFO cmd_vel at t=0.110 s: the base follows it\n"
        "sim[1] WARNING cmd_vel stale at t=3.020 s (the last counts from t=2.510 s; ...)\n"
        "sim[1] INFO cmd_vel at t=3.100 s: the base follows it\n"
        "sim[1] WARNING cmd_vel stale at t=15.530 s (the last counts from t=15.020 s; ...)\n"
    )
    assert first_stale(log, 15.0, 1.0) == pytest.approx(0.53)
    assert first_stale(log, 17.0, 1.0) is None  # stale since 1.47 s before: not its doing
    assert first_stale(log, 2.0, 0.5) is None  # 3.02 s: not within 0.5 s of the fault
    # stale already at the fault (the mixer's commands lagging on a loaded machine): braking
    assert first_stale(log, 15.6, 1.0) == pytest.approx(-0.07)
    assert (
        first_stale(log + "sim[1] INFO cmd_vel at t=15.580 s: the base follows it\n", 15.6, 1.0)
        is None
    )


def test_the_sim_log_dates_the_braking_by_its_wall_stamps() -> None:
    log = (
        "2026-12-17 08:15:17,288 sim[1] INFO cmd_vel at t=0.110 s: the base follows it\n"
        "2026-12-17 08:15:20,000 sim[1] WARNING cmd_vel stale at t=3.020 s (...): the base stops\n"
        "2026-12-17 08:15:20,100 sim[1] INFO cmd_vel at t=3.100 s: the base follows it\n"
        "2026-12-17 08:15:30,000 sim[1] WARNING cmd_vel stale at t=13.530 s (...): the base stops\n"
    )
    at = log_time("2026-12-17 08:15:25,000")
    assert stale_since(log, at) == pytest.approx(13.53)  # the first after the wall instant
    # already stale at the instant: since that line
    assert stale_since(log, log_time("2026-12-17 08:15:20,050")) == pytest.approx(3.02)
    assert stale_since(log, log_time("2026-12-17 08:15:31,000")) == pytest.approx(13.53)
    assert stale_since(log.split("\n", 3)[0], at) is None  # never stale after


def test_a_restarted_service_is_back_at_its_ready_line() -> None:
    log = (
        "2026-12-17 04:05:06,823 laser_processing[16277] INFO laser_processing ready on ns (x)\n"
        "2026-12-17 04:05:26,551 laser_processing[16837] INFO laser_processing ready on ns (x)\n"
    )
    killed = datetime(2026, 12, 17, 4, 5, 23, 544000).timestamp()
    assert first_ready(log, "laser_processing", killed) == pytest.approx(3.007)
    assert first_ready(log, "mixer", killed) is None


def test_the_first_zero_command_after_the_fault() -> None:
    commands = [(9.0, 0.0, 0.0), (10.1, 0.3, 0.0), (10.5, 0.0, 0.0)]
    assert first_zero_command(commands, 10.0) == pytest.approx(0.5)
    assert first_zero_command(commands[:2], 10.0) is None


def test_a_publisher_falls_silent_at_its_last_stamp_before_a_gap() -> None:
    stamps = [round(9.0 + 0.1 * i, 1) for i in range(30)] + [15.0, 15.1]  # silent after 11.9
    assert silence_start(stamps, 10.0, 0.8) == pytest.approx(11.9)
    assert silence_start(stamps, 12.0, 0.8) is None  # the gap is before the search
    assert silence_start(stamps[:30], 10.0, 0.8) is None  # never silent


def test_the_faults_time_is_the_targets_silence_not_the_recorders_lagging_clock() -> None:
    """On a busy machine the recorder had heard t = 10.24 s when IBVS was SIGSTOPped, but
    IBVS published until 15.45 s: the fault is at 15.45 s."""
    record = Record()
    record.stage_wall["ibvs"] = {round(t * 1e9): 0.0 for t in (10.0, 12.0, 15.45, 18.5)}
    record.stage_wall["ibvs"] |= {round((10 + 0.05 * i) * 1e9): 0.0 for i in range(110)}
    assert fault_time(record, Fault("hang", "ibvs", 4.0, 3.0), 10.24) == pytest.approx(15.45)
    assert fault_time(record, Fault("hang", "mixer", 4.0, 3.0), 10.24) == 10.24  # no commands
    assert fault_time(record, Fault("kill", "sim", 4.0), 10.24) == 10.24  # a new episode


def test_supervisords_log_says_when_it_spawned_the_service_again() -> None:
    log = (
        "2026-12-17 03:49:05,126 INFO spawned: 'spiral' with pid 11581\n"
        "2026-12-17 03:49:23,577 WARN exited: spiral (terminated by SIGKILL; not expected)\n"
        "2026-12-17 03:49:23,600 INFO spawned: 'mixer' with pid 11733\n"
        "2026-12-17 03:49:23,834 INFO spawned: 'spiral' with pid 11734\n"
    )
    killed = datetime(2026, 12, 17, 3, 49, 23, 500000).timestamp()
    assert first_spawn(log, "spiral", killed) == pytest.approx(0.334)
    assert first_spawn(log, "ibvs", killed) is None


@pytest.mark.xdist_group("pipeline")  # real processes: one pipeline at a time
def test_a_killed_mixer_stops_the_base_comes_back_and_the_robot_arrives(
    tmp_path_factory: pytest.TempPathFactory,
) -> None:
    """The CI subset of the fault table (docs/reliability.md has all thirteen): one of each
    kind, here the mixer SIGKILLed under `up`, in realtime, on the lightest scene. (A short
    directory: supervisord's unix socket path must fit in 107 bytes.)"""
    robot = load_robot()
    result = run_fault("empty", Fault.parse("kill:mixer@4"), tmp_path_factory.mktemp("fault"))
    assert result.error is None, told(result)
    assert (result.outcome, result.collisions) == ("arrived", 0), told(result)
    # the sim's cmd_vel timeout, then braking from full speed at the base's deceleration; the
    # new mixer, back within 1-2 s, may drive it on before it stands still (its first command
    # is zero: its inputs are not yet fresh)
    bound_s = robot.cmd_vel_timeout_s + robot.max_linear_mps / robot.max_linear_accel_mps2
    new_mixer_s = result.zero_command_after_s
    assert result.still_after_s is not None, result
    assert result.still_after_s <= bound_s or (new_mixer_s is not None and new_mixer_s <= bound_s)
    # the sim's own account: braking began at the timeout (with the slack: on a loaded
    # machine the truth reaches the recorder late, so the fault's sim time reads early). On an
    # idle machine supervisord's new mixer can command zero before the timeout runs out (0.37 s
    # after the kill, seen): then the sim never finds its command stale, and need not.
    if new_mixer_s is None or new_mixer_s > robot.cmd_vel_timeout_s + LOADED_SLACK_S:
        assert result.stale_after_s is not None, result
    if result.stale_after_s is not None:
        assert result.stale_after_s <= robot.cmd_vel_timeout_s + LOADED_SLACK_S, result
    assert result.restarted_after_s is not None  # supervisord started it again
    assert result.back_after_s is not None  # and it announced


@pytest.mark.xdist_group("pipeline")
def test_a_hung_controller_stops_the_base_and_is_back_once_continued(
    tmp_path_factory: pytest.TempPathFactory,
) -> None:
    """IBVS SIGSTOPped for 3 s (longer than its 2 s lease): the mixer's inputs go stale and it
    commands zero; once continued, IBVS holds its token again and the robot arrives."""
    mixer = params.load(MixerParams, MIXER_PARAMS)
    result = run_fault("empty", Fault.parse("hang:ibvs@4+3"), tmp_path_factory.mktemp("f"))
    assert result.error is None, told(result)
    assert (result.outcome, result.collisions) == ("arrived", 0), told(result)
    # the input timeout, and slack for a loaded machine (the table measures the figure idle)
    assert result.zero_command_after_s is not None, result
    assert result.zero_command_after_s <= mixer.input_timeout_s + LOADED_SLACK_S, result
    assert result.back_after_s is not None and result.back_after_s >= 3.0, result


@pytest.mark.xdist_group("pipeline")
def test_a_network_break_stops_the_base_and_the_run_goes_on(
    tmp_path_factory: pytest.TempPathFactory,
) -> None:
    """Every link cut for 2 s (the router stopped, every service its client): the sim, whose
    loop no longer waits on the network, finds its command stale and brakes; when the router
    goes on, every service holds its token again and the robot arrives."""
    robot = load_robot()
    result = run_fault("empty", Fault.parse("break:network@4+2"), tmp_path_factory.mktemp("f"))
    assert result.error is None, told(result)
    assert (result.outcome, result.collisions) == ("arrived", 0), told(result)
    assert result.stale_after_s is not None
    assert result.stale_after_s <= robot.cmd_vel_timeout_s + LOADED_SLACK_S, result
    assert result.back_after_s is not None and result.back_after_s >= 2.0


def test_the_sim_log_says_when_the_base_stood_still_after_a_stale_command() -> None:
    log = (
        "sim[1] WARNING cmd_vel stale at t=4.500 s (...): the base stops\n"
        "sim[1] INFO base still at t=5.010 s\n"
        "sim[1] INFO cmd_vel at t=12.350 s: the base follows it\n"
        "sim[1] INFO base still at t=20.000 s\n"
    )
    assert still_after(log, 4.5) == pytest.approx(0.51)
    assert still_after(log, 6.0) == pytest.approx(14.0)
    assert still_after(log, 21.0) is None
