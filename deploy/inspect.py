"""``reactive-nav list | topics | echo KEY | hz KEY | pub KEY VALUE``: look at a running
pipeline, and poke it, from this machine or from another one on the network, in the manner of
``ros2 node list``, ``ros2 topic list -t``, ``ros2 topic echo``, ``ros2 topic hz`` and
``ros2 topic pub``.

- ``list``: the live services of a namespace (their liveliness tokens, ``NS/alive/*``) and what
  each one's info queryable (``NS/node/NAME/info``) says: pid, host, clock mode, profile, the
  keys it publishes and subscribes, and its dropped-payload counts.
- ``echo KEY``: each message of a key, decoded with the key's message type and printed as
  YAML-ish fields (those of its class in :mod:`common.messages`), large arrays summarised and
  binary data (image pixels) shown by its size. A malformed payload is one ``# error:`` line
  and the echo goes on; ``--count N`` counts valid messages only; ``--raw`` prints the msgpack
  map exactly as sent, undecoded.
- ``hz KEY``: the key's message rate and the spread of its period over a sliding window, from
  arrival times taken in the subscriber callback; every sample counts, valid or not.
- ``topics``: every key of the design with its message type and nominal rate (no network).
- ``pub KEY VALUE``: publish a message of the key's type, VALUE a JSON object of its fields
  (``'{"linear": {"x": 0.2}}'``; the fields left out keep their defaults, the header is
  stamped with the latest ``NS/clock`` when one comes within a second), ``--rate HZ`` times a
  second until Ctrl-C or ``--count N``. The message is validated as a subscriber would.

``echo`` and ``hz`` take a Zenoh key expression with wildcards too (``'viz/*'``, ``'**'``):
relative to the namespace unless it starts with it; each sample is decoded by the topic its key
ends in, and ``hz`` reports each key apart.

Every command takes the connection flags of the services (``--connect``, ``--mode``, ``--config``
...), but joins as a *client* by default, unlike a service: a tool should not become a peer
that the pipeline's traffic is routed through. With neither ``--connect`` nor ``--config`` it
connects to a router on this machine's default Zenoh port, ``tcp/127.0.0.1:7447``; from a
laptop, ``--connect tcp/ROBOT:7447``.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import json
import logging
import math
import queue
import sys
import threading
import time
from collections import deque
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from typing import Any

import msgpack
import numpy as np
import zenoh

from common.messages import NS_PER_S, MessageError
from common.node import add_connection_args, configure_logging, query_infos, zenoh_config
from common.topics import (
    DEFAULT_NAMESPACE,
    TOPICS,
    Topic,
    check_namespace,
    liveliness_key,
    topic_for_key,
)

log = logging.getLogger(__name__)

DEFAULT_MODE = "client"
DEFAULT_ROUTER = "tcp/127.0.0.1:7447"  # Zenoh's default router port, on this machine
QUERY_TIMEOUT_S = 2.0  # liveliness and info queries: a live service answers in milliseconds
POLL_S = 0.2  # how often a blocked command looks up to notice Ctrl-C
SUMMARY_OVER = 16  # arrays with more values than this are summarised unless --full
PREVIEW_VALUES = 5  # values a summarised array shows
HZ_PRINT_PERIOD_S = 1.0
HZ_DEFAULT_WINDOW = 10_000  # messages, as ros2 topic hz
PUB_DEFAULT_RATE_HZ = 1.0  # as ros2 topic pub
CLOCK_WAIT_S = 1.0  # pub: how long to wait for a sim clock to stamp with
EXIT_USAGE = 2
KEY_HELP = (
    "a topic's short name (scan), its key under the namespace (scan_raw) "
    "or a full key (tiago/scan_raw)"
)


# --- flags and the session --------------------------------------------------------------------


def build_parser(command: str) -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog=f"reactive-nav {command}",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--namespace", "-n", default=DEFAULT_NAMESPACE)
    parser.add_argument("--log-level", default="WARNING")
    if command == "list":
        parser.add_argument("--json", action="store_true", help="print one JSON object")
    elif command != "topics":
        wildcards = "" if command == "pub" else "; or a key expression with * or **"
        parser.add_argument("key", metavar="KEY", help=KEY_HELP + wildcards)
    if command == "pub":
        parser.add_argument(
            "value",
            metavar="VALUE",
            help='the message\'s fields as JSON: \'{"linear": {"x": 0.2}}\'',
        )
        parser.add_argument(
            "--rate",
            type=_positive_float,
            default=PUB_DEFAULT_RATE_HZ,
            metavar="HZ",
            help=f"messages a second (default {PUB_DEFAULT_RATE_HZ:g}, as ros2 topic pub)",
        )
        parser.add_argument("--count", type=_positive_int, metavar="N", help="exit after N")
        parser.add_argument("--once", dest="count", action="store_const", const=1)
    if command == "echo":
        parser.add_argument("--count", type=_positive_int, metavar="N", help="exit after N")
        parser.add_argument(
            "--raw", action="store_true", help="print the msgpack map as sent, not decoded"
        )
        parser.add_argument("--full", action="store_true", help="print every array value")
    if command == "hz":
        parser.add_argument(
            "--window",
            type=_positive_int,
            default=HZ_DEFAULT_WINDOW,
            metavar="N",
            help=f"messages the statistics are taken over (default {HZ_DEFAULT_WINDOW})",
        )
        parser.add_argument(
            "--duration",
            type=float,
            metavar="S",
            help="exit after S seconds with a summary; status 1 if no message arrived",
        )
    add_connection_args(parser)
    parser.set_defaults(mode=DEFAULT_MODE)
    return parser


def _positive_float(text: str) -> float:
    value = float(text)
    if not value > 0:
        raise argparse.ArgumentTypeError(f"expected a positive number, got {text}")
    return value


def _positive_int(text: str) -> int:
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text}")
    return value


def session_config(args: argparse.Namespace) -> zenoh.Config:
    """The Zenoh config of the flags; a client with no endpoint joins the local router."""
    if args.mode == "client" and not (args.connect or args.config or args.multicast_scouting):
        return zenoh_config(argparse.Namespace(**{**vars(args), "connect": [DEFAULT_ROUTER]}))
    return zenoh_config(args)


# --- keys -------------------------------------------------------------------------------------


def resolve_key(spec: str, namespace: str) -> tuple[str, Topic]:
    """The key and topic ``spec`` names: a topic's short name (``scan``), its key under
    ``namespace`` (``scan_raw`` or ``/scan_raw``, as ROS spells it) or a full key
    (``tiago/scan_raw``). A full key of another namespace (``robot2/scan_raw``) is taken as
    written. KeyError lists the known topics."""
    if spec in TOPICS:
        return TOPICS[spec].key(namespace), TOPICS[spec]
    suffix = spec.lstrip("/")
    for topic in TOPICS.values():
        if suffix == topic.suffix:
            return topic.key(namespace), topic
    try:
        return spec, topic_for_key(spec, namespace)
    except KeyError:
        pass
    for topic in sorted(TOPICS.values(), key=lambda t: -len(t.suffix)):
        other_namespace = suffix.removesuffix("/" + topic.suffix)
        if other_namespace != suffix and _is_namespace(other_namespace):
            return suffix, topic
    raise KeyError(unknown_key_message(spec, namespace))


def is_wildcard(spec: str) -> bool:
    return "*" in spec


def resolve_expression(spec: str, namespace: str) -> str:
    """A key expression with wildcards, under ``namespace`` unless it already starts with it
    (or with a wildcard)."""
    expr = spec.lstrip("/")
    if expr.startswith(("*", namespace + "/")):
        return expr
    return f"{namespace}/{expr}"


def topic_of_key(key: str) -> Topic | None:
    """The topic a concrete key belongs to, whatever its namespace: the longest suffix that
    matches (None for a key of no topic, a liveliness token say)."""
    for topic in sorted(TOPICS.values(), key=lambda t: -len(t.suffix)):
        if key == topic.suffix or key.endswith("/" + topic.suffix):
            return topic
    return None


def _is_namespace(text: str) -> bool:
    try:
        check_namespace(text)
    except ValueError:
        return False
    return True


def topics_table(namespace: str) -> str:
    """Every key of the design: its short name, key, message type and nominal rate."""
    rows = [(t.name, t.key(namespace), t.type.__name__, t.rate) for t in TOPICS.values()]
    return table(("NAME", "KEY", "TYPE", "RATE"), rows)


def unknown_key_message(spec: str, namespace: str) -> str:
    known = topics_table(namespace).replace("\n", "\n  ")
    return f"unknown key {spec!r}; the known topics are:\n  {known}"


# --- text -------------------------------------------------------------------------------------


def table(headers: Sequence[str], rows: Iterable[Sequence[str]]) -> str:
    """Rows in left-aligned columns under ``headers``."""
    lines = [list(headers), *(list(map(str, row)) for row in rows)]
    widths = [max(len(line[i]) for line in lines) for i in range(len(headers))]
    return "\n".join(
        "  ".join(cell.ljust(w) for cell, w in zip(line, widths, strict=True)).rstrip()
        for line in lines
    )


def format_fields(obj: Any, full: bool = False, indent: int = 0) -> list[str]:
    """YAML-ish lines of a message (a dataclass) or a raw msgpack map, as ``ros2 topic echo``
    prints them: nested messages indented, lists of messages as ``-`` items, large arrays
    summarised unless ``full``, binary data as its size."""
    pad = " " * indent
    lines = []
    for name, value in _items(obj):
        if _is_map(value) and _items(value):
            lines.append(f"{pad}{name}:")
            lines += format_fields(value, full, indent + 2)
        elif isinstance(value, list | tuple) and value and all(map(_is_map, value)):
            lines.append(f"{pad}{name}:")
            for item in value:
                item_lines = format_fields(item, full, indent + 2) or [f"{pad}  {{}}"]
                item_lines[0] = f"{pad}- {item_lines[0][indent + 2 :]}"
                lines += item_lines
        else:
            lines.append(f"{pad}{name}: {format_value(value, full)}")
    return lines


def _is_map(value: Any) -> bool:
    return isinstance(value, dict) or (
        dataclasses.is_dataclass(value) and not isinstance(value, type)
    )


def _items(obj: Any) -> list[tuple[str, Any]]:
    if isinstance(obj, dict):
        return [(str(k), v) for k, v in obj.items()]
    return [(f.name, getattr(obj, f.name)) for f in dataclasses.fields(obj)]


def format_value(value: Any, full: bool = False) -> str:
    """One field's value on one line."""
    if value is None:
        return "null"
    if isinstance(value, bool | np.bool_):
        return "true" if value else "false"
    if isinstance(value, bytes | bytearray | memoryview):
        return f"<{len(value)} bytes>"
    if isinstance(value, str):
        return _format_str(value)
    if isinstance(value, np.ndarray | list | tuple):
        return format_array(value, full)
    if isinstance(value, dict):
        return "{}"
    return _format_number(value)


