"""The node runtime every service uses: a Zenoh session from command-line flags, typed publish
and subscribe, lockstep or realtime triggering, liveliness, and a clean shutdown.

Threading: Zenoh delivers samples on its own threads. A node decodes there (cheap), then queues
the handler call for its one dispatch thread, so a service's state is touched by one thread only
and needs no locks. A payload that does not decode is dropped, counted and logged once per burst.

Errors: a handler that raises ``ValueError``, ``KeyError`` or ``IndexError`` met a message that
lacks what it needs (a JointState without the head's joint): malformed, dropped like a payload
that does not decode. Any other error of a handler, and any error of a trigger's computation
whatever fired it (a topic, a timer, the clock, the lockstep gate), is a *failure*: logged with
its traceback once per burst, counted per trigger in ``info()["failed"]``, and the trigger's
``fallback`` (a safe output) runs for that tick instead; the node goes on.

Episodes: a sim that restarts (``up`` restarts it when it dies) counts from 0 again. A clock
that does not move forward is a new episode: the node resets its lockstep gates and its time
and calls each hook registered with :meth:`Node.on_new_episode`, where a service resets what
it latched (arrival, a spiral's d(0), a tracked tag).

A service is ``build(node, params, args)``: it declares handlers with :meth:`Node.on`, outputs
with :meth:`Node.publisher` and its computation with :meth:`Node.trigger`; :func:`run_service`
parses the flags, loads the parameters and spins until SIGINT or SIGTERM. A service that drives
time itself (the sim) returns its own loop from ``build``, which calls :meth:`Node.dispatch`.
"""

from __future__ import annotations

import argparse
import ctypes
import heapq
import json
import logging
import math
import os
import queue
import signal
import socket
import sys
import threading
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

import setproctitle
import zenoh

from common import params as params_mod
from common.lockstep import Deliver, Need, Step, TickGate, When, every_tick
from common.messages import NS_PER_S, Clock, Message, MessageError
from common.topics import (
    DEFAULT_NAMESPACE,
    TOPICS,
    Topic,
    check_namespace,
    info_key,
    liveliness_key,
)

log = logging.getLogger(__name__)

CLOCK_MODES = ("realtime", "lockstep")
DROP_BURST_GAP_S = 1.0  # drops closer together than this are one burst, logged once
PARENT_POLL_S = 0.5  # how often --exit-with-parent looks for its parent
PARENT_AT_START = 0  # --exit-with-parent without a pid: whichever process is the parent at start


# --- connection flags, in the manner of zenoh-python's examples/common ------------------------


def add_connection_args(parser: argparse.ArgumentParser) -> None:
    group = parser.add_argument_group("zenoh")
    group.add_argument("--mode", choices=("peer", "client", "router"), default="peer")
    group.add_argument(
        "--connect",
        "-e",
        action="append",
        default=[],
        metavar="ENDPOINT",
        help="endpoint to connect to, e.g. tcp/192.168.1.10:7447 (repeatable)",
    )
    group.add_argument(
        "--listen",
        "-l",
        action="append",
        default=[],
        metavar="ENDPOINT",
        help="endpoint to listen on (repeatable)",
    )
    group.add_argument("--config", "-c", type=Path, metavar="FILE", help="Zenoh JSON5 config")
    group.add_argument(
        "--cfg",
        action="append",
        default=[],
        metavar="KEY:VALUE",
        help="a Zenoh config entry as JSON5, e.g. 'transport/link/tx/lease:2000'",
    )
    group.add_argument(
        "--multicast-scouting",
        action="store_true",
        help="enable multicast scouting (off by default: explicit endpoints)",
    )


def zenoh_config(args: argparse.Namespace) -> zenoh.Config:
    conf = zenoh.Config.from_file(str(args.config)) if args.config else zenoh.Config()
    conf.insert_json5("mode", json.dumps(args.mode))
    if args.connect:
        conf.insert_json5("connect/endpoints", json.dumps(args.connect))
    if args.listen:
        conf.insert_json5("listen/endpoints", json.dumps(args.listen))
    conf.insert_json5("scouting/multicast/enabled", json.dumps(bool(args.multicast_scouting)))
    for entry in args.cfg:
        key, sep, value = entry.partition(":")
        if not sep:
            raise ValueError(f"--cfg {entry!r}: expected KEY:VALUE")
        conf.insert_json5(key, value)
    return conf


