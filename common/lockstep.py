"""Lockstep (docs/design.md#lockstep): a stage computes for tick t once every input it needs
at t has arrived, and sees no input newer than what it needs.

The sim publishes ``NS/clock`` at every control tick with the tick's time, which sensors it
sampled (``scan``, ``image``, ``depth``) and each sensor chain's declared latency in ticks
(``image_latency``, ``scan_latency``). A stage declares when it fires (``when``: a predicate on
the tick's clock, say "an image was sampled") and what it needs of each input (a :class:`Need`:
the input's samples up to ``lag`` ticks before the tick, where the samples are a sensor's or
every tick's). Stamps propagate from the sensor sample, so "the vf of the image at tick i has
arrived" is "a vf stamped >= i has arrived".

The gate also *holds back* every input newer than the oldest pending tick may see, and hands the
node the deliveries and the firings in one order (:class:`Deliver`, :class:`Fire`): a stage's
output for tick t depends only on the inputs it needs for t, however far ahead the other
processes have run. With a latency of k ticks the mixer at tick t uses the commands computed
from the image of tick t - k or earlier, so the sim steps on while the image is rendered,
detected and servoed: a real robot never has a command from the image of the same instant, and
two runs of a scenario with the same latencies still compute the same commands.

A sim that restarts counts from tick 0 again: the node calls :meth:`TickGate.reset` when its
clock goes back, so the new episode's ticks never fire on the last episode's stamps.
"""

from __future__ import annotations

import logging
from collections import deque
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from typing import Any

from common.messages import Clock

log = logging.getLogger(__name__)

SENSORS = ("scan", "image", "depth")
SAMPLE_HISTORY = 64  # per sensor: the latest sample stamps kept to resolve a lagged need

When = Callable[[Clock], bool]
"""Whether a stage fires at this tick."""

Lag = Callable[[Clock], int]
"""How many ticks before the tick a need's samples may be at most (from the tick's clock)."""


def every_tick(clock: Clock) -> bool:
    return True


def on_scan(clock: Clock) -> bool:
    return clock.scan


def on_image(clock: Clock) -> bool:
    return clock.image


def on_depth(clock: Clock) -> bool:
    return clock.depth


def no_lag(clock: Clock) -> int:
    return 0


def one_tick(clock: Clock) -> int:
    return 1


def image_latency(clock: Clock) -> int:
    return clock.image_latency


def scan_latency(clock: Clock) -> int:
    return clock.scan_latency


@dataclass(frozen=True)
class Need:
    """What a stage's computation for a tick needs of one input: every sample stamped up to
    ``lag`` ticks before the tick (a negative lag: after it, for an input published every tick),
    the latest of them arrived, no later one seen. ``sensor`` says at which ticks the input is
    stamped: a sensor's samples (the scan's, the image's, the depth's, and everything computed
    from them, stamped with them), or every tick (None: joint states, the mixer's mode)."""

    sensor: str | None = None
    lag: Lag = no_lag

    def __post_init__(self) -> None:
        if self.sensor is not None and self.sensor not in SENSORS:
            raise ValueError(f"Need.sensor {self.sensor!r}: expected one of {SENSORS} or None")

    def bound_ns(self, clock: Clock) -> int:
        """The newest stamp this input may have for ``clock``'s tick."""
        lag = self.lag(clock)
        if self.sensor is not None:
            lag = max(lag, 0)  # a sensor's future samples are not known at its tick
        return clock.ns - lag * clock.period_ns


EVERY_TICK = Need()
PREVIOUS_TICK = Need(lag=one_tick)  # published once per tick after the tick (the mixer's mode)
SCAN = Need("scan")
IMAGE = Need("image")
DEPTH = Need("depth")
SCAN_CHAIN = Need("scan", scan_latency)  # the scan chain's outputs, at its declared latency
IMAGE_CHAIN = Need("image", image_latency)  # the image chain's outputs, likewise


@dataclass(frozen=True)
class Deliver:
    """Hand ``message`` of ``topic`` to the node's handlers now."""

    topic: str
    message: Any


@dataclass(frozen=True)
class Fire:
    """Run the stage's computation for ``clock``'s tick now."""

    clock: Clock


Step = Deliver | Fire


@dataclass
class _Pending:
    clock: Clock
    due: dict[str, int | None]  # topic -> the stamp that must have arrived (None: nothing)
    bound: dict[str, int]  # topic -> the newest stamp the computation may see


