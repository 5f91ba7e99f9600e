"""``reactive-nav fuzz``: random and mutated payloads into every decoder (docs/reliability.md).

Each topic's decoder (msgpack, with the topic's constraints) and each robot topic's CDR decoder
(what ros2_gateway and the sim in ROS 2 mode read) gets ``--count`` payloads derived from a
valid one: truncated, bit-flipped, a field of the wrong type, a huge declared length, NaN and
inf, an extra or a missing field, random bytes, another topic's payload. A decoder may decode a
payload or raise MessageError; anything else is a failure, as is a decode slower than
:data:`SLOW_S` (a hang) or one that allocates more than :data:`ALLOC_FACTOR` times the payload's
size plus :data:`ALLOC_SLACK_BYTES` (checked with tracemalloc on one payload in
:data:`ALLOC_EVERY`). Exit status 1 if any failed, with the first payloads that did.

``--live``: instead, ``--per-key`` malformed payloads (mutations that the decoder refuses, so
none can act) on every key that the live services of ``--namespace`` subscribe to, at
``--rate`` a second; each service must drop and count them (``list`` shows the counts) and go
on.
"""

from __future__ import annotations

import argparse
import math
import random
import struct
import sys
import time
import tracemalloc
from collections import Counter
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from typing import Any

import msgpack
import numpy as np
import zenoh

from common.camera import reference_features
from common.messages import (
    Clock,
    Float32MultiArray,
    Header,
    Image,
    Int32,
    JointState,
    JointTrajectory,
    JointTrajectoryPoint,
    LaserScan,
    Marker,
    Message,
    MessageError,
    MixStatus,
    PointCloud,
    SimTruth,
    TagDetection,
    Time,
    Twist,
    Vector3,
)
from common.node import add_connection_args, query_infos, zenoh_config
from common.robot import Robot, load_robot
from common.topics import DEFAULT_NAMESPACE, TOPICS, topic_for_key

SLOW_S = 5.0  # a decode this long is a hang: a valid image takes ~1 ms, a loaded machine
# stalls a process for a second now and then, a loop over a forged length would take minutes
ALLOC_FACTOR = 4  # a decoder's peak allocation, in payload sizes, beyond ALLOC_SLACK_BYTES
ALLOC_SLACK_BYTES = 64 * 1024  # what decoding even a tiny payload allocates, with margin
ALLOC_EVERY = 50  # tracemalloc slows a decode ~10x: one payload in this many is measured
SHOWN_FAILURES = 5
LIVE_QUERY_TIMEOUT_S = 3.0
LIVE_RATE_HZ = 2000.0  # malformed payloads a second, all keys together

KINDS = (
    "truncated",
    "bit_flips",
    "wrong_type",
    "huge_length",
    "non_finite",
    "extra_field",
    "missing_field",
    "random_bytes",
    "other_topic",
)
CDR_KINDS = ("truncated", "bit_flips", "huge_length", "random_bytes", "other_topic")
HOSTILE_LEAVES: tuple[Any, ...] = (
    None,
    True,
    -1,
    0,
    2**64 - 1,
    -(2**63),
    1e308,
    -0.0,
    5e-324,
    math.nan,
    math.inf,
    -math.inf,
    "",
    "x" * 1000,
    b"\x00\xff",
    [],
    {},
    [1.0, "a", None],
    {"k": 1},
)
# msgpack and CDR lengths that claim far more than any payload holds
HUGE_MSGPACK = (
    b"\xc6\xff\xff\xff\xff",  # bin 32
    b"\xdb\xff\xff\xff\xff",  # str 32
    b"\xdd\xff\xff\xff\xff",  # array 32
    b"\xdf\xff\xff\xff\xff",  # map 32
    b"\xc9\xff\xff\xff\xff\x00",  # ext 32
)
HUGE_CDR = struct.pack("<I", 0xFFFFFFFF)
Mutator = Callable[[random.Random], tuple[str, bytes]]  # a payload and what kind it is