def client_args(endpoint: str, **extra: Any) -> argparse.Namespace:
    """Flags for a client of the router at ``endpoint`` (used by tools and tests)."""
    return argparse.Namespace(
        mode="client",
        connect=[endpoint],
        listen=[],
        config=None,
        cfg=[],
        multicast_scouting=False,
        **extra,
    )


# --- drops and failures ------------------------------------------------------------------------


class _BurstCounter:
    """Counts events per key; logs the first of each burst and, at the next burst, how many
    more the last one had, so a fault repeated every tick logs once a burst, not every tick.
    ``first`` formats (node, key, error), ``more`` (node, count, key)."""

    def __init__(self, node_name: str, first: str, more: str, traceback: bool) -> None:
        self._node = node_name
        self._first, self._more, self._traceback = first, more, traceback
        self._lock = threading.Lock()
        self.counts: dict[str, int] = {}
        self._burst: dict[str, tuple[float, int]] = {}  # key -> (last event time, events in burst)

    def count(self, key: str, error: Exception) -> None:
        with self._lock:
            self.counts[key] = self.counts.get(key, 0) + 1
        now = time.monotonic()
        last, in_burst = self._burst.get(key, (-math.inf, 0))
        if now - last > DROP_BURST_GAP_S:
            if in_burst > 1:
                log.warning(self._more, self._node, in_burst - 1, key)
            exc_info = error if self._traceback else None
            log.warning(self._first, self._node, key, error, exc_info=exc_info)
            in_burst = 0
        self._burst[key] = (now, in_burst + 1)

    @property
    def total(self) -> int:
        return sum(self.snapshot().values())

    def snapshot(self) -> dict[str, int]:
        """The counts now (safe from another thread)."""
        with self._lock:
            return dict(self.counts)


class DropCounter(_BurstCounter):
    """Counts malformed payloads per key; logs the first of each burst and the burst's size."""

    def __init__(self, node_name: str) -> None:
        super().__init__(
            node_name,
            "%s: dropped a malformed payload on %s: %s",
            "%s: %d more malformed payloads were dropped on %s",
            traceback=False,
        )

    def drop(self, key: str, error: Exception) -> None:
        self.count(key, error)


class FailureCounter(_BurstCounter):
    """Counts computations that raised, per trigger (or handler); logs the first of each burst
    with its traceback, and the burst's size. A failure is a fault of the service, not of its
    input: it is told apart from a dropped payload in the log and in :meth:`Node.info`."""

    def __init__(self, node_name: str) -> None:
        super().__init__(
            node_name, "%s: %s failed: %s", "%s: %d more failures of %s", traceback=True
        )

    def fail(self, name: str, error: Exception) -> None:
        self.count(name, error)


class ClampCounter(_BurstCounter):
    """Counts valid commands past the robot's limits, which are clamped (as the robot's own
    controllers clamp them), per key; logs the first of each burst and the burst's size."""

    def __init__(self, node_name: str) -> None:
        super().__init__(
            node_name,
            "%s: clamped a command on %s: %s",
            "%s: %d more commands were clamped on %s",
            traceback=False,
        )

    def clamp(self, key: str, what: str) -> None:
        self.count(key, ValueError(what))


# --- publishers and the node ------------------------------------------------------------------


class Publisher:
    """Publishes messages of one topic; ``put`` encodes them."""

    def __init__(self, node: Node, topic: Topic, pub: zenoh.Publisher) -> None:
        self.topic = topic
        self._pub = pub
        self._node = node

    def put(self, msg: Message) -> None:
        if not isinstance(msg, self.topic.type):
            raise TypeError(f"{self.topic.name}: expected {self.topic.type.__name__}")
        self._pub.put(msg.encode())


@dataclass(frozen=True)
class _Trigger:
    """A stage's computation and what to publish instead when it fails (None: nothing)."""

    name: str
    fn: Callable[[], None]
    fallback: Callable[[], None] | None = None


@dataclass(order=True)
class _Timer:
    due: float
    period: float = field(compare=False)
    trigger: _Trigger = field(compare=False)


