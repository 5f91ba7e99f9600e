"""The decoder fuzz (issue 13, item 2) with a fixed seed and a CI-sized count (the full 10⁵ per
decoder is `reactive-nav fuzz`, docs/reliability.md); and that the fuzzer itself catches what it
looks for: another exception, a hang, an allocation out of proportion."""

from __future__ import annotations

import random

from common.messages import MessageError
from common.ros2_wire import ROBOT_TOPICS
from common.topics import TOPICS
from deploy import fuzz

COUNT, SEED = 1500, 20261217


def test_every_decoder_takes_mutated_payloads_with_only_message_errors() -> None:
    tallies = fuzz.fuzz_all(COUNT, SEED)
    assert set(tallies) == {f"msgpack/{n}" for n in TOPICS} | {
        f"cdr/{t.name}" for t in ROBOT_TOPICS
    }
    failures = {name: t.failures[:3] for name, t in tallies.items() if t.failures}
    assert failures == {}
    for name, tally in tallies.items():
        assert tally.total == COUNT
        kinds = fuzz.KINDS if name.startswith("msgpack/") else fuzz.CDR_KINDS
        assert set(tally.by_kind) == set(kinds), name
        assert tally.refused > COUNT / 2, name  # most mutations are refused, as they should be
        assert tally.decoded > 0, name  # some are still valid: the fuzz is not all noise


def same_payload(rng: random.Random) -> tuple[str, bytes]:
    return "random_bytes", b"\x00" * 16


def test_the_fuzzer_reports_an_exception_other_than_message_error() -> None:
    def decode(payload: bytes) -> None:
        raise KeyError("header")

    tally = fuzz.fuzz_decoder(decode, same_payload, 10, 0)
    assert len(tally.failures) == 10
    assert "KeyError" in tally.failures[0]


def test_the_fuzzer_reports_an_allocation_out_of_proportion() -> None:
    def decode(payload: bytes) -> bytes:
        return bytes(fuzz.ALLOC_FACTOR * len(payload) + 2 * fuzz.ALLOC_SLACK_BYTES)

    tally = fuzz.fuzz_decoder(decode, same_payload, fuzz.ALLOC_EVERY, 0)
    assert tally.decoded == fuzz.ALLOC_EVERY
    assert [f for f in tally.failures if "allocated" in f] != []


def test_refusals_count_as_refused_not_failed() -> None:
    def decode(payload: bytes) -> None:
        raise MessageError("Twist", "linear", "expected a map")

    tally = fuzz.fuzz_decoder(decode, same_payload, 10, 0)
    assert (tally.refused, tally.failures) == (10, [])
