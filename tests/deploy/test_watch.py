"""``reactive-nav watch``'s wait for an outcome, without a network: a lockstep sim's first truth
before its clock starts is not a stall; a clock that never starts, or stops, is an error."""

from __future__ import annotations

import threading
from typing import Any

import pytest

from deploy import watch


class FakeRecorder:
    """Snapshots from a list, the last one repeated."""

    def __init__(self, ts: list[float | None], arrived_at: float | None = None) -> None:
        self._ts, self._arrived_at = ts, arrived_at

    def snapshot(self) -> dict[str, Any]:
        t = self._ts.pop(0) if len(self._ts) > 1 else self._ts[0]
        arrived = self._arrived_at if t is not None and t == self._arrived_at else None
        return {
            "t": t or 0.0,
            "truth": None if t is None else (t,),
            "status": None,
            "contacts": None,
            "arrived_t": arrived,
            "target_lost_t": None,
        }


@pytest.fixture
def quick(monkeypatch: pytest.MonkeyPatch) -> threading.Event:
    monkeypatch.setattr(watch, "WAKE_S", 0.001)
    monkeypatch.setattr(watch, "START_TIMEOUT_S", 0.05)
    monkeypatch.setattr(watch, "STALL_TIMEOUT_S", 0.05)
    return threading.Event()


def test_the_first_truth_then_a_wait_then_the_run_is_not_a_stall(quick: threading.Event) -> None:
    # t = 0 for longer than the stall timeout (the controllers still starting), then the run
    ts = [None, *[0.0] * 30, 0.01, 0.02, 5.0]
    recorder = FakeRecorder(ts, arrived_at=5.0)
    watch.START_TIMEOUT_S = 10.0  # the clock starts within it
    assert watch.wait_outcome(recorder, quick, 60.0, progress=False) == "arrived"


def test_a_clock_that_never_starts_is_an_error(quick: threading.Event) -> None:
    with pytest.raises(RuntimeError, match="did not start"):
        watch.wait_outcome(FakeRecorder([0.0]), quick, 60.0, progress=False)


def test_a_clock_that_stops_is_an_error(quick: threading.Event) -> None:
    with pytest.raises(RuntimeError, match="no progress of the sim"):
        watch.wait_outcome(FakeRecorder([0.0, 0.01, 0.02]), quick, 60.0, progress=False)


def test_the_scenarios_timeout_is_the_outcome(quick: threading.Event) -> None:
    assert watch.wait_outcome(FakeRecorder([0.0, 30.0, 61.0]), quick, 60.0, False) == "timeout"