class Node:
    """One service's presence on the network: its handlers, outputs, clock and liveliness."""

    def __init__(
        self,
        name: str,
        session: zenoh.Session,
        namespace: str = DEFAULT_NAMESPACE,
        clock_mode: str = "realtime",
        info: Mapping[str, Any] | None = None,
    ) -> None:
        if clock_mode not in CLOCK_MODES:
            raise ValueError(f"clock mode {clock_mode!r}: expected one of {CLOCK_MODES}")
        self.name = name
        self.session = session
        self.namespace = check_namespace(namespace)
        self.clock_mode = clock_mode
        self.drops = DropCounter(name)
        self.failures = FailureCounter(name)
        self.clamped = ClampCounter(name)
        self.now_ns = 0  # sim time of the latest NS/clock
        self.tick_ns = 0  # the tick a trigger computes for: lockstep's tick, else now_ns
        self.clock: Clock | None = None
        self.episode = 0  # how many times the clock went back (a restarted sim)
        # The wall clock that stamps each message's arrival (a test may move it by hand), and
        # the arrival of the message being handled: its age on the wall, not on the sim clock
        # that comes through the same queue.
        self.monotonic: Callable[[], float] = time.monotonic
        self.received_s = 0.0
        self._episode_hooks: list[Callable[[], None]] = []
        self._info = dict(info or {})
        self._events: queue.SimpleQueue[Callable[[], None]] = queue.SimpleQueue()
        self._handlers: dict[str, list[Callable[[Any], None]]] = {}
        self._latest: dict[str, tuple[Message, float]] = {}  # topic -> (message, arrival)
        self._latest_lock = threading.Lock()
        self._gate: tuple[TickGate, _Trigger] | None = None  # lockstep: the one computation
        self._topic_triggers: dict[str, list[_Trigger]] = {}  # realtime: after the handlers
        self._timers: list[_Timer] = []
        self._declared: list[Any] = []
        self._publishes: list[str] = []
        self._token: zenoh.LivelinessToken | None = None
        self._busy_since: float | None = None  # when the event being dispatched began
        self._siblings: list[Node] = []
        self.on("clock", self._on_clock)

    @property
    def lockstep(self) -> bool:
        return self.clock_mode == "lockstep"

    def key(self, topic: str) -> str:
        return TOPICS[topic].key(self.namespace)

    def sibling(self, namespace: str) -> Node:
        """The same service in another namespace (the sim's robots of a ``[[robots]]`` scene):
        its own keys, handlers and clock, dispatched by this node's :meth:`dispatch` and
        counted in this node's drops, failures and clamps; its keys are in this node's
        :meth:`info`, and :meth:`close` closes it."""
        other = Node(self.name, self.session, namespace, self.clock_mode)
        other._events = self._events
        other.drops, other.failures, other.clamped = self.drops, self.failures, self.clamped
        self._siblings.append(other)
        return other

    # declarations

    def publisher(self, topic: str, *, drop_when_congested: bool = False) -> Publisher:
        """An output. Publishers block rather than drop under congestion (lockstep and commands
        must not lose messages) unless ``drop_when_congested`` (the sim's outputs in realtime)."""
        spec = TOPICS[topic]
        congestion = (
            zenoh.CongestionControl.DROP if drop_when_congested else zenoh.CongestionControl.BLOCK
        )
        pub = self.session.declare_publisher(
            spec.key(self.namespace), congestion_control=congestion, express=True
        )
        self._declared.append(pub)
        self._publishes.append(spec.key(self.namespace))
        return Publisher(self, spec, pub)

    def on(self, topic: str, handler: Callable[[Any], None], *, latest: bool = False) -> None:
        """Call ``handler(msg)`` on the dispatch thread for each valid message of ``topic``.
        With ``latest``, messages not yet handled are replaced by newer ones (realtime images);
        in lockstep nothing is replaced."""
        first = topic not in self._handlers
        self._handlers.setdefault(topic, []).append(handler)
        if first:
            self._subscribe(TOPICS[topic], latest and not self.lockstep)

    def trigger(
        self,
        fn: Callable[[], None],
        *,
        topics: Sequence[str] = (),
        period_s: float | None = None,
        when: When = every_tick,
        needs: Mapping[str, Need] | None = None,
        fallback: Callable[[], None] | None = None,
        name: str | None = None,
    ) -> None:
        """Run ``fn`` when a stage computes.

        Realtime: after the handlers of each message of ``topics``, and every ``period_s`` of
        wall time. Lockstep: once per tick at which ``when`` holds, once every input of
        ``needs`` has arrived as far as the tick needs it, with the handlers having seen no
        later message of those inputs (see :mod:`common.lockstep`); one such trigger a node.

        When ``fn`` raises, the failure is counted under ``name`` (default: ``fn``'s name) and
        ``fallback`` runs in its place for that tick (a safe output; None: publish nothing).
        """
        trigger = _Trigger(name or getattr(fn, "__name__", type(fn).__name__), fn, fallback)
        if self.lockstep:
            if self._gate is not None:
                raise ValueError(f"{self.name}: one lockstep trigger a node, not two")
            gate = TickGate(when, needs or {})
            self._gate = (gate, trigger)
            for topic in gate.inputs:
                self._subscribe_once(topic)
            return
        for topic in topics:
            self._subscribe_once(topic)
            self._topic_triggers.setdefault(topic, []).append(trigger)
        if period_s is not None:
            heapq.heappush(self._timers, _Timer(time.monotonic() + period_s, period_s, trigger))

    def _subscribe_once(self, topic: str) -> None:
        """Subscribe ``topic`` for a trigger, unless a handler already did."""
        if topic not in self._handlers:
            self.on(topic, lambda _msg: None)

    # receiving

    def _subscribe(self, spec: Topic, latest: bool) -> None:
        key = spec.key(self.namespace)

        def on_sample(sample: zenoh.Sample) -> None:
            arrived_s = self.monotonic()
            try:
                msg = spec.decode(sample.payload.to_bytes())
            except MessageError as exc:
                error = exc  # the except clause unbinds ``exc`` before the event runs
                self._events.put(lambda: self.drops.drop(key, error))
                return
            if not latest:
                self._events.put(lambda: self._dispatch(spec.name, msg, arrived_s))
                return
            with self._latest_lock:
                pending = spec.name in self._latest
                self._latest[spec.name] = (msg, arrived_s)
            if not pending:
                self._events.put(lambda: self._dispatch_latest(spec.name))

        self._declared.append(self.session.declare_subscriber(key, on_sample))

    def post(self, fn: Callable[[], None]) -> None:
        """Run ``fn`` on the dispatch thread, after what is queued (from any thread: a
        subscriber of keys that are not this system's, such as a ROS 2 robot's)."""
        self._events.put(fn)

    def deliver(self, topic: str, msg: Message) -> None:
        """Handle ``msg`` of ``topic`` at once on the calling thread, as if it had arrived now:
        for tests and replays, with the node not spinning (or from its dispatch thread)."""
        self._dispatch(topic, msg, self.monotonic())

    def _dispatch_latest(self, topic: str) -> None:
        with self._latest_lock:
            msg, arrived_s = self._latest.pop(topic)
        self._dispatch(topic, msg, arrived_s)

    def _dispatch(self, topic: str, msg: Any, arrived_s: float) -> None:
        """A message has come in: to its handlers now, or (a lockstep input) when the gate
        lets the pending tick see it."""
        if self._gate is not None and topic in self._gate[0].inputs:
            self._take(self._gate[0].arrived(topic, _stamp_ns(msg), (msg, arrived_s)))
        else:
            self._handle(topic, msg, arrived_s)

    def _handle(self, topic: str, msg: Any, arrived_s: float) -> None:
        self.received_s = arrived_s
        key = TOPICS[topic].key(self.namespace)
        for handler in self._handlers[topic]:
            try:
                handler(msg)
            except (ValueError, KeyError, IndexError) as exc:
                # A message that decodes but lacks what its handler needs (a JointState without
                # the head's joint): malformed all the same, dropped and counted.
                self.drops.drop(key, exc)
                return
            except Exception as exc:  # a handler's bug: counted, the node goes on
                self.failures.fail(key, exc)
                return
        for trigger in self._topic_triggers.get(topic, ()):
            self._run(trigger)

    def _take(self, steps: list[Step]) -> None:
        """Take the lockstep gate's steps in their order (deliveries and firings)."""
        if self._gate is None:
            return
        trigger = self._gate[1]
        for step in steps:
            if isinstance(step, Deliver):
                self._handle(step.topic, *step.message)
            else:
                self._fire(step.clock, trigger)

    def on_new_episode(self, hook: Callable[[], None]) -> None:
        """Call ``hook()`` on the dispatch thread when a new episode starts (the clock went
        back: the sim restarted), before the new clock's ticks fire: reset the service's state."""
        self._episode_hooks.append(hook)

    def _on_clock(self, clock: Clock) -> None:
        if self.clock is not None and clock.ns <= self.clock.ns:
            self._new_episode(clock)
        self.clock = clock
        self.now_ns = clock.ns
        if not self.lockstep:
            self.tick_ns = clock.ns
        if self._gate is not None:
            self._take(self._gate[0].clock(clock))

    def _new_episode(self, clock: Clock) -> None:
        log.warning(
            "%s: the clock went back from %.3f s to %.3f s (the sim restarted): a new episode",
            self.name,
            self.now_ns / NS_PER_S,
            clock.ns / NS_PER_S,
        )
        self.episode += 1
        self.now_ns = self.tick_ns = 0
        if self._gate is not None:
            self._gate[0].reset()
        for hook in self._episode_hooks:
            self._run(_Trigger(getattr(hook, "__name__", type(hook).__name__), hook))

    def _fire(self, tick: Clock, trigger: _Trigger) -> None:
        self.tick_ns = tick.ns
        self._run(trigger)

    def _run(self, trigger: _Trigger) -> None:
        """Run a computation; when it raises, count the failure and run its fallback instead,
        the same whatever fired it."""
        try:
            trigger.fn()
        except Exception as exc:  # a failed computation must not stop the node
            self.failures.fail(trigger.name, exc)
            if trigger.fallback is None:
                return
            try:
                trigger.fallback()
            except Exception as fallback_exc:
                self.failures.fail(f"{trigger.name} (fallback)", fallback_exc)

    # life

    def set_info(self, **entries: Any) -> None:
        """Add entries to what :meth:`info` answers (a service's own: the keys it uses that are
        not this system's, say)."""
        self._info.update(entries)

    def info(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "pid": os.getpid(),
            "host": socket.gethostname(),
            "namespace": self.namespace,
            "clock": self.clock_mode,
            "subscribes": sorted(
                TOPICS[t].key(n.namespace) for n in (self, *self._siblings) for t in n._handlers
            ),
            "publishes": sorted(k for n in (self, *self._siblings) for k in n._publishes),
            "dropped": self.drops.snapshot(),
            "failed": self.failures.snapshot(),
            "clamped": self.clamped.snapshot(),
            "episode": self.episode,
            # For a stall's diagnosis (common.lockstep.holdup): what the oldest pending tick
            # waits for, and how long the dispatch thread has been on its current message.
            "waiting_for": self.waiting_for(),
            "busy_s": self.busy_s(),
            **self._info,
        }

    def waiting_for(self) -> list[str]:
        """The keys of the inputs the lockstep gate's oldest pending tick waits for."""
        topics = self._gate[0].missing() if self._gate is not None else []
        return sorted(TOPICS[t].key(self.namespace) for t in topics)

    def busy_s(self) -> float:
        """How long the dispatch thread has been handling its current message (0: idle)."""
        since = self._busy_since
        return 0.0 if since is None else time.monotonic() - since

    def _reply_info(self, query: zenoh.Query) -> None:
        query.reply(info_key(self.namespace, self.name), json.dumps(self.info()))

    def announce(self) -> None:
        """Declare the info queryable and the liveliness token: the node is ready."""
        if self._token is None:
            self._declared.append(
                self.session.declare_queryable(
                    info_key(self.namespace, self.name), self._reply_info
                )
            )
            self._token = self.session.liveliness().declare_token(
                liveliness_key(self.namespace, self.name)
            )

    def spin(self, stop: threading.Event) -> None:
        """Dispatch handlers and timers until ``stop`` is set."""
        self.announce()
        while not stop.is_set():
            self.dispatch(time.monotonic() + 0.1, stop.is_set)

    def dispatch(self, until: float, done: Callable[[], bool] | None = None) -> bool:
        """Dispatch handlers and timers until the monotonic time ``until``, or until ``done()``
        holds after an event; returns whether ``done()`` held."""
        while True:
            if done is not None and done():
                return True
            now = time.monotonic()
            if now >= until:
                return False
            timeout = until - now
            if self._timers:
                timeout = min(timeout, max(0.0, self._timers[0].due - now))
            try:
                event = self._events.get(timeout=timeout)
            except queue.Empty:
                event = None
            self._busy_since = time.monotonic()
            try:
                if event is not None:
                    event()
                self._run_due_timers()
            finally:
                self._busy_since = None

    def _run_due_timers(self) -> None:
        now = time.monotonic()
        while self._timers and self._timers[0].due <= now:
            timer = heapq.heappop(self._timers)
            self._run(timer.trigger)
            # Keep the phase; after a long stall, skip the missed periods instead of bursting.
            timer.due = max(timer.due + timer.period, now)
            heapq.heappush(self._timers, timer)

    def close(self) -> None:
        for sibling in self._siblings:
            sibling.close()
        if self._token is not None:
            self._token.undeclare()
            self._token = None
        for entity in reversed(self._declared):
            entity.undeclare()
        self._declared.clear()


