"""Lockstep (docs/design.md#lockstep): a stage computes for tick t once every input due at t has
arrived.

The sim publishes ``NS/clock`` at every control tick with the tick's time and which sensors it
sampled (``scan``, ``image``). A stage declares when it fires (``when``: the tick's trigger, say
"an image was sampled") and what it needs (each input's stamp due at that tick, or ``None``).
Because stamps propagate from the sensor sample, "vf for tick t has arrived" is "a vf stamped
>= t has arrived", and the stage's output for t depends only on the inputs up to t: two runs of a
scenario compute the same commands, whatever the processes' timing.

A sim that restarts counts from tick 0 again: the node calls :meth:`TickGate.reset` when its
clock goes back, so the new episode's ticks never fire on the last episode's stamps.
"""

from __future__ import annotations

import logging
from collections import deque
from collections.abc import Callable, Iterable, Mapping
from typing import Any

from common.messages import Clock

log = logging.getLogger(__name__)

Due = Callable[[Clock], int | None]
"""The stamp (ns) an input must have reached at this tick, or None when it is not needed."""


def every_tick(clock: Clock) -> int | None:
    return clock.ns


def on_scan(clock: Clock) -> int | None:
    return clock.ns if clock.scan else None


def on_image(clock: Clock) -> int | None:
    return clock.ns if clock.image else None


def on_depth(clock: Clock) -> int | None:
    return clock.ns if clock.depth else None


def on_scan_or_image(clock: Clock) -> int | None:
    return clock.ns if clock.scan or clock.image else None


def previous_tick(clock: Clock) -> int | None:
    """For inputs published once per tick after the tick's command (the mixer's mode)."""
    return clock.ns - clock.period_ns if clock.tick > 0 else None


class TickGate:
    """Holds the ticks at which a stage must fire until their inputs are all in.

    ``clock()`` and ``arrived()`` return the ticks that became ready, oldest first. A gate never
    holds more than ``max_pending`` ticks: when an input stops coming (its stage died), the oldest
    ticks are given up, counted in ``skipped``, so the gate cannot grow without bound.
    """

    def __init__(self, when: Due, needs: Mapping[str, Due], max_pending: int = 1000) -> None:
        self._when = when
        self._needs = dict(needs)
        self._pending: deque[Clock] = deque()
        self._seen: dict[str, int] = {}
        self._max_pending = max_pending
        self.skipped = 0

    @property
    def inputs(self) -> tuple[str, ...]:
        return tuple(self._needs)

    def clock(self, clock: Clock) -> list[Clock]:
        if self._when(clock) is not None:
            self._pending.append(clock)
            if len(self._pending) > self._max_pending:
                self._pending.popleft()
                self.skipped += 1
                if self.skipped == 1:
                    log.warning("lockstep: an input stopped arriving; giving up old ticks")
        return self._ready()

    def arrived(self, topic: str, stamp_ns: int) -> list[Clock]:
        if stamp_ns > self._seen.get(topic, -1):
            self._seen[topic] = stamp_ns
        return self._ready()

    def reset(self) -> None:
        """Forget the pending ticks and the stamps seen: a new episode starts."""
        self._pending.clear()
        self._seen.clear()

    def missing(self) -> list[str]:
        """The inputs the oldest pending tick still waits for (none pending: none), sorted.
        Safe to call from another thread (a diagnosis), if not exact while ticks arrive."""
        try:
            oldest = self._pending[0]
        except IndexError:
            return []
        return sorted(topic for topic in self._needs if not self._has(topic, oldest))

    def _has(self, topic: str, clock: Clock) -> bool:
        stamp = self._needs[topic](clock)
        return stamp is None or self._seen.get(topic, -1) >= stamp

    def _complete(self, clock: Clock) -> bool:
        return all(self._has(topic, clock) for topic in self._needs)

    def _ready(self) -> list[Clock]:
        ready = []
        while self._pending and self._complete(self._pending[0]):
            ready.append(self._pending.popleft())
        return ready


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
