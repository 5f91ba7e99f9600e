"""The run's watch over a scenario (issue 11, item 7): in realtime, a sim that falls behind the
wall clock is said once in the progress output. A stand-in recorder whose sim time runs at a
chosen pace against a stand-in wall clock; no process, no network."""

from __future__ import annotations

import threading
from types import SimpleNamespace
from typing import Any

import pytest

from deploy import run

WALL_STEP_S = 0.1  # stand-in wall time between two looks
TIMEOUT_S = 30.0  # the run's sim timeout: watch returns "timeout" there


class PacedRecorder:
    """Each snapshot, the wall clock moves WALL_STEP_S and sim time ``pace`` times that."""

    def __init__(self, pace: float, wake: threading.Event) -> None:
        self.pace, self.wake = pace, wake
        self.wall_s, self.sim_s = 0.0, 0.0

    def monotonic(self) -> float:
        return self.wall_s

    def snapshot(self) -> dict[str, Any]:
        self.wall_s += WALL_STEP_S
        self.sim_s += self.pace * WALL_STEP_S
        self.wake.set()  # the next look at once
        return {
            "t": self.sim_s,
            "truth": None,
            "status": None,
            "contacts": None,
            "arrived_t": None,
            "target_lost_t": None,
        }


class NoneExited:
    def exited(self) -> dict[str, int]:
        return {}


def watch_at(pace: float, realtime: bool, monkeypatch: pytest.MonkeyPatch) -> str:
    wake = threading.Event()
    recorder = PacedRecorder(pace, wake)
    monkeypatch.setattr(run, "time", SimpleNamespace(monotonic=recorder.monotonic))
    return run.watch(recorder, NoneExited(), TIMEOUT_S, wake, True, realtime=realtime)


def test_realtime_behind_the_wall_clock_warns_once(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    assert watch_at(0.8, True, monkeypatch) == "timeout"
    warnings = [line for line in capsys.readouterr().out.splitlines() if "behind" in line]
    assert len(warnings) == 1, warnings
    assert "0.80" in warnings[0]


@pytest.mark.parametrize(
    ("pace", "realtime"), [(1.0, True), (0.8, False)], ids=["on-time", "lockstep"]
)
def test_no_warning_on_time_or_in_lockstep(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str], pace: float, realtime: bool
) -> None:
    assert watch_at(pace, realtime, monkeypatch) == "timeout"
    assert "behind" not in capsys.readouterr().out