def sample_messages(robot: Robot) -> dict[str, Message]:
    """A valid message for each topic: what the mutations start from."""
    header = Header(Time(12, 345_000_000), "base_link")
    n = robot.laser_beams
    ranges = np.linspace(0.5, 9.0, n).astype(np.float32)
    ranges[::50] = np.inf
    scan = LaserScan(
        header,
        robot.laser_angle_min_rad,
        robot.laser_angle_max_rad,
        robot.laser_angle_increment_rad,
        0.0,
        1 / robot.laser_rate_hz,
        robot.laser_range_min_m,
        robot.laser_range_max_m,
        ranges,
    )
    pixels = np.random.default_rng(0).integers(0, 255, (48, 64, 3), np.uint8)
    depth = np.full((48, 64), 2.5, np.float32)
    features = reference_features(
        np.array([3.0, 0.0, 1.1]),
        math.pi,
        0.2,
        1.0,
        robot.camera_z_m,
        robot.camera_f_px,
        robot.camera_cx_px,
        robot.camera_cy_px,
    )
    marker = Marker(
        header,
        "os",
        3,
        Marker.SPHERE,
        Marker.ADD,
        Vector3(1, 2, 0),
        Vector3(0.1, 0.1, 0.1),
        (1.0, 0.0, 1.0, 1.0),
    )
    points = PointCloud(header, np.arange(30, dtype=np.float32).reshape(10, 3))
    by_type: dict[type, Message] = {
        LaserScan: scan,
        JointState: JointState(
            header, ["head_1_joint", "head_2_joint"], [0.1, 0.0], [0.5, 0.0], []
        ),
        Clock: Clock(Time(1, 0), 100, 10_000_000, True, False),
        SimTruth: SimTruth(
            header, [1.0, 2.0, 0.5], 0.1, [1.1, 2.0, 1.1, 0.6], [0.2, 0.0], ["seat"], 0.31, 2
        ),
        Twist: Twist.planar(header, 0.2, -0.1),
        JointTrajectory: JointTrajectory(
            header,
            ["head_1_joint", "head_2_joint"],
            [JointTrajectoryPoint([0.3, 0.0], [], Time(0, 10_000_000))],
        ),
        TagDetection: TagDetection(header, True, 0, features.tolist()),
        Int32: Int32(header, 3),
        PointCloud: points,
        Marker: marker,
        MixStatus: MixStatus(
            header, 2, "prediction", "spiral", False, False, 0.77, math.nan, True, 5, 6
        ),
    }
    lists = {"vf": features.tolist(), "spiral_center": [0.5, 0.1], "spiral_cmd": [0.1, 0.0, 0.2]}
    lists["ibvs_cmd"] = [0.1, 0.0, 0.2]
    samples: dict[str, Message] = {}
    for name, topic in TOPICS.items():
        if topic.type is Float32MultiArray:
            samples[name] = Float32MultiArray(header, lists[name])
        elif topic.type is Image:
            samples[name] = (
                Image.from_array(header, depth, Image.DEPTH_ENCODING)
                if name == "depth"
                else Image.from_array(header, pixels)
            )
        else:
            samples[name] = by_type[topic.type]
    return samples


# --- mutations (pure: a valid payload and a random generator in, a payload out) --------------


def _leaves(tree: Any, path: tuple = ()) -> Iterator[tuple]:
    if isinstance(tree, dict):
        for key, value in tree.items():
            yield from _leaves(value, (*path, key))
    elif isinstance(tree, list) and tree:
        for i, value in enumerate(tree):
            yield from _leaves(value, (*path, i))
    else:
        yield path


def _containers(tree: Any, path: tuple = ()) -> Iterator[tuple]:
    if isinstance(tree, dict):
        yield path
        for key, value in tree.items():
            yield from _containers(value, (*path, key))
    elif isinstance(tree, list):
        for i, value in enumerate(tree):
            yield from _containers(value, (*path, i))


def _with(tree: Any, path: tuple, change: Callable[[Any], Any]) -> Any:
    """``tree`` with the node at ``path`` replaced by ``change(node)`` (copied along the path)."""
    if not path:
        return change(tree)
    head, rest = path[0], path[1:]
    if isinstance(tree, dict):
        return {**tree, head: _with(tree[head], rest, change)}
    copy = list(tree)
    copy[head] = _with(tree[head], rest, change)
    return copy


def _pack(tree: Any) -> bytes:
    return msgpack.packb(tree, use_bin_type=True)


def truncated(payload: bytes, rng: random.Random) -> bytes:
    return payload[: rng.randrange(len(payload))]


