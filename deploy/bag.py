"""``reactive-nav record``: every key of a namespace into a rosbag2 bag with MCAP storage
(docs/recording.md), which ``ros2 bag info``/``play``, Foxglove and Lichtblick open.

Each key is a channel of its ROS 2 type under its ROS topic name (``NS/scan_raw`` on
``/scan_raw``, sensor_msgs/msg/LaserScan, CDR with its ``ros2msg`` schema; common/ros2.py),
and the scene the live view shows is kept too: ``/tf``, ``/path``, ``/markers``
(common/ros2_scene.py), so that Foxglove plays a bag back as it shows the robot live.
Beside it, on ``/reactive_nav/raw/<topic>``, the sample's exact msgpack payload
(reactive_nav_msgs/msg/Payload), for exact replay. Images are the exception: their ROS 2 form
holds every field of ours byte for byte, so an image is kept once (30 of them a second would
double the bag). A payload no decoder takes is kept on its raw channel only, and counted.

The log time of a message is the sim time it is of: its header's stamp (the sensor sample's,
propagated through the stages), a clock's time; a key of no known topic takes the last clock's.
A recording adds no publisher and no process to the pipeline: it only subscribes.
"""

from __future__ import annotations

import argparse
import json
import logging
import queue
import sys
import threading
import time
from collections import Counter
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import zenoh
from rosbags.rosbag2 import Reader, ReaderError, Writer
from rosbags.rosbag2.enums import CompressionFormat, CompressionMode, StoragePlugin

from common import ros2
from common.messages import Clock, Image, MessageError
from common.node import (
    add_connection_args,
    configure_logging,
    install_stop_handlers,
    name_process,
    stop_with_parent,
    zenoh_config,
)
from common.robot import load_robot
from common.ros2_scene import DERIVED, Scene
from common.topics import (
    DEFAULT_NAMESPACE,
    RECORD_TOKEN,
    TOPICS,
    Topic,
    check_namespace,
    liveliness_key,
)

log = logging.getLogger(__name__)

BAG_VERSION = 9  # rosbag2's metadata version of Jazzy and later
RAW_PREFIX = "/reactive_nav/raw"
RUN_CHANNEL = "/reactive_nav/run"  # std_msgs/msg/String: the run's settings as JSON (replay's)
EXACT_ROS2_FORM = (Image,)  # types whose ROS 2 form is every field of ours: no raw channel