def query_infos(
    session: zenoh.Session, namespace: str, timeout_s: float
) -> dict[str, dict[str, Any]]:
    """Each service's info reply in ``namespace``, by name (a service that does not answer
    within ``timeout_s`` is absent)."""
    infos = {}
    for reply in session.get(info_key(namespace, "*"), timeout=timeout_s):
        if reply.ok is None:
            log.warning("an info query failed: %s", reply.err.payload.to_string())
            continue
        try:
            info = json.loads(reply.ok.payload.to_bytes())
            infos[str(info["name"])] = info
        except (ValueError, KeyError, TypeError) as exc:
            log.warning("unreadable info reply on %s: %s", reply.ok.key_expr, exc)
    return infos


def restore_defaults(state: Any) -> None:
    """Set every field of the dataclass instance ``state`` back to its default (a service's
    state at a new episode), in place: the closures that hold it keep holding it."""
    fresh = type(state)()
    for f in fields(state):
        setattr(state, f.name, getattr(fresh, f.name))


def _stamp_ns(msg: Any) -> int:
    header = getattr(msg, "header", None)
    return header.stamp.ns if header is not None else -1


# --- running a service ------------------------------------------------------------------------


def service_parser(name: str, description: str) -> argparse.ArgumentParser:
    """The flags every service takes; ``description`` (its module's docstring) is shown as it
    is written."""
    parser = argparse.ArgumentParser(
        prog=f"reactive-nav service {name}",
        description=description,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--namespace", "-n", default=DEFAULT_NAMESPACE)
    parser.add_argument("--clock", choices=CLOCK_MODES, default="realtime")
    parser.add_argument("--profile", choices=params_mod.PROFILES, default="default")
    parser.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="override a parameter (repeatable)",
    )
    parser.add_argument("--log-level", default="INFO")
    parser.add_argument(
        "--exit-with-parent",
        nargs="?",
        type=int,
        const=PARENT_AT_START,
        default=None,
        metavar="PID",
        help="stop when the launcher PID is no longer this process's parent (it died, maybe "
        "before this one started); without PID, the parent at start (supervisord)",
    )
    add_connection_args(parser)
    return parser


