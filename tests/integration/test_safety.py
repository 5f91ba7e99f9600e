"""Safe by default: in realtime, when a stage dies mid-run the robot stops. A dead IBVS (or any
input of the mixer's) makes the mixer stop the base once that input is older than
input_timeout_s; a dead mixer leaves the sim without cmd_vel, and the base stops after
cmd_vel_timeout_s (as ros2_control's diff_drive_controller)."""

from __future__ import annotations

import os
import signal
import threading
from collections.abc import Callable

import pytest

from common.messages import MixStatus, SimTruth
from common.topics import TOPICS
from sim_bridge.scenario import resolve
from tests.conftest import running_pipeline

pytestmark = [pytest.mark.integration, pytest.mark.xdist_group("pipeline")]
MOVING_MPS, STOPPED_MPS = 0.1, 0.01
WAIT_S = 120.0


class Watch:
    """The latest truth and status, and an event per condition waited for."""

    def __init__(self, session, namespace: str) -> None:
        self.truth: SimTruth | None = None
        self.controllers: set[str] = set()
        self._changed = threading.Condition()
        self._subs = [
            session.declare_subscriber(TOPICS["truth"].key(namespace), self._on_truth),
            session.declare_subscriber(TOPICS["mix_status"].key(namespace), self._on_status),
        ]

    def _on_truth(self, sample) -> None:
        with self._changed:
            self.truth = SimTruth.decode(sample.payload.to_bytes())
            self._changed.notify_all()

    def _on_status(self, sample) -> None:
        with self._changed:
            self.controllers.add(MixStatus.decode(sample.payload.to_bytes()).controller)
            self._changed.notify_all()

    def until(self, condition: Callable[[], bool]) -> None:
        with self._changed:
            assert self._changed.wait_for(condition, WAIT_S)

    def speed(self) -> float:
        return abs(self.truth.velocity[0]) if self.truth is not None else 0.0

    def close(self) -> None:
        for sub in self._subs:
            sub.undeclare()


@pytest.mark.parametrize("victim", ["ibvs", "mixer"])
def test_a_dead_stage_stops_the_robot(tmp_path, victim: str) -> None:
    with running_pipeline(resolve("empty"), "realtime", tmp_path) as pipeline:
        watch = Watch(pipeline.session, pipeline.namespace)
        try:
            watch.until(lambda: watch.speed() > MOVING_MPS)
            os.kill(pipeline.processes.procs[victim].pid, signal.SIGKILL)
            killed_at = watch.truth.header.stamp.s
            watch.until(lambda: watch.speed() < STOPPED_MPS)
            stopped_after = watch.truth.header.stamp.s - killed_at
            assert stopped_after < 2.0  # a timeout of 0.5 s, then braking at 1 m/s²
            if victim == "ibvs":
                assert "stale" in watch.controllers
        finally:
            watch.close()