class BagWriter:
    """Writes samples (key, payload) of one namespace into a new bag directory ``path``.
    Not thread-safe: :class:`BagRecorder` feeds it from one thread."""

    def __init__(self, path: Path, namespace: str, compress: bool = True) -> None:
        self.path = path
        self.namespace = namespace
        self._writer = Writer(path, version=BAG_VERSION, storage_plugin=StoragePlugin.MCAP)
        if compress:  # zstd chunks, MCAP's own compression (readers need nothing else)
            self._writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
        self._writer.set_custom_data("reactive_nav.namespace", namespace)
        self._writer.open()
        self._connections: dict[str, object] = {}
        self._topics = {topic.key(namespace): topic for topic in TOPICS.values()}
        self._prefix = f"{namespace}/"
        self._clock_ns = 0
        self._scene = Scene(load_robot())  # /tf, /path and /markers, as the live view has them
        self.counts: Counter[str] = Counter()  # channel -> messages
        self.malformed: Counter[str] = Counter()  # key -> payloads no decoder took
        self.first_ns: int | None = None
        self.last_ns = 0

    def write(self, key: str, payload: bytes) -> None:
        topic = self._topics.get(key)
        message = None
        if topic is not None:
            try:
                message = topic.decode(payload)
            except MessageError as exc:
                self.malformed[key] += 1
                log.warning("record: kept only the raw payload of a malformed %s: %s", key, exc)
        stamp_ns = self._clock_ns if message is None else ros2.message_stamp(message).ns
        if isinstance(message, Clock):
            self._clock_ns = stamp_ns
        if message is not None:
            self._put(
                f"/{topic.suffix}", ros2.ros2_type(topic.type), stamp_ns, ros2.serialize(message)
            )
            for channel, ros_message in self._scene.update(topic.name, message):
                data = bytes(ros2.TYPESTORE.serialize_cdr(ros_message, DERIVED[channel]))
                self._put(channel, DERIVED[channel], stamp_ns, data)
        if message is None or not isinstance(message, EXACT_ROS2_FORM):
            name = topic.suffix if topic is not None else key.removeprefix(self._prefix)
            self._put(
                f"{RAW_PREFIX}/{name}", ros2.PAYLOAD_TYPE, stamp_ns, ros2.payload_cdr(key, payload)
            )

    def write_run(self, run: dict[str, Any]) -> None:
        """The settings of the run recorded (scenario file, profile, clock, settings), as JSON
        at sim time 0 on :data:`RUN_CHANNEL`, so that a replay can start the same controllers."""
        text = ros2.TYPESTORE.types["std_msgs/msg/String"](data=json.dumps(run))
        data = bytes(ros2.TYPESTORE.serialize_cdr(text, "std_msgs/msg/String"))
        self._put(RUN_CHANNEL, "std_msgs/msg/String", 0, data)

    def _put(self, channel: str, ros_type: str, stamp_ns: int, data: bytes) -> None:
        """``data`` (CDR of ``ros_type``) on ``channel`` at sim time ``stamp_ns``."""
        connection = self._connections.get(channel)
        if connection is None:
            connection = self._writer.add_connection(channel, ros_type, typestore=ros2.TYPESTORE)
            self._connections[channel] = connection
        self._writer.write(connection, stamp_ns, data)
        self.counts[channel] += 1
        self.first_ns = stamp_ns if self.first_ns is None else min(self.first_ns, stamp_ns)
        self.last_ns = max(self.last_ns, stamp_ns)

    def close(self) -> None:
        self._writer.close()

    def summary(self) -> str:
        span = 0.0 if self.first_ns is None else (self.last_ns - self.first_ns) / 1e9
        malformed = sum(self.malformed.values())
        return (
            f"{self.path}: {sum(self.counts.values())} messages on {len(self.counts)} channels, "
            f"{span:.2f} s of sim time"
            + (f"; {malformed} malformed payloads kept raw" if malformed else "")
        )


class BagRecorder:
    """Subscribes to every key of ``namespace`` in ``session`` and writes them on a thread of
    its own, so a subscriber callback only copies the payload into a queue."""

    def __init__(
        self, session: zenoh.Session, namespace: str, path: Path, compress: bool = True
    ) -> None:
        self.bag = BagWriter(path, namespace, compress)
        self._queue: queue.SimpleQueue[tuple[str, bytes] | None] = queue.SimpleQueue()
        self._thread = threading.Thread(target=self._drain, name="bag", daemon=True)
        self._thread.start()
        self._subscriber = session.declare_subscriber(f"{namespace}/**", self._on_sample)

    def _on_sample(self, sample: zenoh.Sample) -> None:
        self._queue.put((str(sample.key_expr), sample.payload.to_bytes()))

    def _drain(self) -> None:
        while (item := self._queue.get()) is not None:
            try:
                self.bag.write(*item)
            except Exception:
                log.exception("record: could not write a sample of %s", item[0])

    def close(self) -> None:
        """Stop subscribing, write what came, and close the bag (its metadata.yaml)."""
        self._subscriber.undeclare()
        self._queue.put(None)
        self._thread.join()
        self.bag.close()


def parser(command: str = "record") -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog=f"reactive-nav {command}",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--namespace", "-n", default=DEFAULT_NAMESPACE)
    p.add_argument(
        "--out",
        "-o",
        type=Path,
        required=True,
        help="the bag directory to create (metadata.yaml and the .mcap in it)",
    )
    p.add_argument(
        "--duration",
        type=float,
        metavar="S",
        help="stop after S seconds of wall time (default: at Ctrl-C or SIGTERM)",
    )
    p.add_argument(
        "--no-compress",
        dest="compress",
        action="store_false",
        help="write the MCAP chunks uncompressed (default: zstd)",
    )
    p.add_argument(
        "--run-settings",
        type=Path,
        metavar="JSON",
        help=f"a run's settings (run --record writes them) to keep on {RUN_CHANNEL}, for a replay",
    )
    p.add_argument(
        "--exit-with-parent",
        type=int,
        metavar="PID",
        help="stop (and close the bag) when the process PID is gone",
    )
    p.add_argument("--log-level", default="WARNING")
    add_connection_args(p)
    return p


