"""Liveliness (docs/design.md#transport): which services of a namespace hold their token, as they
come and go.
A SIGKILLed process's token disappears within milliseconds; a hung one's after its lease."""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Iterable

import zenoh

from common.topics import liveliness_key


class Liveliness:
    """Which services of a namespace hold their liveliness token, as they come and go."""

    def __init__(self, session: zenoh.Session, namespace: str) -> None:
        self._prefix = liveliness_key(namespace, "")
        self._alive: set[str] = set()
        self._changed = threading.Condition()
        self._sub = session.liveliness().declare_subscriber(
            liveliness_key(namespace, "*"), self._on_token, history=True
        )

    def _on_token(self, sample: zenoh.Sample) -> None:
        name = str(sample.key_expr)[len(self._prefix) :]
        with self._changed:
            if sample.kind == zenoh.SampleKind.PUT:
                self._alive.add(name)
            else:
                self._alive.discard(name)
            self._changed.notify_all()

    @property
    def alive(self) -> set[str]:
        with self._changed:
            return set(self._alive)

    def wait_for(
        self, names: Iterable[str], timeout_s: float, give_up: Callable[[], bool] | None = None
    ) -> set[str]:
        """Wait until every one of ``names`` is alive (or ``give_up()``); the missing ones."""
        wanted = set(names)
        deadline = time.monotonic() + timeout_s
        with self._changed:
            while not wanted <= self._alive:
                remaining = deadline - time.monotonic()
                if remaining <= 0 or (give_up is not None and give_up()):
                    break
                self._changed.wait(min(remaining, 0.2))
            return wanted - self._alive

    def wait_gone(self, names: Iterable[str], timeout_s: float) -> set[str]:
        """Wait until none of ``names`` is alive; the ones still alive."""
        wanted = set(names)
        deadline = time.monotonic() + timeout_s
        with self._changed:
            while wanted & self._alive:
                remaining = deadline - time.monotonic()
                if remaining <= 0:
                    break
                self._changed.wait(remaining)
            return wanted & self._alive

    def close(self) -> None:
        self._sub.undeclare()