def add_target_arg(parser: argparse.ArgumentParser) -> None:
    """``--target FILE``: the scenario file whose ``[target]`` is the goal (common/goal.py);
    a controller reads nothing else of it."""
    parser.add_argument(
        "--target",
        required=True,
        metavar="SCENARIO",
        help="scenario file whose [target] is the goal (tag id, size, standoff)",
    )


def install_stop_handlers() -> threading.Event:
    """An event set on SIGINT or SIGTERM."""
    stop = threading.Event()

    def handle(signum: int, _frame: Any) -> None:
        log.info("received %s, stopping", signal.Signals(signum).name)
        stop.set()

    signal.signal(signal.SIGINT, handle)
    signal.signal(signal.SIGTERM, handle)
    return stop


def stop_with_parent(stop: threading.Event, parent: int = PARENT_AT_START) -> None:
    """Set ``stop`` once the launcher ``parent`` is no longer this process's parent (it died
    and this process was re-parented), so a launcher killed without its cleanup leaves no
    service running. A launcher that passes its own pid is told apart even when it died
    before this process got here: then ``stop`` is set at once. ``PARENT_AT_START``: the
    parent now (supervisord, whose pid its programs' command lines cannot name)."""
    if parent == PARENT_AT_START:
        parent = os.getppid()
    if os.getppid() != parent:
        log.warning("the launcher (pid %d) is gone already: stopping", parent)
        stop.set()
        return

    def watch() -> None:
        while not stop.wait(PARENT_POLL_S):
            if os.getppid() != parent:
                log.warning("the launcher (pid %d) is gone: stopping", parent)
                stop.set()

    threading.Thread(target=watch, name="parent-watch", daemon=True).start()


