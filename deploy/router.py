"""``reactive-nav router``: a standalone Zenoh router hosted in Python, for deployments where the
services run under supervisord or on several hosts (``reactive-nav run`` hosts its own).

It listens on ``tcp/0.0.0.0:7447`` unless told otherwise, so services on other hosts and a laptop
can join it, and never answers multicast scouting: everything joins it by an explicit endpoint
(docs/design.md#transport). It logs each service's liveliness token as it comes and goes (a
killed service's goes within milliseconds): the deployment's record of who died and came back.
Under supervisord a log line also wakes its loop, which then starts a dead service again at
once rather than at its next one-second poll, if it has reaped the child by then: so a token
still gone :data:`RECHECK_S` later is said again. It runs until SIGINT or SIGTERM.
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
import threading
from collections.abc import Sequence
from pathlib import Path

import zenoh

from common.node import configure_logging, install_stop_handlers
from common.topics import liveliness_key

log = logging.getLogger(__name__)

DEFAULT_LISTEN = "tcp/0.0.0.0:7447"
CONFIG_DIR = Path(__file__).resolve().parent / "zenoh"
ROUTER_CONFIG = CONFIG_DIR / "router.json5"
RECHECK_S = 0.1  # a token gone is said again this much later if still gone (wakes supervisord)


def router_config(listen: Sequence[str], config_file: Path | None = None) -> zenoh.Config:
    """The router's configuration: ``config_file`` (if any) in router mode with multicast
    scouting off, listening on ``listen``; with neither, on :data:`DEFAULT_LISTEN`."""
    conf = zenoh.Config.from_file(str(config_file)) if config_file else zenoh.Config()
    conf.insert_json5("mode", json.dumps("router"))
    if listen or config_file is None:
        conf.insert_json5("listen/endpoints", json.dumps(list(listen) or [DEFAULT_LISTEN]))
    conf.insert_json5("scouting/multicast/enabled", "false")
    return conf


def log_liveliness(session: zenoh.Session) -> zenoh.Subscriber:
    """Log every service token of every namespace as it is put and deleted, and again
    :data:`RECHECK_S` after a delete if it has not been put since."""
    puts: dict[str, int] = {}
    lock = threading.Lock()

    def still_gone(key: str, seen: int) -> None:
        with lock:
            if puts.get(key, 0) == seen:
                log.info("%s: still gone after %g s", key, RECHECK_S)

    def on_token(sample: zenoh.Sample) -> None:
        key = str(sample.key_expr)
        with lock:
            if sample.kind == zenoh.SampleKind.PUT:
                puts[key] = puts.get(key, 0) + 1
            seen = puts.get(key, 0)
        if sample.kind == zenoh.SampleKind.PUT:
            log.info("%s: alive", key)
            return
        log.info("%s: gone", key)
        timer = threading.Timer(RECHECK_S, still_gone, (key, seen))
        timer.daemon = True
        timer.start()

    return session.liveliness().declare_subscriber(liveliness_key("**", "*"), on_token)


def parse_args(argv: Sequence[str], command: str) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog=f"reactive-nav {command}", description=__doc__)
    parser.add_argument(
        "--listen",
        "-l",
        action="append",
        default=[],
        metavar="ENDPOINT",
        help=f"endpoint to listen on (repeatable; default {DEFAULT_LISTEN}, or the config's)",
    )
    parser.add_argument(
        "--config",
        "-c",
        type=Path,
        metavar="FILE",
        help="Zenoh JSON5 config, e.g. deploy/zenoh/router.json5",
    )
    parser.add_argument("--log-level", default="INFO")
    return parser.parse_args(list(argv))


def main(argv: Sequence[str], command: str = "router") -> int:
    args = parse_args(argv, command)
    configure_logging(args.log_level, command)
    try:
        conf = router_config(args.listen, args.config)
    except (zenoh.ZError, ValueError) as exc:
        print(f"reactive-nav {command}: {exc}", file=sys.stderr)
        return 2
    stop = install_stop_handlers()
    try:
        session = zenoh.open(conf)
    except zenoh.ZError as exc:
        print(f"reactive-nav {command}: cannot open the router: {exc}", file=sys.stderr)
        return 1
    with session:
        log.info("router %s listening on %s", session.zid(), conf.get_json("listen/endpoints"))
        tokens = log_liveliness(session)
        stop.wait()
        tokens.undeclare()
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
