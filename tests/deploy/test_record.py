"""The run recorder wakes its watcher only on samples that may end a run, over real Zenoh."""

from __future__ import annotations

import threading

import zenoh

from common.messages import Header, MixStatus, SimTruth
from common.topics import TOPICS
from deploy.record import Recorder

END_S = 1.0
WAIT_S = 10.0
NS_PER_TICK = 10_000_000


class Ends:
    """The recorder's ``on_end`` calls, each as the latest truth and status times it saw (the
    sample that ended is the latest of its kind); a test waits for the next ones."""

    def __init__(self) -> None:
        self.recorder: Recorder | None = None
        self.calls: list[tuple[float | None, float | None]] = []
        self._cond = threading.Condition()

    def __call__(self) -> None:  # on a Zenoh thread, in the recorder's lock
        record = self.recorder.record
        latest = (
            record.truth[-1][0] if record.truth else None,
            record.status[-1][0] if record.status else None,
        )
        with self._cond:
            self.calls.append(latest)
            self._cond.notify_all()

    def first(self, n: int) -> list[tuple[float | None, float | None]]:
        with self._cond:
            self._cond.wait_for(lambda: len(self.calls) >= n, WAIT_S)
            return self.calls[:n]


def t_of(tick: int) -> float:
    return tick * NS_PER_TICK / 1e9


def truth(tick: int, contacts: tuple[str, ...] = ()) -> bytes:
    return SimTruth(Header.at(tick * NS_PER_TICK), contacts=list(contacts)).encode()


def status(tick: int, arrived: bool = False, target_lost: bool = False) -> bytes:
    msg = MixStatus(Header.at(tick * NS_PER_TICK), arrived=arrived, target_lost=target_lost)
    return msg.encode()


def test_on_end_comes_at_the_time_limit_arrival_loss_and_first_contact_only(
    client: zenoh.Session, namespace: str
) -> None:
    """Samples of one key come in order, so a call for any sample that ends nothing would
    come before the next awaited one and show in the list."""
    ends = Ends()
    recorder = Recorder(client, namespace, on_end=ends, end_s=END_S)
    ends.recorder = recorder
    put_truth = client.declare_publisher(TOPICS["truth"].key(namespace))
    put_status = client.declare_publisher(TOPICS["mix_status"].key(namespace))
    limit = round(END_S * 1e9 / NS_PER_TICK)
    try:
        for tick in range(limit + 5):  # ordinary ticks, then the limit and past it
            put_truth.put(truth(tick))
        put_truth.put(truth(limit + 5, contacts=("table_top",)))
        put_truth.put(truth(limit + 6, contacts=("table_top",)))  # the contact goes on
        put_truth.put(truth(0))  # a new episode (the sim restarted) ...
        put_truth.put(truth(limit))  # ... reaches the limit again
        last_truth = t_of(limit)
        assert ends.first(3) == [(t_of(limit), None), (t_of(limit + 5), None), (last_truth, None)]
        for tick in range(limit):
            put_status.put(status(tick))
        put_status.put(status(limit, arrived=True))
        put_status.put(status(limit + 1, arrived=True))  # arrived still: not a new end
        put_status.put(status(limit + 2, target_lost=True))
        assert ends.first(5)[3:] == [(last_truth, t_of(limit)), (last_truth, t_of(limit + 2))]
        assert recorder.snapshot()["arrived_t"] == t_of(limit)
        assert recorder.snapshot()["contacts"] == (t_of(limit + 5), ["table_top"])
        assert len(recorder.record.truth) == limit + 9
    finally:
        put_truth.undeclare()
        put_status.undeclare()
        recorder.close()
