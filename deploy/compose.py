"""Every service in one process over one Zenoh session, like ROS 2 composable nodes
(``reactive-nav run --compose``). Each service keeps its own :class:`~common.node.Node` (its
handlers, its dispatch thread, its liveliness token); they share the session, so a message from
one to another never leaves the process. The sim's loop, where the sim is one of them, runs on
the main thread.

Run as ``python -m deploy.compose --spec FILE``, FILE a JSON object ``{"services": {NAME:
[flags...]}}`` with each service's flags as ``reactive-nav service NAME`` takes them; the
session is opened from the sim's connection flags, or the first service's without a sim
(``run --compose controllers``: the sim keeps its own process, and its own core).

As with one process per service, the process exits with the launcher named by the services'
``--exit-with-parent PID``; and a node whose dispatch thread raises takes its liveliness token
down and stops every composed service (exit status 1), so the launcher notices instead of a
lockstep sim waiting on the dead node one deadline at a time.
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

from common import params as params_mod
from common.node import (
    Node,
    configure_logging,
    install_stop_handlers,
    keep_freed_memory,
    name_process,
    stop_with_parent,
    zenoh_config,
)
from deploy.services import service

log = logging.getLogger(__name__)
JOIN_TIMEOUT_S = 5.0


def spin_or_stop(node: Node, stop: threading.Event, died: list[str]) -> None:
    """Spin ``node`` until ``stop``; if its dispatch thread raises, take its token down and
    stop every composed service."""
    try:
        node.spin(stop)
    except Exception:
        log.exception("%s: its dispatch thread died: stopping every composed service", node.name)
        died.append(node.name)
        node.close()
        stop.set()


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m deploy.compose", description=__doc__)
    parser.add_argument("--spec", type=Path, required=True)
    parser.add_argument("--log-level", default="INFO")
    args = parser.parse_args(argv)
    name_process("composed", sys.argv[1:] if argv is None else list(argv))
    keep_freed_memory()
    configure_logging(args.log_level, "composed")
    services = json.loads(args.spec.read_text())["services"]
    parsed, loaded = {}, {}
    try:
        for name, flags in services.items():
            parsed[name] = service(name).parser().parse_args(flags)
            loaded[name] = service(name).load_params(parsed[name])
    except (params_mod.ParamError, ValueError, KeyError) as exc:
        print(f"composed: {exc}", file=sys.stderr)
        return 2
    stop = install_stop_handlers()
    for parent in {flags.exit_with_parent for flags in parsed.values()} - {None}:
        stop_with_parent(stop, parent)  # one launcher, the same for every service
    if stop.is_set():
        return 0
    died: list[str] = []
    if not parsed:
        print("composed: the spec names no service", file=sys.stderr)
        return 2
    with zenoh.open(zenoh_config(parsed.get("sim", next(iter(parsed.values()))))) as session:
        nodes: list[Node] = []
        threads: list[threading.Thread] = []
        sim_loop = None
        try:
            for name, flags in parsed.items():
                spec = service(name)
                node = Node(
                    name,
                    session,
                    flags.namespace,
                    flags.clock,
                    info=spec.node_info(flags, loaded[name]),
                )
                nodes.append(node)
                loop = spec.build(node, loaded[name], flags)
                if loop is not None:
                    sim_loop = loop
                    continue
                thread = threading.Thread(
                    target=spin_or_stop, args=(node, stop, died), name=name, daemon=True
                )
                thread.start()
                threads.append(thread)
            if sim_loop is not None:
                sim_loop(stop)
            else:
                stop.wait()
        except (params_mod.ParamError, ValueError, OSError) as exc:
            print(f"composed: {exc}", file=sys.stderr)
            return 2
        except RuntimeError as exc:
            print(f"composed: {exc}", file=sys.stderr)
            return 1
        finally:
            stop.set()
            for thread in threads:
                thread.join(JOIN_TIMEOUT_S)
            for node in nodes:
                node.close()
    if died:
        print(f"composed: {', '.join(died)} died (see the traceback above)", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
