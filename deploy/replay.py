"""``reactive-nav replay BAG [--check] [--set SERVICE.NAME=VALUE]``: the controllers on a
recorded run's sensor data, with no sim (docs/recording.md#replay).

The five controllers start as ``run`` starts them, with the recorded run's scenario, profile
and settings (``--set`` adds to them); then the recorded clock, scan, image and joint states
are published again, tick by tick, from their exact payloads. In lockstep each tick waits, as
the sim does, for the mixer's commands for it; in realtime ticks go at the wall clock's pace.
The replay is open loop: the robot's motion is the recorded one, whatever the controllers now
command.

``--check`` compares what the controllers publish with what the bag holds, key by key and stamp
by stamp, and reports the first divergence (tick, key, both values). Lockstep runs are
deterministic, so the same profile and settings give none; a changed parameter shows where
the behaviour departs. Exit status: 0, or 1 for a divergence, 2 for a bad bag or setting.
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
import tempfile
import threading
import time
from collections import defaultdict
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import msgpack
import zenoh
from rosbags.rosbag2 import Reader

from common import ros2
from common.liveliness import Liveliness
from common.messages import Clock, Image
from common.node import configure_logging
from common.topics import TOPICS, liveliness_key
from deploy.bag import RAW_PREFIX, RUN_CHANNEL
from deploy.launch import (
    Processes,
    endpoint,
    free_port,
    router_config,
)
from deploy.run import START_TIMEOUT_S, RunConfig, checked_settings, service_commands
from deploy.services import CONTROLLERS

log = logging.getLogger(__name__)

REPLAYER = "replay"  # its liveliness token stands for the sim's
INPUTS = ("clock", "scan", "image", "depth", "joint_states")  # what the sim published to them
WAIT_FOR = ("cmd_vel", "head_command")  # a tick is done once both are in (as the sim's wait)
DEADLINE_S = 2.0  # lockstep: the most one tick waits for its commands (a miss, counted)
SETTLE_TICKS = 10  # outputs of the last ticks replayed may still be on their way: not compared


@dataclass
class Recording:
    """A bag's run: its settings, each tick's inputs (payloads in publishing order) and every
    controller output (key name -> stamp -> payloads)."""

    run: dict[str, Any]
    ticks: list[tuple[Clock, list[tuple[str, bytes]]]]
    outputs: dict[str, dict[int, list[bytes]]] = field(default_factory=dict)


def read_recording(path: Path) -> Recording:
    """ValueError naming the bag and what it lacks."""
    run: dict[str, Any] | None = None
    by_stamp: dict[str, dict[int, list[bytes]]] = defaultdict(lambda: defaultdict(list))
    topics = {f"{RAW_PREFIX}/{t.suffix}": name for name, t in TOPICS.items()}
    images = {f"/{TOPICS[n].suffix}": n for n in ("image", "depth")}
    with Reader(path) as reader:
        for connection, stamp_ns, data in reader.messages():
            if connection.topic == RUN_CHANNEL:
                run = json.loads(ros2.TYPESTORE.deserialize_cdr(data, "std_msgs/msg/String").data)
            elif connection.topic in topics:
                by_stamp[topics[connection.topic]][stamp_ns].append(ros2.payload_from_cdr(data)[1])
            elif connection.topic in images:  # kept once, as ROS 2 (exact): re-encode it
                image = ros2.deserialize(data, Image)
                by_stamp[images[connection.topic]][stamp_ns].append(image.encode())
    if run is None:
        raise ValueError(f"{path}: no {RUN_CHANNEL} channel (record it with `run --record`)")
    if not by_stamp["clock"]:
        raise ValueError(f"{path}: no clock recorded")
    ticks = []
    for stamp_ns in sorted(by_stamp["clock"]):
        payloads = [
            (name, payload)
            for name in INPUTS
            for payload in by_stamp.get(name, {}).get(stamp_ns, [])
        ]
        ticks.append((TOPICS["clock"].decode(by_stamp["clock"][stamp_ns][0]), payloads))
    outputs = {
        name: dict(stamps) for name, stamps in by_stamp.items() if name not in (*INPUTS, "truth")
    }
    return Recording(run, ticks, outputs)


@dataclass(frozen=True)
class Divergence:
    stamp_ns: int
    key: str
    recorded: Any
    replayed: Any

    def __str__(self) -> str:
        return (
            f"first divergence at t = {self.stamp_ns / 1e9:.2f} s on {self.key}: "
            f"recorded {self.recorded}, replayed {self.replayed}"
        )


def first_divergence(
    recorded: dict[str, dict[int, list[bytes]]],
    replayed: dict[str, dict[int, list[bytes]]],
    until_ns: int,
) -> Divergence | None:
    """The earliest (stamp, key) up to ``until_ns`` whose payloads differ or exist on one side
    only; None if there is none."""
    found: list[Divergence] = []
    for name in sorted(set(recorded) | set(replayed)):
        mine, theirs = recorded.get(name, {}), replayed.get(name, {})
        for stamp_ns in sorted(set(mine) | set(theirs)):
            if stamp_ns > until_ns:
                break
            a, b = mine.get(stamp_ns, []), theirs.get(stamp_ns, [])
            if a != b:
                found.append(Divergence(stamp_ns, TOPICS[name].suffix, _show(a), _show(b)))
                break
    return min(found, key=lambda d: (d.stamp_ns, d.key), default=None)


def _show(payloads: Iterable[bytes]) -> Any:
    """A payload as its msgpack map, without the header (the stamp is said already)."""
    shown = []
    for payload in payloads:
        data = msgpack.unpackb(payload, raw=False)
        if isinstance(data, dict):
            data.pop("header", None)
        shown.append(data)
    return shown[0] if len(shown) == 1 else (shown or "nothing")


class Replayer:
    """Publishes a recording's inputs and collects the controllers' outputs, in one session."""

    def __init__(self, session: zenoh.Session, namespace: str, lockstep: bool) -> None:
        self._namespace = namespace
        self._lockstep = lockstep
        self._publishers = {
            name: session.declare_publisher(
                TOPICS[name].key(namespace), congestion_control=zenoh.CongestionControl.BLOCK
            )
            for name in INPUTS
        }
        self._condition = threading.Condition()
        self.outputs: dict[str, dict[int, list[bytes]]] = defaultdict(lambda: defaultdict(list))
        self._latest = dict.fromkeys(WAIT_FOR, -1)
        watched = [t for t in TOPICS if t not in (*INPUTS, "truth")]
        self._subscribers = [
            session.declare_subscriber(TOPICS[name].key(namespace), self._collector(name))
            for name in watched
        ]
        self.misses = 0

    def _collector(self, name: str):
        topic = TOPICS[name]

        def on_sample(sample: zenoh.Sample) -> None:
            payload = sample.payload.to_bytes()
            try:
                stamp_ns = ros2.message_stamp(topic.decode(payload)).ns
            except ValueError:
                log.warning("replay: a malformed %s from the controllers", name)
                return
            with self._condition:
                self.outputs[name][stamp_ns].append(payload)
                if name in self._latest:
                    self._latest[name] = max(self._latest[name], stamp_ns)
                    self._condition.notify_all()

        return on_sample

    def play(self, ticks: Sequence[tuple[Clock, list[tuple[str, bytes]]]]) -> None:
        start = time.monotonic()
        for clock, payloads in ticks:
            if not self._lockstep:
                time.sleep(max(0.0, start + clock.clock.ns / 1e9 - time.monotonic()))
            for name, payload in payloads:
                self._publishers[name].put(payload)
            if self._lockstep:
                with self._condition:
                    done = self._condition.wait_for(
                        lambda ns=clock.clock.ns: min(self._latest.values()) >= ns, DEADLINE_S
                    )
                self.misses += not done

    def close(self) -> None:
        for subscriber in self._subscribers:
            subscriber.undeclare()
        for publisher in self._publishers.values():
            publisher.undeclare()


def replay(
    path: Path, overrides: Sequence[str], clock: str | None, out: Path
) -> tuple[Recording, Replayer]:
    """Start the controllers with the recording's settings and ``overrides``, play it to them,
    stop them; the recording and what they published."""
    recording = read_recording(path)
    run = recording.run
    clock = clock or run["clock"]
    settings, _ = checked_settings(None, [*run["settings"], *overrides], run["profile"])
    namespace = run["namespace"]
    connect = endpoint(free_port())
    scenario = out / f"{run['scenario_name']}.toml"
    scenario.write_text(run["scenario_toml"])
    config = RunConfig(str(scenario), out, clock=clock, profile=run["profile"], namespace=namespace)
    commands = service_commands(config, str(scenario), connect, settings)  # as run starts them
    processes = Processes(out / "logs")
    with zenoh.open(router_config(connect)) as session:
        token = session.liveliness().declare_token(liveliness_key(namespace, REPLAYER))
        replayer = Replayer(session, namespace, clock == "lockstep")
        liveliness = Liveliness(session, namespace)
        try:
            for name in CONTROLLERS:
                processes.start(name, commands[name])
            missing = liveliness.wait_for(
                CONTROLLERS, START_TIMEOUT_S, give_up=lambda: bool(processes.exited())
            )
            if missing or processes.exited():
                raise RuntimeError(f"not alive after start: {', '.join(sorted(missing))}")
            replayer.play(recording.ticks)
        finally:
            processes.stop()
            liveliness.close()
            replayer.close()
            token.undeclare()
    return recording, replayer


def main(argv: Sequence[str], command: str = "replay") -> int:
    parser = argparse.ArgumentParser(
        prog=f"reactive-nav {command}",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("bag", type=Path, metavar="BAG", help="a bag that `run --record` wrote")
    parser.add_argument(
        "--check", action="store_true", help="report the first divergence from the recording"
    )
    parser.add_argument(
        "--clock",
        choices=("lockstep", "realtime"),
        help="how ticks are paced (default: the recorded run's clock)",
    )
    parser.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="SERVICE.NAME=VALUE",
        help="a controller's parameter, over the recorded run's settings (repeatable)",
    )
    parser.add_argument("--log-level", default="WARNING")
    args = parser.parse_args(list(argv))
    configure_logging(args.log_level, command)
    with tempfile.TemporaryDirectory(prefix="replay_") as scratch:
        try:
            recording, replayer = replay(args.bag, args.overrides, args.clock, Path(scratch))
        except (ValueError, KeyError, OSError) as exc:
            print(f"reactive-nav {command}: {exc}", file=sys.stderr)
            return 2
    ticks = len(recording.ticks)
    print(f"replayed {ticks} ticks of {args.bag} ({replayer.misses} deadline misses)")
    if not args.check:
        return 0
    last_ns = recording.ticks[-1][0].clock.ns
    until_ns = last_ns - SETTLE_TICKS * recording.ticks[-1][0].period_ns
    divergence = first_divergence(recording.outputs, replayer.outputs, until_ns)
    keys = ", ".join(sorted(TOPICS[name].suffix for name in recording.outputs))
    if divergence is None:
        print(f"0 divergences up to t = {until_ns / 1e9:.2f} s ({keys})")
        return 0
    print(divergence)
    return 1