def main(argv: Sequence[str], command: str = "record") -> int:
    if command == "bag":
        return info_main(argv, command)
    args = parser(command).parse_args(argv)
    configure_logging(args.log_level, command)
    name_process(command, list(argv))
    try:
        namespace = check_namespace(args.namespace)
    except ValueError as exc:
        print(f"reactive-nav {command}: {exc}", file=sys.stderr)
        return 2
    if args.out.exists():
        print(
            f"reactive-nav {command}: {args.out} exists; a bag is never overwritten",
            file=sys.stderr,
        )
        return 2
    stop = install_stop_handlers()
    if args.exit_with_parent is not None:
        stop_with_parent(stop, args.exit_with_parent)
    try:
        run = None if args.run_settings is None else json.loads(args.run_settings.read_text())
    except (OSError, ValueError) as exc:
        print(f"reactive-nav {command}: --run-settings {args.run_settings}: {exc}", file=sys.stderr)
        return 2
    with zenoh.open(zenoh_config(args)) as session:
        recorder = BagRecorder(session, namespace, args.out, args.compress)
        if run is not None:
            recorder.bag.write_run(run)
        # said once subscribed: who waits for it (run --record) misses nothing after it
        token = session.liveliness().declare_token(liveliness_key(namespace, RECORD_TOKEN))
        print(f"recording {namespace}/** into {args.out} (Ctrl-C to stop)", file=sys.stderr)
        stop.wait(args.duration)
        token.undeclare()
        recorder.close()
    print(f"{recorder.bag.summary()}; {time.process_time():.1f} s of CPU", flush=True)
    return 0


def info(path: Path) -> str:
    """What ``ros2 bag info`` says of a bag: its storage, duration, span and messages, then each
    channel with its type and count."""
    with Reader(path) as reader:
        rows = sorted((c.topic, c.msgtype, c.msgcount) for c in reader.connections)
        files = sorted(path.glob("*.mcap"))
        lines = [
            f"Files:             {', '.join(f.name for f in files)}",
            f"Bag size:          {sum(f.stat().st_size for f in files) / 1e6:.1f} MB",
            "Storage id:        mcap",
            f"Duration:          {reader.duration / 1e9:.3f} s",
            f"Start:             {reader.start_time / 1e9:.3f} s (sim time)",
            f"End:               {reader.end_time / 1e9:.3f} s (sim time)",
            f"Messages:          {reader.message_count}",
            f"Topic information: {len(rows)} topics",
        ]
    width = max(len(topic) for topic, _, _ in rows)
    type_width = max(len(msgtype) for _, msgtype, _ in rows)
    lines += [f"  {t:<{width}}  {m:<{type_width}}  {n:>7}" for t, m, n in rows]
    return "\n".join(lines)


def info_main(argv: Sequence[str], command: str = "bag") -> int:
    p = argparse.ArgumentParser(prog=f"reactive-nav {command}", description="what a bag holds")
    p.add_argument("verb", choices=("info",))
    p.add_argument("bag", type=Path, metavar="BAG")
    args = p.parse_args(argv)
    try:
        print(info(args.bag))
    except (OSError, ReaderError) as exc:
        print(f"reactive-nav {command} info: {args.bag}: {exc}", file=sys.stderr)
        return 2
    return 0


def topic_of_channel(channel: str) -> Topic | None:
    """The topic a bag's ROS 2 channel holds (None for a raw channel or an unknown one)."""
    for topic in TOPICS.values():
        if channel == f"/{topic.suffix}":
            return topic
    return None
