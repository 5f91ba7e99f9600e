"""The lockstep gate alone (pure): when a tick fires, what it waits for, and a new episode."""

from __future__ import annotations

from common.lockstep import TickGate, every_tick, on_image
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