def _format_str(text: str) -> str:
    plain = text and text == text.strip() and not any(c in text for c in ":#'\"[]{},\n")
    return text if plain else json.dumps(text)


def _format_number(value: Any) -> str:
    if isinstance(value, np.number):
        return str(value)  # the shortest repr of its own precision: 0.512 for a float32
    return repr(value)


def format_array(values: np.ndarray | list | tuple, full: bool = False) -> str:
    """An array inline, or, over :data:`SUMMARY_OVER` values and not ``full``, its first values
    and a comment with its size, finite min and max, and NaN and inf counts."""
    if not isinstance(values, np.ndarray) and not all(map(_is_number, values)):
        return "[" + ", ".join(format_value(v, full) for v in values) + "]"
    array = np.asarray(values)
    if full or array.size <= SUMMARY_OVER:
        return _inline(array)
    shown = _inline(array[: _rows_to_preview(array)]).removesuffix("]") + ", ...]"
    return f"{shown}  # {_array_stats(array)}"


def _is_number(value: Any) -> bool:
    return isinstance(value, int | float | np.number) and not isinstance(value, bool)


def _rows_to_preview(array: np.ndarray) -> int:
    per_row = max(1, array.size // max(1, len(array)))
    return max(1, PREVIEW_VALUES // per_row)


def _inline(array: np.ndarray) -> str:
    if array.ndim > 1:
        return "[" + ", ".join(_inline(row) for row in array) + "]"
    return "[" + ", ".join(_format_number(v) for v in array) + "]"


def _array_stats(array: np.ndarray) -> str:
    shape = "×".join(map(str, array.shape))
    flat = array.reshape(-1)
    if not np.issubdtype(flat.dtype, np.floating):
        return f"{shape} values, min {flat.min()}, max {flat.max()}"
    finite = flat[np.isfinite(flat)]
    span = (
        f"min {_format_number(finite.min())}, max {_format_number(finite.max())}"
        if finite.size
        else "no finite value"
    )
    nan, inf = int(np.isnan(flat).sum()), int(np.isinf(flat).sum())
    return f"{shape} values, {span}, {nan} NaN, {inf} inf"


# --- list -------------------------------------------------------------------------------------


@dataclass
class ServiceInfo:
    """One service: whether it holds its liveliness token, and its info reply (None: none)."""

    name: str
    alive: bool
    info: dict[str, Any] | None

    def as_json(self) -> dict[str, Any]:
        return {"name": self.name, "alive": self.alive, "info": self.info}


def live_services(session: zenoh.Session, namespace: str) -> list[ServiceInfo]:
    """The services holding a token in ``namespace``, and any other that answers an info
    query, with their info replies; by name."""
    prefix = liveliness_key(namespace, "")
    alive = {
        str(reply.ok.key_expr).removeprefix(prefix)
        for reply in session.liveliness().get(
            liveliness_key(namespace, "*"), timeout=QUERY_TIMEOUT_S
        )
        if reply.ok is not None
    }
    infos = query_infos(session, namespace, QUERY_TIMEOUT_S)
    names = sorted(alive | set(infos))
    return [ServiceInfo(n, n in alive, infos.get(n)) for n in names]


def format_services(namespace: str, services: Sequence[ServiceInfo]) -> str:
    """A table of the services, then the keys each one publishes and subscribes."""
    if not services:
        return f"no live service in namespace {namespace}"
    alive = sum(s.alive for s in services)
    rows = [_service_row(s) for s in services]
    parts = [
        f"namespace {namespace}: {alive} live service{'s' if alive != 1 else ''}",
        table(("SERVICE", "PID", "HOST", "CLOCK", "PROFILE", "DROPPED"), rows),
    ]
    parts += [_service_keys(s) for s in services]
    return "\n\n".join(parts)


def _service_row(service: ServiceInfo) -> list[str]:
    name = service.name if service.alive else f"{service.name} (no token)"
    info = service.info
    if info is None:
        return [name, "-", "-", "-", "-", "no info reply"]
    dropped = sum(info.get("dropped", {}).values())
    return [
        name,
        str(info.get("pid", "-")),
        str(info.get("host", "-")),
        str(info.get("clock", "-")),
        str(info.get("profile", "-")),
        str(dropped),
    ]


def _service_keys(service: ServiceInfo) -> str:
    info = service.info or {}
    lines = [service.name]
    for label in ("publishes", "subscribes"):
        lines += _labelled(label, info.get(label, []))
    dropped = info.get("dropped", {})
    lines += _labelled("dropped", [f"{key}  {n}" for key, n in sorted(dropped.items()) if n])
    return "\n".join(lines)


def _labelled(label: str, values: Sequence[str]) -> list[str]:
    width = len("subscribes")
    return [f"  {label if i == 0 else '':<{width}}  {value}" for i, value in enumerate(values)]


def run_list(session: zenoh.Session, args: argparse.Namespace) -> int:
    services = live_services(session, args.namespace)
    if args.json:
        document = {"namespace": args.namespace, "services": [s.as_json() for s in services]}
        print(json.dumps(document, indent=2))
    else:
        print(format_services(args.namespace, services))
    return 0 if services else 1


# --- echo -------------------------------------------------------------------------------------


def render(payload: bytes, key: str, topic: Topic, raw: bool, full: bool) -> tuple[bool, str]:
    """One payload as ``echo`` prints it, and whether it was a valid message. A malformed one
    is a one-line YAML comment naming the key and what is wrong."""
    try:
        lines = format_raw(payload, full) if raw else format_fields(topic.decode(payload), full)
    except MessageError as exc:
        reason = " ".join(str(exc).split())
        return False, f"# error: malformed payload on {key} ({len(payload)} bytes): {reason}"
    return True, "\n".join([*lines, "---"])


def format_raw(payload: bytes, full: bool) -> list[str]:
    """The msgpack map as it travelled, without the topic's decoding or validation."""
    try:
        data = msgpack.unpackb(payload, raw=False, strict_map_key=False)
    except Exception as exc:  # msgpack raises several unrelated types on bad input
        raise MessageError("msgpack", "", f"not a msgpack payload ({exc})") from exc
    return format_fields(data, full) if isinstance(data, dict) else [format_value(data, full)]


def run_echo(
    session: zenoh.Session, args: argparse.Namespace, key: str, topic: Topic | None
) -> int:
    """Print each payload of ``key`` as it comes (decoded on this thread, not Zenoh's), until
    ``--count`` valid messages or Ctrl-C. ``topic`` None: ``key`` is a key expression with
    wildcards, each sample decoded by its own key's topic under a ``# KEY`` line."""
    payloads: queue.SimpleQueue[tuple[str, bytes]] = queue.SimpleQueue()
    subscriber = session.declare_subscriber(
        key, lambda s: payloads.put((str(s.key_expr), s.payload.to_bytes()))
    )
    log.info("echoing %s (%s)", key, topic.type.__name__ if topic else "by key")
    shown = 0
    try:
        while args.count is None or shown < args.count:
            try:
                sample_key, payload = payloads.get(timeout=POLL_S)
            except queue.Empty:
                continue
            sample_topic = topic or topic_of_key(sample_key)
            if sample_topic is None:
                print(f"# {sample_key}: no topic's key ({len(payload)} bytes)", flush=True)
                continue
            valid, text = render(payload, sample_key, sample_topic, args.raw, args.full)
            print(text if topic else f"# {sample_key}\n{text}", flush=True)
            shown += valid
    except KeyboardInterrupt:
        pass
    finally:
        subscriber.undeclare()
    return 0


# --- hz ---------------------------------------------------------------------------------------


@dataclass(frozen=True)
class PeriodStats:
    """Periods between arrivals (s): their count, mean, min, max and standard deviation."""

    count: int
    mean: float
    min: float
    max: float
    std: float

    @property
    def rate_hz(self) -> float:
        return 1.0 / self.mean if self.mean > 0 else math.inf


@dataclass
class RunningStats:
    """Count, mean, min, max and standard deviation of a stream of numbers (Welford)."""

    count: int = 0
    mean: float = 0.0
    min: float = math.inf
    max: float = -math.inf
    _m2: float = 0.0

    def add(self, x: float) -> None:
        self.count += 1
        delta = x - self.mean
        self.mean += delta / self.count
        self._m2 += delta * (x - self.mean)
        self.min, self.max = min(self.min, x), max(self.max, x)

    @property
    def std(self) -> float:
        return math.sqrt(self._m2 / self.count) if self.count else math.nan


class Arrivals:
    """Arrival times (monotonic s) of one key's messages: a sliding window of the latest
    ``window`` periods, and the statistics of every period since the first arrival. ``add``
    runs on Zenoh's thread, the rest on the command's."""

    def __init__(self, window: int) -> None:
        self.count = 0
        self._times: deque[float] = deque(maxlen=window + 1)
        self._all = RunningStats()
        self._lock = threading.Lock()

    def add(self, t: float) -> None:
        with self._lock:
            if self._times:
                self._all.add(t - self._times[-1])
            self._times.append(t)
            self.count += 1

    def windowed(self) -> PeriodStats | None:
        """The statistics of the periods in the window; None under two arrivals."""
        with self._lock:
            periods = np.diff(np.array(self._times))
        if periods.size == 0:
            return None
        return PeriodStats(
            periods.size,
            float(periods.mean()),
            float(periods.min()),
            float(periods.max()),
            float(periods.std()),
        )

    def overall(self) -> PeriodStats | None:
        """The statistics of every period since the first arrival; None under two arrivals."""
        with self._lock:
            s = dataclasses.replace(self._all)
        if s.count == 0:
            return None
        return PeriodStats(s.count, s.mean, s.min, s.max, s.std)


def format_rate(stats: PeriodStats) -> str:
    return (
        f"average rate: {stats.rate_hz:.3f} Hz  min: {stats.min:.4f} s  max: {stats.max:.4f} s"
        f"  std dev: {stats.std:.5f} s  window: {stats.count + 1}"
    )


def format_summary(key: str, arrivals: Arrivals, duration_s: float) -> str:
    stats = arrivals.overall()
    if stats is None:
        plural = "" if arrivals.count == 1 else "s"
        return f"summary: {arrivals.count} message{plural} on {key} in {duration_s:.1f} s"
    return (
        f"summary: {arrivals.count} messages on {key} in {duration_s:.1f} s: "
        f"average rate {stats.rate_hz:.3f} Hz, period min {stats.min:.4f} s, "
        f"max {stats.max:.4f} s, std dev {stats.std:.5f} s"
    )


def run_hz(session: zenoh.Session, args: argparse.Namespace, key: str, topic: Topic | None) -> int:
    """Print the rate about once a second; with ``--duration``, stop then and summarise.
    Counts every sample of the key, valid or not: the rate of what travels. ``topic`` None:
    ``key`` is a key expression, and each key it matches is reported apart."""
    arrivals: dict[str, Arrivals] = {}
    lock = threading.Lock()

    def on_sample(sample: zenoh.Sample) -> None:
        now = time.monotonic()
        with lock:
            per_key = arrivals.setdefault(str(sample.key_expr), Arrivals(args.window))
        per_key.add(now)

    subscriber = session.declare_subscriber(key, on_sample)
    start = time.monotonic()
    deadline = math.inf if args.duration is None else start + args.duration
    seen: dict[str, int] = {}
    try:
        while (now := time.monotonic()) < deadline:
            time.sleep(max(0.0, min(HZ_PRINT_PERIOD_S, deadline - now)))
            if time.monotonic() >= deadline:
                break
            with lock:
                keys = sorted(arrivals.items())
            if not keys:
                print("no new messages", flush=True)
            for sample_key, per_key in keys:
                prefix = "" if topic else f"{sample_key}: "
                seen[sample_key] = _print_rate(per_key, seen.get(sample_key, 0), prefix)
    except KeyboardInterrupt:
        pass
    finally:
        subscriber.undeclare()
    elapsed = time.monotonic() - start
    with lock:
        keys = sorted(arrivals.items())
    for sample_key, per_key in keys or [(key, Arrivals(args.window))]:
        print(format_summary(sample_key, per_key, elapsed), flush=True)
    return 0 if any(a.count for _, a in keys) else 1


def _print_rate(arrivals: Arrivals, seen: int, prefix: str = "") -> int:
    """Print the window's statistics, or that nothing new came; the count printed for."""
    count = arrivals.count
    stats = arrivals.windowed()
    if count == seen or stats is None:
        print(f"{prefix}no new messages", flush=True)
    else:
        print(prefix + format_rate(stats), flush=True)
    return count


# --- pub --------------------------------------------------------------------------------------


def message_fields(text: str, topic: Topic) -> dict[str, Any]:
    """The payload map of a message of ``topic``: its type's defaults with the JSON object
    ``text``'s fields laid over them; ValueError names an unknown field."""
    try:
        given = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ValueError(f"VALUE: not a JSON object ({exc})") from None
    if not isinstance(given, dict):
        raise ValueError(f"VALUE: expected a JSON object of fields, got {text!r}")
    return _laid_over(topic.type().to_dict(), given, topic.type.__name__)


def _laid_over(defaults: dict[str, Any], given: dict[str, Any], where: str) -> dict[str, Any]:
    out = dict(defaults)
    for name, value in given.items():
        if name not in defaults:
            known = ", ".join(defaults)
            raise ValueError(f"VALUE: {where} has no field {name!r} (its fields: {known})")
        if isinstance(defaults[name], dict) and isinstance(value, dict):
            value = _laid_over(defaults[name], value, f"{where}.{name}")
        out[name] = value
    return out


def checked_fields(text: str, topic: Topic) -> dict[str, Any]:
    """:func:`message_fields`, refused (ValueError) unless the key's decoder takes them."""
    fields = message_fields(text, topic)
    try:
        topic.decode(msgpack.packb(fields, use_bin_type=True))
    except MessageError as exc:
        raise ValueError(f"VALUE: not a valid {topic.type.__name__}: {exc}") from None
    return fields


def stamped(fields: dict[str, Any], clock_ns: int | None) -> dict[str, Any]:
    """``fields`` with its header (if any) stamped at ``clock_ns`` (sim time)."""
    if "header" not in fields or clock_ns is None:
        return fields
    stamp = {"sec": clock_ns // NS_PER_S, "nanosec": clock_ns % NS_PER_S}
    return {**fields, "header": {**fields["header"], "stamp": stamp}}


def run_pub(session: zenoh.Session, args: argparse.Namespace, key: str, topic: Topic) -> int:
    """Publish VALUE on ``key`` ``--rate`` times a second until ``--count`` or Ctrl-C, each
    validated by the key's decoder before (:func:`checked_fields`) and stamped with the latest
    sim clock heard."""
    fields = args.fields
    clock_ns: list[int] = []
    heard = threading.Event()

    def on_clock(sample: zenoh.Sample) -> None:
        with contextlib.suppress(MessageError):
            clock_ns[:] = [TOPICS["clock"].decode(sample.payload.to_bytes()).ns]
            heard.set()

    clock_sub = session.declare_subscriber(TOPICS["clock"].key(args.namespace), on_clock)
    heard.wait(CLOCK_WAIT_S)
    publisher = session.declare_publisher(key, congestion_control=zenoh.CongestionControl.BLOCK)
    period = 1.0 / args.rate
    sent, due = 0, time.monotonic()
    try:
        while args.count is None or sent < args.count:
            message = topic.decode(
                msgpack.packb(stamped(fields, clock_ns[0] if clock_ns else None), use_bin_type=True)
            )
            publisher.put(message.encode())
            sent += 1
            print(f"publishing #{sent} on {key}", flush=True)
            due += period
            time.sleep(max(0.0, due - time.monotonic()))
    except KeyboardInterrupt:
        pass
    finally:
        publisher.undeclare()
        clock_sub.undeclare()
    return 0


# --- main -------------------------------------------------------------------------------------

KeyCommand = Callable[[zenoh.Session, argparse.Namespace, str, Topic | None], int]
KEY_COMMANDS: dict[str, KeyCommand] = {"echo": run_echo, "hz": run_hz, "pub": run_pub}


def main(argv: Sequence[str], command: str = "list") -> int:
    parser = build_parser(command)
    args = parser.parse_args(list(argv))
    configure_logging(args.log_level, command)
    if command == "topics":
        print(topics_table(args.namespace))
        return 0
    try:
        check_namespace(args.namespace)
        if command == "list":
            key, topic = "", None
        elif is_wildcard(args.key) and command != "pub":
            key, topic = resolve_expression(args.key, args.namespace), None
        else:
            key, topic = resolve_key(args.key, args.namespace)
        if command == "pub":
            args.fields = checked_fields(args.value, topic)
        conf = session_config(args)
    except (KeyError, ValueError) as exc:
        print(f"reactive-nav {command}: {exc.args[0]}", file=sys.stderr)
        return EXIT_USAGE
    try:
        session = zenoh.open(conf)
    except zenoh.ZError as exc:
        print(
            f"reactive-nav {command}: cannot join the Zenoh network ({exc}); is a router "
            "running there? (--connect tcp/HOST:7447)",
            file=sys.stderr,
        )
        return EXIT_USAGE
    with session:
        if command == "list":
            return run_list(session, args)
        return KEY_COMMANDS[command](session, args, key, topic)