class TickGate:
    """Orders a stage's inputs and computations by tick.

    ``clock()`` and ``arrived()`` return the steps to take now, in order: deliveries of the
    messages the oldest pending tick may see, then its firing once everything it needs is in,
    and so on. Messages too new for the oldest pending tick are held until it fires. A gate
    never holds more than ``max_pending`` ticks: when an input stops coming (its stage died),
    the oldest ticks are given up, counted in ``skipped``, so the gate cannot grow without
    bound; nor more than ``max_held`` messages of a topic (the oldest is then delivered).
    """

    def __init__(
        self,
        when: When,
        needs: Mapping[str, Need],
        max_pending: int = 1000,
        max_held: int = 1000,
    ) -> None:
        for topic, need in needs.items():
            if not isinstance(need, Need):
                raise TypeError(f"lockstep need of {topic!r}: expected a Need, got {need!r}")
        self._when = when
        self._needs = dict(needs)
        self._order = {topic: i for i, topic in enumerate(self._needs)}
        self._pending: deque[_Pending] = deque()
        self._held: dict[str, deque[tuple[int, Any]]] = {t: deque() for t in self._needs}
        self._samples: dict[str, deque[int]] = {s: deque(maxlen=SAMPLE_HISTORY) for s in SENSORS}
        self._seen: dict[str, int] = {}
        self._last: Clock | None = None
        self._max_pending = max_pending
        self._max_held = max_held
        self.skipped = 0

    @property
    def inputs(self) -> tuple[str, ...]:
        return tuple(self._needs)

    def clock(self, clock: Clock) -> list[Step]:
        self._last = clock
        for sensor in SENSORS:
            if getattr(clock, sensor):
                self._samples[sensor].append(clock.ns)
        if self._when(clock):
            self._pending.append(self._resolve(clock))
            if len(self._pending) > self._max_pending:
                self._pending.popleft()
                self.skipped += 1
                if self.skipped == 1:
                    log.warning("lockstep: an input stopped arriving; giving up old ticks")
        return self._pump()

    def arrived(self, topic: str, stamp_ns: int, message: Any = None) -> list[Step]:
        """``message`` of ``topic``, stamped ``stamp_ns``, has come in."""
        held = self._held[topic]
        held.append((stamp_ns, message))
        steps: list[Step] = []
        if len(held) > self._max_held:
            steps.append(self._deliver(topic))
        return steps + self._pump()

    def reset(self) -> None:
        """Forget the pending ticks, the held messages and the stamps seen: a new episode."""
        self._pending.clear()
        for held in self._held.values():
            held.clear()
        for samples in self._samples.values():
            samples.clear()
        self._seen.clear()
        self._last = None

    def missing(self) -> list[str]:
        """The inputs the oldest pending tick still waits for (none pending: none), sorted.
        Safe to call from another thread (a diagnosis), if not exact while ticks arrive."""
        try:
            oldest = self._pending[0]
        except IndexError:
            return []
        return sorted(topic for topic in self._needs if not self._has(topic, oldest))

    def _resolve(self, clock: Clock) -> _Pending:
        due: dict[str, int | None] = {}
        bound: dict[str, int] = {}
        for topic, need in self._needs.items():
            bound[topic] = need.bound_ns(clock)
            if need.sensor is None:
                due[topic] = bound[topic] if bound[topic] >= 0 else None
            else:
                due[topic] = next(
                    (ns for ns in reversed(self._samples[need.sensor]) if ns <= bound[topic]),
                    None,
                )
        return _Pending(clock, due, bound)

    def _visible_ns(self, topic: str) -> int:
        """The newest stamp of ``topic`` that can be delivered now: what the oldest pending
        tick may see; with none pending, what any tick after the last clock may see."""
        if self._pending:
            return self._pending[0].bound[topic]
        if self._last is None:
            return -1
        # The next tick's bound: the lags are the last clock's (a sim's, fixed for its run).
        return self._needs[topic].bound_ns(self._last) + self._last.period_ns

    def _has(self, topic: str, pending: _Pending) -> bool:
        due = pending.due[topic]
        return due is None or self._seen.get(topic, -1) >= due

    def _deliver(self, topic: str) -> Deliver:
        stamp, message = self._held[topic].popleft()
        if stamp > self._seen.get(topic, -1):
            self._seen[topic] = stamp
        return Deliver(topic, message)

    def _pump(self) -> list[Step]:
        steps: list[Step] = []
        while True:
            heads = [
                (held[0][0], self._order[topic], topic)
                for topic, held in self._held.items()
                if held and held[0][0] <= self._visible_ns(topic)
            ]
            if heads:
                steps.append(self._deliver(min(heads)[2]))
                continue
            if self._pending and all(self._has(t, self._pending[0]) for t in self._needs):
                steps.append(Fire(self._pending.popleft().clock))
                continue
            return steps


def holdup(
    waiting: Iterable[str],
    publishers: Mapping[str, str],
    infos: Mapping[str, Mapping[str, Any]],
    busy_limit_s: float,
) -> tuple[str | None, str]:
    """Which stage holds a stalled tick up, and why (a sentence for a person).

    From the keys ``waiting`` (what the sim waits for), follow each missing input to the stage
    that publishes it (``publishers``: key -> service) and read its state in ``infos`` (each
    service's info reply: ``waiting_for``, ``busy_s``, ``failed``), until a stage that does not
    answer (frozen), is busy past ``busy_limit_s`` on one message (hung in a computation), or
    waits for nothing and yet published nothing for the tick (its computation fails, say).
    The stage is None where no stage publishes a key waited for.
    """
    keys = sorted(waiting)
    chain: list[str] = []
    visited: set[str] = set()
    while True:
        stages = sorted({publishers[k] for k in keys if k in publishers})
        if not stages:
            return None, f"no stage publishes {', '.join(keys)}"
        stage = stages[0]
        chain.append(f"{stage} (for {', '.join(keys)})")
        trail = " <- ".join(chain)
        info = infos.get(stage)
        if info is None:
            return stage, f"{stage} does not answer (frozen or gone): {trail}"
        if stage in visited:
            return stage, f"{stage} waits on itself round a cycle: {trail}"
        visited.add(stage)
        if info.get("busy_s", 0.0) > busy_limit_s:
            busy = info["busy_s"]
            return stage, f"{stage} has been busy {busy:.1f} s on one message: {trail}"
        upstream = sorted(info.get("waiting_for", []))
        if not upstream:
            failed = ", ".join(f"{k} x{n}" for k, n in sorted(info.get("failed", {}).items()))
            detail = f"; its failures: {failed}" if failed else ""
            return stage, f"{stage} waits for no input yet sent none{detail}: {trail}"
        keys = upstream
