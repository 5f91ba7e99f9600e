"""The lockstep gate alone (pure): when a tick fires, what it waits for, and a new episode."""

from __future__ import annotations

from common.lockstep import TickGate, every_tick, holdup, on_image
from common.messages import Clock, Time

PERIOD_NS = 10_000_000


def clock(tick: int, image: bool = True) -> Clock:
    return Clock(Time.from_ns(tick * PERIOD_NS), tick, PERIOD_NS, False, image)


def test_a_tick_fires_once_its_inputs_due_have_arrived() -> None:
    gate = TickGate(on_image, {"vf": on_image, "joint_states": every_tick})
    assert gate.clock(clock(0)) == []
    assert gate.missing() == ["joint_states", "vf"]
    assert gate.arrived("vf", 0) == []
    assert gate.missing() == ["joint_states"]
    assert gate.arrived("joint_states", 0) == [clock(0)]
    assert gate.missing() == []


def test_after_a_reset_old_stamps_no_longer_satisfy_new_ticks() -> None:
    """A restarted sim counts from 0 again: the inputs seen in the last episode (stamped up to
    tick 5) must not fire the new episode's ticks."""
    gate = TickGate(every_tick, {"vf": every_tick})
    for tick in range(6):
        gate.clock(clock(tick))
        gate.arrived("vf", tick * PERIOD_NS)
    gate.clock(clock(7))  # pending when the sim died
    gate.reset()
    assert gate.clock(clock(0)) == []
    assert gate.arrived("vf", 0) == [clock(0)]


# --- issue 18, item 4: which stage holds a stalled tick up ------------------------------------

CMD, IBVS, VF, IMAGE = "ns/cmd_vel", "ns/ibvs/cmd", "ns/ibvs/vf", "ns/image"
PUBLISHERS = {CMD: "mixer", IBVS: "ibvs", VF: "detector", IMAGE: "sim"}


def info(waiting_for=(), busy_s=0.0, failed=None) -> dict:
    return {"waiting_for": list(waiting_for), "busy_s": busy_s, "failed": failed or {}}


def test_the_holdup_is_the_first_stage_upstream_that_waits_for_nothing() -> None:
    infos = {"mixer": info([IBVS]), "ibvs": info(failed={"control": 50}), "detector": info()}
    stage, why = holdup([CMD], PUBLISHERS, infos, busy_limit_s=2.0)
    assert stage == "ibvs"
    assert "mixer" in why and "control" in why


def test_a_stage_busy_past_the_limit_is_hung_whatever_it_waits_for() -> None:
    infos = {"mixer": info([IBVS]), "ibvs": info([VF], busy_s=30.0), "detector": info()}
    assert holdup([CMD], PUBLISHERS, infos, busy_limit_s=2.0)[0] == "ibvs"


def test_a_stage_that_does_not_answer_is_the_holdup() -> None:
    infos = {"mixer": info([IBVS]), "detector": info()}
    stage, why = holdup([CMD], PUBLISHERS, infos, busy_limit_s=2.0)
    assert stage == "ibvs" and "answer" in why


def test_a_key_nobody_publishes_names_no_stage() -> None:
    stage, why = holdup(["ns/elsewhere"], PUBLISHERS, {}, busy_limit_s=2.0)
    assert stage is None and "ns/elsewhere" in why


def test_a_cycle_names_the_stage_it_comes_back_to() -> None:
    infos = {"mixer": info([IBVS]), "ibvs": info([CMD])}
    assert holdup([CMD], PUBLISHERS, infos, busy_limit_s=2.0)[0] == "mixer"
