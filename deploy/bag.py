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

While recording, each sample's key and payload only go into a spool beside the bag
(``BAG.spool``, LZ4-framed); the bag is written from it when the recording stops. Converting
and writing as samples come took ~0.5 s of CPU per sim second, which a 2-core machine takes
from the pipeline (docs/performance.md); ``--live`` still does that. A recorder killed before
it wrote its bag leaves its spool, which ``reactive-nav bag convert BAG.spool`` turns into
the bag.
"""

from __future__ import annotations

import argparse
import json
import logging
import queue
import shutil
import struct
import sys
import threading
import time
from collections import Counter
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

import lz4.frame
import zenoh
from rosbags.rosbag2 import Reader, ReaderError, Writer, WriterError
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
SPOOL_SUFFIX = ".spool"
SPOOL_MAGIC = b"reactive-nav spool 1\n"
SPOOL_RECORD = struct.Struct("<HI")  # a sample: its key's length, its payload's; then both
SPOOL_END = SPOOL_RECORD.pack(0, 0)  # the end mark (no key is empty)
PARTIAL_SUFFIX = ".partial"  # a bag being written from its spool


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


def spool_path(bag: Path) -> Path:
    """Where the recording of ``bag`` spools its samples: beside the bag's directory."""
    return bag.with_name(bag.name + SPOOL_SUFFIX)


class Spool:
    """Samples (key, payload) appended in arrival order to an LZ4-framed file, after a header
    that says the namespace and the run's settings, and ended by an end mark when closed (a
    spool without one was cut short). Appending is thread-safe and costs a copy and a fast
    compression (the sim's 921 kB images shrink ~40×, in 0.2 ms)."""

    def __init__(self, path: Path, namespace: str, run: dict[str, Any] | None = None) -> None:
        self.path = path
        self._file = lz4.frame.open(path, mode="xb")  # never over an earlier spool
        header = json.dumps({"namespace": namespace, "run": run}).encode()
        self._file.write(SPOOL_MAGIC + struct.pack("<I", len(header)) + header)
        self._file.flush()  # a frame of its own: a spool cut short still says what it is
        self._lock = threading.Lock()
        self.count = 0
        self.error: OSError | None = None  # the first write that failed: nothing kept after it

    def append(self, key: str, payload: bytes) -> None:
        """One sample; none after :meth:`close` (a callback still running as the subscriber
        goes is too late for the recording) or after a failed write (said by :meth:`close`)."""
        raw_key = key.encode()
        record = SPOOL_RECORD.pack(len(raw_key), len(payload)) + raw_key + payload
        with self._lock:
            if self._file.closed or self.error is not None:
                return
            try:
                self._file.write(record)
            except OSError as exc:  # a full disk: this callback's thread cannot say it
                self.error = exc
                log.error("record: %s: could not spool a sample of %s: %s", self.path, key, exc)
                return
            self.count += 1

    def close(self) -> None:
        """The end mark, then the file closed; raises the first failed write, if any."""
        with self._lock:
            if self._file.closed:
                return
            try:
                if self.error is None:
                    self._file.write(SPOOL_END)
            finally:
                self._file.close()
        if self.error is not None:
            raise OSError(f"{self.path}: spooling stopped after {self.count} samples: {self.error}")


class SpoolError(ValueError):
    """A file that is not a spool; the message names the file and what was wrong."""


