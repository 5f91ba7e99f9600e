"""The lockstep gate alone (pure): when a tick fires, what it waits for, and a new episode."""

from __future__ import annotations

from common.lockstep import (
    EVERY_TICK,
    IMAGE,
    IMAGE_CHAIN,
    PREVIOUS_TICK,
    SCAN_CHAIN,
    Deliver,
    Fire,
    TickGate,
    every_tick,
    holdup,
    on_image,
)
from common.messages import Clock, Time

PERIOD_NS = 10_000_000


def clock(tick: int, image: bool = True, scan: bool = False, latency: int = 0) -> Clock:
    return Clock(
        Time.from_ns(tick * PERIOD_NS), tick, PERIOD_NS, scan, image, False, latency, latency
    )


def ns(tick: int) -> int:
    return tick * PERIOD_NS


def fired(steps: list) -> list[int]:
    return [step.clock.tick for step in steps if isinstance(step, Fire)]


def delivered(steps: list) -> list[tuple[str, object]]:
    return [(step.topic, step.message) for step in steps if isinstance(step, Deliver)]


def used_at_each_tick(steps: list, topic: str) -> list[object]:
    """The latest message of ``topic`` delivered before each firing, in order."""
    latest, used = None, []
    for step in steps:
        if isinstance(step, Deliver) and step.topic == topic:
            latest = step.message
        elif isinstance(step, Fire):
            used.append(latest)
    return used


def test_a_tick_fires_once_its_inputs_due_have_arrived() -> None:
    gate = TickGate(on_image, {"vf": IMAGE, "joint_states": EVERY_TICK})
    assert gate.clock(clock(0)) == []
    assert gate.missing() == ["joint_states", "vf"]
    assert delivered(gate.arrived("vf", 0, "vf0")) == [("vf", "vf0")]
    assert gate.missing() == ["joint_states"]
    steps = gate.arrived("joint_states", 0, "js0")
    assert steps == [Deliver("joint_states", "js0"), Fire(clock(0))]
    assert gate.missing() == []


def test_after_a_reset_old_stamps_no_longer_satisfy_new_ticks() -> None:
    """A restarted sim counts from 0 again: the inputs seen in the last episode (stamped up to
    tick 5) must not fire the new episode's ticks."""
    gate = TickGate(every_tick, {"vf": EVERY_TICK})
    for tick in range(6):
        gate.clock(clock(tick))
        gate.arrived("vf", ns(tick))
    gate.clock(clock(7))  # pending when the sim died
    gate.reset()
    assert gate.clock(clock(0)) == []
    assert fired(gate.arrived("vf", 0)) == [0]


# --- issue 12: declared latency per sensor chain ----------------------------------------------


def test_with_a_latency_of_k_the_tick_waits_for_the_image_k_ticks_before() -> None:
    """Images at ticks 0 and 3, image latency 2: ticks 0 and 1 need no command yet (no image
    that old), ticks 2-4 the command of image 0, tick 5 that of image 3; the command of image 3,
    computed early, is held from ticks 3 and 4."""
    gate = TickGate(every_tick, {"ibvs_cmd": IMAGE_CHAIN, "joint_states": EVERY_TICK})
    images = {0, 3}
    ready: list[int] = []
    everything: list = []
    for tick in range(6):
        steps = gate.clock(clock(tick, image=tick in images, latency=2))
        steps += gate.arrived("joint_states", ns(tick), f"js{tick}")
        if tick == 2:
            assert fired(steps) == []  # tick 2 waits for image 0's command
            assert gate.missing() == ["ibvs_cmd"]
            steps += gate.arrived("ibvs_cmd", ns(0), "cmd0")
        if tick == 3:
            held = gate.arrived("ibvs_cmd", ns(3), "cmd3")  # computed fast: held
            assert held == []
        ready += fired(steps)
        everything += steps
        assert ready == list(range(tick + 1))
    assert used_at_each_tick(everything, "ibvs_cmd") == [None, None, "cmd0", "cmd0", "cmd0", "cmd3"]
    assert fired(gate.clock(clock(6, image=False, latency=2))) == []  # joint states of 6 due


def test_a_tick_whose_lagged_output_never_comes_is_given_up_and_counted() -> None:
    """The gate holds no more than max_pending ticks: the image chain died, so each tick
    beyond is a miss of the oldest, counted in skipped (and the sim's deadline counts it)."""
    gate = TickGate(every_tick, {"ibvs_cmd": IMAGE_CHAIN}, max_pending=3)
    for tick in range(8):
        assert fired(gate.clock(clock(tick, image=tick == 0, latency=1))) == (
            [0] if tick == 0 else []
        )
    assert gate.skipped == 7 - 3
    assert gate.missing() == ["ibvs_cmd"]


def test_latency_zero_is_the_tick_own_sensor_sample() -> None:
    gate = TickGate(every_tick, {"spiral_cmd": SCAN_CHAIN})
    assert gate.clock(clock(0, image=False, scan=True)) == []
    assert fired(gate.arrived("spiral_cmd", 0)) == [0]
    assert fired(gate.clock(clock(1, image=False))) == [1]  # no new scan: nothing to wait for


def test_an_input_of_the_previous_tick_is_held_until_this_tick_fired() -> None:
    """The spiral at scan tick t sees the mode of tick t - 1, even when the mixer (running
    ahead) has already published tick t's: that one is held for the next firing."""
    gate = TickGate(every_tick, {"mix_mode": PREVIOUS_TICK, "joint_states": EVERY_TICK})
    assert fired(gate.clock(clock(0))) == []
    assert fired(gate.arrived("joint_states", 0, "js0")) == [0]  # no mode before tick 0
    gate.clock(clock(1))
    assert delivered(gate.arrived("mix_mode", ns(0), "mode0")) == [("mix_mode", "mode0")]
    assert delivered(gate.arrived("mix_mode", ns(1), "mode1")) == []  # the mixer ran ahead
    steps = gate.arrived("joint_states", ns(1), "js1")
    # mode 1 only once tick 1 has fired: tick 2 may see it
    assert steps == [Deliver("joint_states", "js1"), Fire(clock(1)), Deliver("mix_mode", "mode1")]


def test_messages_before_any_clock_wait_for_it() -> None:
    gate = TickGate(every_tick, {"joint_states": EVERY_TICK})
    assert gate.arrived("joint_states", 0, "js0") == []
    assert gate.clock(clock(0)) == [Deliver("joint_states", "js0"), Fire(clock(0))]


# --- issue 18, item 4: which stage holds a stalled tick up ------------------------------------

CMD, IBVS, VF, IMAGE_KEY = "ns/cmd_vel", "ns/ibvs/cmd", "ns/ibvs/vf", "ns/image"
PUBLISHERS = {CMD: "mixer", IBVS: "ibvs", VF: "detector", IMAGE_KEY: "sim"}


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
