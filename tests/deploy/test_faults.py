"""Fault injection's pieces without a deployment (issue 13, item 1): the --fault syntax, the
table's faults, and the times read off a record (the first zero command, the base still)."""

from __future__ import annotations

import pytest

from common.robot import load_robot
from deploy.faults import (
    HANG_S,
    Fault,
    first_still,
    first_zero_command,
    run_fault,
    table_faults,
)
from deploy.services import SERVICE_MODULES


def test_a_fault_parses_and_prints_back() -> None:
    assert Fault.parse("kill:mixer@20") == Fault("kill", "mixer", 20.0)
    assert Fault.parse("hang:detector@15+3") == Fault("hang", "detector", 15.0, 3.0)
    assert Fault.parse("hang:sim@7.5") == Fault("hang", "sim", 7.5, HANG_S)
    assert str(Fault.parse("hang:detector@15+3")) == "hang:detector@15+3"


@pytest.mark.parametrize(
    ("text", "says"),
    [
        ("kill mixer", "expected KIND:SERVICE@T"),
        ("stop:mixer@2", "kind 'stop'"),
        ("kill:router@2", "'router' is not one of"),
        ("kill:mixer@2+3", "a kill has no duration"),
    ],
)
def test_a_bad_fault_says_what_is_wrong(text: str, says: str) -> None:
    with pytest.raises(ValueError, match=says):
        Fault.parse(text)


def test_the_table_kills_then_hangs_every_service() -> None:
    faults = table_faults()
    assert [f.target for f in faults] == [*SERVICE_MODULES, *SERVICE_MODULES]
    assert {f.kind for f in faults[: len(SERVICE_MODULES)]} == {"kill"}
    assert all(f.duration_s == HANG_S for f in faults if f.kind == "hang")


def truth(t: float, v: float, omega: float) -> tuple:
    return (t, 1.0, 2.0, 0.3, 0.0, v, omega, 0.5, 0)


def test_the_base_is_still_at_the_first_slow_truth_after_the_fault() -> None:
    rows = [
        truth(9.9, 0.0, 0.0),
        truth(10.0, 0.3, 0.1),
        truth(10.4, 0.1, 0.0),
        truth(10.8, 0.01, 0.0),
    ]
    assert first_still(rows, 10.0) == pytest.approx(0.8)
    assert first_still(rows[:3], 10.0) is None  # it never stood still after


def test_the_first_zero_command_after_the_fault() -> None:
    commands = [(9.0, 0.0, 0.0), (10.1, 0.3, 0.0), (10.5, 0.0, 0.0)]
    assert first_zero_command(commands, 10.0) == pytest.approx(0.5)
    assert first_zero_command(commands[:2], 10.0) is None


@pytest.mark.xdist_group("pipeline")  # real processes: one pipeline at a time
def test_a_killed_mixer_stops_the_base_comes_back_and_the_robot_arrives(
    tmp_path_factory: pytest.TempPathFactory,
) -> None:
    """The CI subset of the fault table (docs/reliability.md has all twelve): the mixer
    SIGKILLed under `up`, in realtime, on the lightest scene. (A short directory: supervisord's
    unix socket path must fit in 107 bytes.)"""
    robot = load_robot()
    result = run_fault("empty", Fault.parse("kill:mixer@4"), tmp_path_factory.mktemp("fault"))
    assert result.error is None
    assert (result.outcome, result.collisions) == ("arrived", 0)
    # the sim's cmd_vel timeout, then braking from full speed at the base's deceleration
    bound_s = robot.cmd_vel_timeout_s + robot.max_linear_mps / robot.max_linear_accel_mps2
    assert result.still_after_s is not None and result.still_after_s <= bound_s
    assert result.back_after_s is not None  # supervisord started it again, and it announced