class SpoolReader:
    """A spool's header (``namespace``, ``run``) and, iterated once, its samples in order.
    After the iteration ``cut`` says why a spool without its end mark ended (its recorder
    killed: the samples up to its last whole LZ4 block are given), None for a whole one."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.count = 0
        self.cut: str | None = None
        self._file = lz4.frame.open(path, mode="rb")
        try:
            self.namespace, self.run = self._header()
        except (EOFError, RuntimeError, OSError, struct.error, ValueError) as exc:
            self._file.close()
            if isinstance(exc, SpoolError):
                raise
            raise SpoolError(f"{path}: its header is unreadable: {exc}") from exc

    def _header(self) -> tuple[str, dict[str, Any] | None]:
        magic = self._file.read(len(SPOOL_MAGIC))
        if magic != SPOOL_MAGIC:
            raise SpoolError(f"{self.path}: not a reactive-nav spool (it starts {magic[:24]!r})")
        (length,) = struct.unpack("<I", self._file.read(4))
        header = json.loads(self._file.read(length))
        if not isinstance(header, dict) or not isinstance(header.get("namespace"), str):
            raise SpoolError(f"{self.path}: its header has no namespace: {header!r:.80}")
        run = header.get("run")
        if run is not None and not isinstance(run, dict):
            raise SpoolError(f"{self.path}: its header's run is not a table: {run!r:.80}")
        return header["namespace"], run

    def close(self) -> None:
        self._file.close()

    def __iter__(self) -> Iterator[tuple[str, bytes]]:
        with self._file as file:
            try:
                while True:
                    head = file.read(SPOOL_RECORD.size)
                    if len(head) != SPOOL_RECORD.size:
                        raise EOFError("no end mark" if not head else "a sample cut short")
                    if head == SPOOL_END:
                        return
                    key_length, payload_length = SPOOL_RECORD.unpack(head)
                    raw_key = file.read(key_length)
                    payload = file.read(payload_length)
                    if len(raw_key) != key_length or len(payload) != payload_length:
                        raise EOFError("a sample cut short")
                    yield raw_key.decode(), payload
                    self.count += 1
            except (EOFError, RuntimeError, OSError, struct.error, UnicodeDecodeError) as exc:
                self.cut = f"{self.path}: cut short after {self.count} samples ({exc})"
                log.warning("%s: the rest is lost", self.cut)


def convert_spool(spool: Path, bag: Path, compress: bool = True) -> tuple[BagWriter, str | None]:
    """The bag ``bag`` from the spool ``spool``, each sample written as if it had come live (one
    that cannot be is logged and left out, as live), and why the spool ended short (None: it
    was whole). The bag is written in ``bag.partial/`` and moved to ``bag`` once closed, so a
    conversion cut short leaves no half bag (and the next one starts again)."""
    reader = SpoolReader(spool)
    partial = bag.with_name(bag.name + PARTIAL_SUFFIX)
    try:
        if bag.exists():
            raise FileExistsError(f"{bag} exists; a bag is never overwritten")
        shutil.rmtree(partial, ignore_errors=True)  # a conversion killed before
        partial.mkdir()
        writer = BagWriter(partial / bag.name, reader.namespace, compress)
    except BaseException:
        reader.close()
        raise
    try:
        if reader.run is not None:
            writer.write_run(reader.run)
        for key, payload in reader:
            try:
                writer.write(key, payload)
            except Exception:
                log.exception("record: could not write a sample of %s", key)
    finally:
        writer.close()
    (partial / bag.name).rename(bag)
    partial.rmdir()
    writer.path = bag
    return writer, reader.cut


class BagRecorder:
    """Subscribes to every key of ``namespace`` in ``session``. By default each sample only goes
    into a :class:`Spool`, and :meth:`close` writes the bag from it (then removes it); with
    ``live``, a thread of its own writes the bag as samples come (a subscriber callback only
    queues the payload)."""

    def __init__(
        self,
        session: zenoh.Session,
        namespace: str,
        path: Path,
        compress: bool = True,
        run: dict[str, Any] | None = None,
        live: bool = False,
    ) -> None:
        self.path, self.compress = path, compress
        self.bag: BagWriter | None = None
        self.spool: Spool | None = None
        self._thread: threading.Thread | None = None
        self.recording_cpu_s = self.converting_cpu_s = 0.0
        if live:
            self.bag = BagWriter(path, namespace, compress)
            if run is not None:
                self.bag.write_run(run)
            self._queue: queue.SimpleQueue[tuple[str, bytes] | None] = queue.SimpleQueue()
            self._thread = threading.Thread(target=self._drain, name="bag", daemon=True)
            self._thread.start()
            callback = self._queue_sample
        else:
            if path.exists():  # as BagWriter would say, before a whole recording is spooled
                raise FileExistsError(f"{path} exists; a bag is never overwritten")
            self.spool = Spool(spool_path(path), namespace, run)
            callback = self._spool_sample
        self._started_cpu_s = time.process_time()
        self._subscriber = session.declare_subscriber(f"{namespace}/**", callback)

    def _spool_sample(self, sample: zenoh.Sample) -> None:
        self.spool.append(str(sample.key_expr), sample.payload.to_bytes())

    def _queue_sample(self, sample: zenoh.Sample) -> None:
        self._queue.put((str(sample.key_expr), sample.payload.to_bytes()))

    def _drain(self) -> None:
        while (item := self._queue.get()) is not None:
            try:
                self.bag.write(*item)
            except Exception:
                log.exception("record: could not write a sample of %s", item[0])

    def close(self) -> BagWriter:
        """Stop subscribing, write what came, and close the bag (its metadata.yaml)."""
        self._subscriber.undeclare()
        if self._thread is not None:
            self._queue.put(None)
            self._thread.join()
            self.bag.close()
            self.recording_cpu_s = time.process_time() - self._started_cpu_s
            return self.bag
        self.spool.close()  # raises a failed write: the spool is kept, converted by hand
        stopped_cpu_s = time.process_time()
        self.recording_cpu_s = stopped_cpu_s - self._started_cpu_s
        self.bag, cut = convert_spool(self.spool.path, self.path, self.compress)
        self.converting_cpu_s = time.process_time() - stopped_cpu_s
        if cut is not None:  # this process wrote it whole: something else cut it
            raise OSError(f"{cut}; the bag has what came before, the spool is kept")
        self.spool.path.unlink()
        return self.bag

    def summary(self) -> str:
        converting = f", {self.converting_cpu_s:.1f} s writing the bag" if self.spool else ""
        return (
            f"{self.bag.summary()}; {self.recording_cpu_s:.1f} s of CPU while recording"
            + converting
        )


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
        "--live",
        action="store_true",
        help=f"write the bag as samples come (default: spool them into BAG{SPOOL_SUFFIX} and "
        "write the bag when the recording stops, which takes the pipeline's CPU only after it)",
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
    if spool_path(args.out).exists():
        print(
            f"reactive-nav {command}: {spool_path(args.out)} exists, a recording's that never "
            f"wrote its bag: `reactive-nav bag convert {spool_path(args.out)}` writes it",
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
        recorder = BagRecorder(session, namespace, args.out, args.compress, run, args.live)
        # said once subscribed: who waits for it (run --record) misses nothing after it
        token = session.liveliness().declare_token(liveliness_key(namespace, RECORD_TOKEN))
        print(f"recording {namespace}/** into {args.out} (Ctrl-C to stop)", file=sys.stderr)
        stop.wait(args.duration)
        token.undeclare()
        try:
            recorder.close()
        except (OSError, WriterError) as exc:
            spool = recorder.spool.path if recorder.spool else None
            kept = f"; the samples are kept in {spool}" if spool and spool.exists() else ""
            print(f"reactive-nav {command}: writing {args.out}: {exc}{kept}", file=sys.stderr)
            return 1
    print(recorder.summary(), flush=True)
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
    p = argparse.ArgumentParser(
        prog=f"reactive-nav {command}",
        description=f"info BAG: what a bag holds; convert BAG{SPOOL_SUFFIX}: the bag from the "
        "spool a recording left (its recorder killed before it wrote the bag)",
    )
    p.add_argument("verb", choices=("info", "convert"))
    p.add_argument("bag", type=Path, metavar="BAG", help="a bag (info) or a spool (convert)")
    args = p.parse_args(argv)
    try:
        if args.verb == "info":
            print(info(args.bag))
            return 0
        if args.bag.suffix != SPOOL_SUFFIX:
            raise SpoolError(f"expected a spool, NAME{SPOOL_SUFFIX}")
        writer, cut = convert_spool(args.bag, args.bag.with_suffix(""))
    except (OSError, ReaderError, WriterError, SpoolError) as exc:
        print(f"reactive-nav {command} {args.verb}: {args.bag}: {exc}", file=sys.stderr)
        return 2
    print(writer.summary())
    if cut is None:
        args.bag.unlink()
    else:  # as a killed recorder leaves it: said, and the spool kept
        print(f"reactive-nav {command} convert: {cut}; the spool is kept", file=sys.stderr)
    return 0


def topic_of_channel(channel: str) -> Topic | None:
    """The topic a bag's ROS 2 channel holds (None for a raw channel or an unknown one)."""
    for topic in TOPICS.values():
        if channel == f"/{topic.suffix}":
            return topic
    return None
