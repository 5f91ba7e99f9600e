"""The secure deployment leaves the run as it was (issue 13, item 3's target): `up --secure` in
lockstep, with the viewer identity sending cmd_vel at 100 Hz all along (1 m/s and 1 rad/s,
within the limits, each stamped with the sim's latest clock, so that a sim which took it
would use it), gives the truth of plain `up` in lockstep, row for row, to the same arrival."""

from __future__ import annotations

import json
import threading
import uuid
from pathlib import Path

import pytest
import zenoh

from common.messages import Clock, Header, Twist
from common.robot import load_robot
from common.topics import TOPICS
from deploy import secure, supervise
from deploy.certs import make_certs
from deploy.launch import LOOPBACK, free_port
from deploy.record import Record, Recorder
from deploy.run import outcome_of
from sim_bridge.actuation import BaseDrive
from sim_bridge.scenario import load_scenario, resolve

pytestmark = pytest.mark.xdist_group("pipeline")  # real processes: one pipeline at a time
SCENARIO = "empty"
HOSTILE_RATE_HZ = 100
ROBOT = load_robot()
HOSTILE_V, HOSTILE_W = ROBOT.max_linear_mps, ROBOT.max_angular_radps  # nothing to clamp
WAKE_S = 0.5


class Hostile:
    """The viewer's session: cmd_vel at HOSTILE_RATE_HZ, stamped with the latest clock seen."""

    def __init__(self, session: zenoh.Session, namespace: str) -> None:
        self._stamp = Header()
        self._stop = threading.Event()
        self.sent = 0
        session.declare_subscriber(TOPICS["clock"].key(namespace), self._on_clock)
        self._publisher = session.declare_publisher(TOPICS["cmd_vel"].key(namespace))
        self._thread = threading.Thread(target=self._send, daemon=True)
        self._thread.start()

    def _on_clock(self, sample: zenoh.Sample) -> None:
        clock = Clock.decode(sample.payload.to_bytes())
        self._stamp = Header.at(clock.ns)

    def _send(self) -> None:
        while not self._stop.wait(1 / HOSTILE_RATE_HZ):
            self._publisher.put(Twist.planar(self._stamp, HOSTILE_V, HOSTILE_W).encode())
            self.sent += 1

    def close(self) -> None:
        self._stop.set()
        self._thread.join()


def lockstep_run(root: Path, certs: Path | None) -> tuple[Record, int]:
    """One lockstep run of SCENARIO under `up` (secure with ``certs``, with the viewer's
    cmd_vel all along), to its outcome; the record and the hostile commands sent."""
    scenario_file = resolve(SCENARIO).resolve()
    namespace = f"test_{uuid.uuid4().hex[:10]}"
    deployment = supervise.Deployment(
        scenario_file,
        namespace=namespace,
        clock="lockstep",
        port=free_port(),
        host=LOOPBACK,
        certs=certs,
    )
    run_dir = supervise.RunDir(root / ("secure" if certs else "plain"))
    supervise.up(deployment, run_dir)
    hostile, viewer = None, None
    try:
        with zenoh.open(deployment.session_config()) as session:
            if certs is not None:
                conf = zenoh.Config.from_file(str(certs / f"{secure.VIEWER}.json5"))
                conf.insert_json5("connect/endpoints", json.dumps([deployment.join]))
                viewer = zenoh.open(conf)
                hostile = Hostile(viewer, namespace)
            wake = threading.Event()
            timeout_s = load_scenario(scenario_file).timeout_s
            recorder = Recorder(session, namespace, on_end=wake.set, end_s=timeout_s)
            while outcome_of(recorder.snapshot(), timeout_s) is None:
                wake.wait(WAKE_S)
                wake.clear()
            recorder.close()
        return recorder.record, 0 if hostile is None else hostile.sent
    finally:
        if hostile is not None:
            hostile.close()
        if viewer is not None:
            viewer.close()
        supervise.down(run_dir)


def test_the_viewers_commands_leave_the_lockstep_run_as_it_was(
    tmp_path_factory: pytest.TempPathFactory,
) -> None:
    root = tmp_path_factory.mktemp("sl")  # short: supervisord's socket path
    make_certs(root / "certs")
    plain, _ = lockstep_run(root, None)
    secured, sent = lockstep_run(root, root / "certs")
    assert sent > HOSTILE_RATE_HZ  # more than a second of them
    assert plain.arrived_t is not None and secured.arrived_t == plain.arrived_t
    # the recorder joins after `up` returns, when the clock may have begun: compare from the
    # later first row to the arrival
    start = max(plain.truth[0][0], secured.truth[0][0])

    def rows(record: Record) -> list[tuple]:
        return [row for row in record.truth if start <= row[0] <= plain.arrived_t]

    assert len(rows(plain)) > 100
    assert rows(secured) == rows(plain)


def test_the_hostile_command_would_drive_a_sim_that_took_it() -> None:
    """The check above could pass with a command the sim ignores: this one, stamped now and
    within the limits, is what the sim would follow."""
    base = BaseDrive(ROBOT)
    assert base.command(HOSTILE_V, HOSTILE_W, 3.0) is None  # nothing clamped
    assert base.target(3.0) == (HOSTILE_V, HOSTILE_W)