def name_process(name: str, flags: Sequence[str]) -> None:
    """Title the process ``reactive-nav-NAME FLAGS...`` (what ``ps`` and ``top`` show, so
    ``ps aux | grep reactive-nav`` finds every service, whoever started it)."""
    setproctitle.setproctitle(" ".join([f"reactive-nav-{name}", *flags]))


# glibc's malloc serves a large block (above a threshold that starts at 128 kB and adapts only
# to sizes freed before) with mmap and unmaps it when freed, and gives free memory at the heap's
# top back to the OS. An image (921 kB) allocated and freed at 30 Hz at every hop then costs a
# page fault per 4 kB page, each time: 5 ms to turn a ROS 2 image into ours, 0.4 ms with freed
# blocks kept for reuse (docs/performance.md, "Allocation").
MALLOC_MMAP_THRESHOLD_BYTES = 32 * 1024 * 1024  # glibc's largest: blocks below it from the heap
MALLOC_TRIM_THRESHOLD_BYTES = 128 * 1024 * 1024  # free memory at the heap's top kept up to this
_M_TRIM_THRESHOLD, _M_MMAP_THRESHOLD = -1, -3  # mallopt's parameters (malloc.h)


def keep_freed_memory() -> bool:
    """Make glibc's malloc keep freed large blocks for reuse instead of unmapping them (see
    above); True where it did, False on a C library without ``mallopt`` (musl, macOS)."""
    try:
        libc = ctypes.CDLL(None)
        mallopt = libc.mallopt
    except (OSError, AttributeError):
        return False
    mallopt.argtypes, mallopt.restype = (ctypes.c_int, ctypes.c_int), ctypes.c_int
    return bool(
        mallopt(_M_MMAP_THRESHOLD, MALLOC_MMAP_THRESHOLD_BYTES)
        and mallopt(_M_TRIM_THRESHOLD, MALLOC_TRIM_THRESHOLD_BYTES)
    )


