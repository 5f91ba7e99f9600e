"""replay's comparison without a network: the earliest (stamp, key) whose payloads differ, or
that one side lacks, up to the settled end."""

from __future__ import annotations

import msgpack

from deploy.replay import first_divergence


def payload(v: float) -> bytes:
    return msgpack.packb({"header": {"stamp": 0}, "data": [v]})


RECORDED = {
    "cmd_vel": {0: [payload(0.0)], 10: [payload(0.1)], 20: [payload(0.2)]},
    "mix_mode": {0: [payload(0)], 10: [payload(0)], 20: [payload(1)]},
}


def copy(outputs):
    return {name: dict(stamps) for name, stamps in outputs.items()}


def test_equal_outputs_have_no_divergence() -> None:
    assert first_divergence(RECORDED, copy(RECORDED), until_ns=20) is None


def test_the_earliest_divergence_of_any_key_is_reported_with_both_values() -> None:
    replayed = copy(RECORDED)
    replayed["mix_mode"][20] = [payload(0)]
    replayed["cmd_vel"][10] = [payload(0.3)]
    divergence = first_divergence(RECORDED, replayed, until_ns=20)
    assert (divergence.stamp_ns, divergence.key) == (10, "mobile_base_controller/cmd_vel")
    assert divergence.recorded == {"data": [0.1]} and divergence.replayed == {"data": [0.3]}
    assert "t = 0.00 s on mobile_base_controller/cmd_vel" in str(divergence)


def test_an_output_one_side_lacks_is_a_divergence_but_not_after_the_settled_end() -> None:
    replayed = copy(RECORDED)
    del replayed["cmd_vel"][20]
    assert first_divergence(RECORDED, replayed, until_ns=10) is None
    divergence = first_divergence(RECORDED, replayed, until_ns=20)
    assert divergence.stamp_ns == 20 and divergence.replayed == "nothing"