def bit_flips(payload: bytes, rng: random.Random) -> bytes:
    mutated = bytearray(payload)
    for _ in range(rng.randint(1, 8)):
        mutated[rng.randrange(len(mutated))] ^= 1 << rng.randrange(8)
    return bytes(mutated)


def wrong_type(tree: Any, rng: random.Random) -> bytes:
    paths = list(_leaves(tree))
    for _ in range(rng.randint(1, 3)):
        value = rng.choice(HOSTILE_LEAVES)
        tree = _with(tree, rng.choice(paths), lambda _, v=value: v)
    return _pack(tree)


def non_finite(tree: Any, rng: random.Random) -> bytes:
    paths = list(_leaves(tree))
    value = rng.choice((math.nan, math.inf, -math.inf, 1e308, -1e308))
    return _pack(_with(tree, rng.choice(paths), lambda _: value))


def huge_length(payload: bytes, rng: random.Random) -> bytes:
    """A msgpack header claiming 4 GiB spliced in at a random place."""
    at = rng.randrange(len(payload))
    return payload[:at] + rng.choice(HUGE_MSGPACK) + payload[at : at + rng.randint(0, 16)]


def extra_field(tree: Any, rng: random.Random) -> bytes:
    path = rng.choice(list(_containers(tree)))
    name = rng.choice(("extra", "data", "header", "", "\x00", "x" * 100))
    value = rng.choice(HOSTILE_LEAVES)
    return _pack(_with(tree, path, lambda node: {**node, name: value}))


def missing_field(tree: Any, rng: random.Random) -> bytes:
    paths = [p for p in _containers(tree) if _node(tree, p)]
    path = rng.choice(paths)
    node = _node(tree, path)
    gone = rng.choice(list(node))
    return _pack(_with(tree, path, lambda n: {k: v for k, v in n.items() if k != gone}))


def _node(tree: Any, path: tuple) -> Any:
    for step in path:
        tree = tree[step]
    return tree


def random_bytes(payload: bytes, rng: random.Random) -> bytes:
    return rng.randbytes(rng.randint(0, 2 * len(payload) if len(payload) < 4096 else 4096))


