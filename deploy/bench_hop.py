"""The far end of ``reactive-nav bench``'s transport figures: a process that subscribes to the
bench's keys and measures, for each message, one hop's latency (its arrival on
``time.monotonic_ns`` less the send time the publisher wrote in its stamp: the monotonic clock is
the machine's, shared by both processes), and the scan throughput. It prints one JSON line.

``python -m deploy.bench_hop --connect ENDPOINT --namespace NS --count N``
"""

from __future__ import annotations

import argparse
import json
import sys
import threading
import time
from collections.abc import Sequence

import zenoh

from common.messages import Image, LaserScan, Twist
from common.topics import liveliness_key
from deploy.launch import LINK_FLAGS, client_config

KINDS = {"twist": Twist, "scan": LaserScan, "image": Image}
THROUGHPUT = "throughput"
DONE_TIMEOUT_S = 120.0


def key(namespace: str, kind: str) -> str:
    return f"{namespace}/bench/{kind}"


def peer_config(connect: str) -> zenoh.Config:
    conf = client_config(connect)
    conf.insert_json5("mode", json.dumps("peer"))
    conf.insert_json5("listen/endpoints", json.dumps([LINK_FLAGS["peer"][-1]]))
    return conf


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m deploy.bench_hop", description=__doc__)
    parser.add_argument("--connect", required=True)
    parser.add_argument("--namespace", required=True)
    parser.add_argument("--count", type=int, required=True)
    args = parser.parse_args(argv)
    latencies: dict[str, list[float]] = {kind: [] for kind in KINDS}
    throughput = {"count": 0, "first": 0.0, "last": 0.0}
    done = threading.Event()  # every kind's latencies are in
    ended = threading.Event()  # the publisher is through (the throughput burst included)

    def on_sample(kind: str):
        def handle(sample: zenoh.Sample) -> None:
            now = time.monotonic_ns()
            msg = KINDS[kind].decode(sample.payload.to_bytes())
            latencies[kind].append((now - msg.header.stamp.ns) / 1e6)
            if all(len(v) >= args.count for v in latencies.values()):
                done.set()

        return handle

    def on_throughput(_sample: zenoh.Sample) -> None:
        now = time.monotonic()
        if throughput["count"] == 0:
            throughput["first"] = now
        throughput["count"] += 1
        throughput["last"] = now

    with zenoh.open(peer_config(args.connect)) as session:
        subs = [session.declare_subscriber(key(args.namespace, k), on_sample(k)) for k in KINDS]
        subs.append(session.declare_subscriber(key(args.namespace, THROUGHPUT), on_throughput))
        token = session.liveliness().declare_token(liveliness_key(args.namespace, "bench_hop"))
        ends = session.liveliness().declare_subscriber(
            liveliness_key(args.namespace, "bench_end"), lambda _s: ended.set(), history=True
        )
        finished = done.wait(DONE_TIMEOUT_S)
        ended.wait(DONE_TIMEOUT_S)
        token.undeclare()
        ends.undeclare()
        for sub in subs:
            sub.undeclare()
    span = throughput["last"] - throughput["first"]
    print(
        json.dumps(
            {
                "complete": finished,
                "latency_ms": latencies,
                "scan_msgs_per_s": (throughput["count"] - 1) / span if span > 0 else None,
            }
        )
    )
    return 0 if finished else 1


if __name__ == "__main__":
    sys.exit(main())