def configure_logging(level: str, name: str) -> None:
    logging.basicConfig(
        level=level.upper(),
        stream=sys.stderr,
        format=f"%(asctime)s {name}[%(process)d] %(levelname)s %(message)s",
    )


@dataclass(frozen=True)
class Service:
    """A service's description: what :func:`run_service` needs to run it, alone or composed."""

    name: str
    description: str  # its module's docstring, whole: what ``--help`` shows
    params_cls: type
    params_file: Path
    build: Callable[[Node, Any, argparse.Namespace], Callable[[threading.Event], None] | None]
    add_args: Callable[[argparse.ArgumentParser], None] | None = None

    def parser(self) -> argparse.ArgumentParser:
        parser = service_parser(self.name, self.description)
        if self.add_args is not None:
            self.add_args(parser)
        return parser

    def load_params(self, args: argparse.Namespace) -> Any:
        return params_mod.load(self.params_cls, self.params_file, args.overrides, args.profile)

    def node_info(self, args: argparse.Namespace, params: Any) -> dict[str, Any]:
        return {"profile": args.profile, "params": params_mod.as_dict(params)}


def run_service(service: Service, argv: Iterable[str] | None = None) -> int:
    """Parse the flags, load the parameters, open the session, wire the service, spin until
    SIGINT or SIGTERM. A bad flag, parameter or input file exits with status 2 and a message
    naming it."""
    flags = list(sys.argv[1:] if argv is None else argv)
    args = service.parser().parse_args(flags)
    name_process(service.name, flags)
    keep_freed_memory()
    configure_logging(args.log_level, service.name)
    stop = install_stop_handlers()
    if args.exit_with_parent is not None:
        stop_with_parent(stop, args.exit_with_parent)
        if stop.is_set():
            return 0
    try:
        check_namespace(args.namespace)
        params = service.load_params(args)
    except (params_mod.ParamError, ValueError) as exc:
        print(f"{service.name}: {exc}", file=sys.stderr)
        return 2
    with zenoh.open(zenoh_config(args)) as session:
        node = Node(
            service.name, session, args.namespace, args.clock, info=service.node_info(args, params)
        )
        try:
            loop = service.build(node, params, args)
        except (params_mod.ParamError, ValueError, OSError) as exc:
            print(f"{service.name}: {exc}", file=sys.stderr)
            node.close()
            return 2
        log.info("%s ready on %s (%s clock)", service.name, args.namespace, args.clock)
        try:
            if loop is None:
                node.spin(stop)
            else:
                loop(stop)
        except RuntimeError as exc:
            print(f"{service.name}: {exc}", file=sys.stderr)
            return 1
        finally:
            node.close()
    return 0