def cdr_huge_length(payload: bytes, rng: random.Random) -> bytes:
    """A CDR sequence or string length of 2³² − 1 written over an aligned word."""
    words = max(1, (len(payload) - 4) // 4)
    at = 4 + 4 * rng.randrange(words)
    return payload[:at] + HUGE_CDR + payload[at + 4 :]


# --- the runs --------------------------------------------------------------------------------


@dataclass
class Tally:
    """What one decoder did with its payloads."""

    decoded: int = 0
    refused: int = 0  # MessageError
    by_kind: Counter[str] = field(default_factory=Counter)
    failures: list[str] = field(default_factory=list)  # unexpected exceptions, hangs, memory
    slowest_s: float = 0.0
    worst_alloc_ratio: float = 0.0  # peak allocation / (payload size + slack), sampled

    @property
    def total(self) -> int:
        return self.decoded + self.refused + len(self.failures)


def fuzz_decoder(
    decode: Callable[[bytes], Any],
    mutate: Mutator,
    count: int,
    seed: int,
    downstream: Callable[[Any], Any] | None = None,
) -> Tally:
    """``count`` payloads from ``mutate`` into ``decode``, each checked as the module says;
    what it decodes goes on into ``downstream``, checked for exceptions only (msgpack's
    encoder takes a 256 KiB buffer whatever it packs)."""
    rng = random.Random(seed)
    tally = Tally()
    for i in range(count):
        kind, payload = mutate(rng)
        tally.by_kind[kind] += 1
        measure = i % ALLOC_EVERY == 0
        if measure:
            tracemalloc.start()
        decoded, elapsed = _checked(decode, payload, kind, tally)
        if measure:
            peak = tracemalloc.get_traced_memory()[1]
            tracemalloc.stop()
            ratio = peak / (ALLOC_FACTOR * len(payload) + ALLOC_SLACK_BYTES)
            tally.worst_alloc_ratio = max(tally.worst_alloc_ratio, ratio)
            if ratio > 1:
                tally.failures.append(f"{kind}: allocated {peak} B for {len(payload)} B")
        if downstream is not None and decoded is not None and decoded is not _REFUSED:
            decoded, more_s = _checked(downstream, decoded, kind, tally)
            elapsed += more_s
        if decoded is _REFUSED:
            tally.refused += 1
        elif decoded is not None:  # None: a failure, in tally already
            tally.decoded += 1
        tally.slowest_s = max(tally.slowest_s, elapsed)
        if elapsed > SLOW_S:
            tally.failures.append(f"{kind}: took {elapsed:.2f} s ({len(payload)} B)")
    return tally


_REFUSED = object()


def _checked(
    decode: Callable[[Any], Any], payload: Any, kind: str, tally: Tally
) -> tuple[Any, float]:
    """(what ``decode`` made of ``payload``, _REFUSED for a MessageError, None for a failure,
    which goes in ``tally``), and how long it took."""
    started = time.perf_counter()
    try:
        result = decode(payload)
    except MessageError:
        result = _REFUSED
    except Exception as exc:  # what this looks for: any other exception is a failure
        shown = payload[:40] if isinstance(payload, bytes) else type(payload).__name__
        tally.failures.append(f"{kind}: {type(exc).__name__}: {exc} ({shown!r})")
        result = None
    return result, time.perf_counter() - started


ON_BYTES = {
    "truncated": truncated,
    "bit_flips": bit_flips,
    "huge_length": huge_length,
    "random_bytes": random_bytes,
}
ON_TREE = {
    "wrong_type": wrong_type,
    "non_finite": non_finite,
    "extra_field": extra_field,
    "missing_field": missing_field,
}


def mutator(valid: bytes, others: Sequence[bytes], cdr: bool = False) -> Mutator:
    """Mutations of ``valid`` (a msgpack payload, or with ``cdr`` a CDR one, which has no tree
    to change), or one of ``others`` (valid payloads of the other topics)."""
    on_bytes = {**ON_BYTES, "huge_length": cdr_huge_length} if cdr else ON_BYTES
    tree = None if cdr else msgpack.unpackb(valid, raw=False)
    kinds = CDR_KINDS if cdr else KINDS

    def mutate(rng: random.Random) -> tuple[str, bytes]:
        kind = rng.choice(kinds)
        if kind == "other_topic":
            return kind, rng.choice(others)
        if kind in on_bytes:
            return kind, on_bytes[kind](valid, rng)
        return kind, ON_TREE[kind](tree, rng)

    return mutate


def fuzz_all(count: int, seed: int, cdr: bool = True) -> dict[str, Tally]:
    """Every topic's msgpack decoder (``msgpack/NAME``) and, with ``cdr``, the CDR decoder of
    each robot topic's type (``cdr/NAME``), ``count`` payloads each."""
    samples = sample_messages(load_robot())
    payloads = {name: message.encode() for name, message in samples.items()}
    for name, payload in payloads.items():
        TOPICS[name].decode(payload)  # the starting points are valid
    tallies = {}
    for i, (name, payload) in enumerate(sorted(payloads.items())):
        others = [p for n, p in payloads.items() if n != name]
        mutate = mutator(payload, others)
        tallies[f"msgpack/{name}"] = fuzz_decoder(TOPICS[name].decode, mutate, count, seed + i)
    if cdr:
        tallies.update(fuzz_cdr(samples, count, seed))
    return tallies


def fuzz_cdr(samples: dict[str, Message], count: int, seed: int) -> dict[str, Tally]:
    from common import ros2  # rosbags: only here
    from common.ros2_wire import ROBOT_TOPICS

    robot_types = {t.name: t.message_type for t in ROBOT_TOPICS}
    valid = {name: ros2.serialize(samples[name]) for name in robot_types}
    tallies = {}
    for i, name in enumerate(sorted(robot_types)):
        others = [p for n, p in valid.items() if n != name]

        def decode(data: bytes, name: str = name) -> Message:
            return ros2.deserialize(data, robot_types[name])

        def downstream(message: Message, name: str = name) -> Message:
            """What the gateway does next: publish it as ours, for our decoder downstream."""
            return TOPICS[name].decode(message.encode())

        mutate = mutator(valid[name], others, cdr=True)
        tallies[f"cdr/{name}"] = fuzz_decoder(decode, mutate, count, seed + 1000 + i, downstream)
    return tallies


def malformed_payloads(
    topic: str, count: int, seed: int, payloads: dict[str, bytes]
) -> list[bytes]:
    """``count`` mutations of ``topic``'s valid payload in ``payloads`` (every topic's) that its
    decoder refuses: malformed, so none can act (a mutated cmd_vel that still decodes would
    drive the robot)."""
    mutate = mutator(payloads[topic], [p for n, p in payloads.items() if n != topic])
    rng, found = random.Random(seed), []
    while len(found) < count:
        _, payload = mutate(rng)
        try:
            TOPICS[topic].decode(payload)
        except MessageError:
            found.append(payload)
    return found


def fuzz_live(
    session: zenoh.Session, namespace: str, per_key: int, seed: int, rate_hz: float
) -> dict[str, int]:
    """``per_key`` malformed payloads on every key that the live services of ``namespace``
    subscribe to (their info says which), interleaved, ``rate_hz`` payloads a second in all;
    the count sent per key."""
    infos = query_infos(session, namespace, LIVE_QUERY_TIMEOUT_S)
    keys = sorted({key for info in infos.values() for key in info["subscribes"]})
    if not keys:
        raise RuntimeError(f"no live service subscribes to anything in {namespace}")
    payloads = {name: m.encode() for name, m in sample_messages(load_robot()).items()}
    batches = {
        key: malformed_payloads(topic_for_key(key, namespace).name, per_key, seed + i, payloads)
        for i, key in enumerate(keys)
    }
    publishers = {key: session.declare_publisher(key) for key in keys}
    period_s, next_s = 1.0 / rate_hz, time.monotonic()
    for i in range(per_key):
        for key in keys:
            publishers[key].put(batches[key][i])
            next_s += period_s
            time.sleep(max(0.0, next_s - time.monotonic()))
    for publisher in publishers.values():
        publisher.undeclare()
    return {key: per_key for key in keys}


def table(tallies: dict[str, Tally]) -> str:
    rows = [
        f"{'decoder':<24} {'payloads':>9} {'decoded':>8} {'refused':>8} {'failed':>7} "
        f"{'slowest ms':>10} {'alloc/limit':>11}"
    ]
    for name, t in tallies.items():
        rows.append(
            f"{name:<24} {t.total:>9} {t.decoded:>8} {t.refused:>8} {len(t.failures):>7} "
            f"{t.slowest_s * 1e3:>10.2f} {t.worst_alloc_ratio:>11.2f}"
        )
    total = sum(t.total for t in tallies.values())
    failed = sum(len(t.failures) for t in tallies.values())
    rows.append(f"{len(tallies)} decoders, {total} payloads, {failed} failures")
    return "\n".join(rows)


def main(argv: Sequence[str], command: str = "fuzz") -> int:
    p = argparse.ArgumentParser(
        prog=f"reactive-nav {command}",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--count", type=int, default=100_000, help="payloads per decoder")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--no-cdr", dest="cdr", action="store_false", help="msgpack decoders only")
    p.add_argument(
        "--live",
        action="store_true",
        help="send malformed payloads to a running pipeline instead (--per-key on each key "
        "its services subscribe to; the connection flags say where)",
    )
    p.add_argument("--per-key", type=int, default=10_000, help="with --live")
    p.add_argument("--rate", type=float, default=LIVE_RATE_HZ, help="with --live: a second")
    p.add_argument("--namespace", default=DEFAULT_NAMESPACE, help="with --live")
    add_connection_args(p)
    # a client, as `list` and `pub`: a peer that has just joined may not yet reach every
    # queryable, and its info query then finds some services only (it fuzzed one's keys)
    p.set_defaults(mode="client")
    args = p.parse_args(argv)
    if args.count < 1 or args.per_key < 1 or args.rate <= 0:
        p.error("--count, --per-key and --rate: expected positive numbers")
    if args.live:
        with zenoh.open(zenoh_config(args)) as session:
            sent = fuzz_live(session, args.namespace, args.per_key, args.seed, args.rate)
        for key, n in sent.items():
            print(f"{key}: {n} malformed payloads")
        return 0
    started = time.monotonic()
    tallies = fuzz_all(args.count, args.seed, args.cdr)
    print(table(tallies))
    print(f"{time.monotonic() - started:.0f} s, seed {args.seed}")
    failures = [f"{name}: {f}" for name, t in tallies.items() for f in t.failures]
    for failure in failures[:SHOWN_FAILURES]:
        print(failure, file=sys.stderr)
    return 1 if failures else 0
