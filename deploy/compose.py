"""Every service in one process over one Zenoh session, like ROS 2 composable nodes
(``reactive-nav run --compose``). Each service keeps its own :class:`~common.node.Node` (its
handlers, its dispatch thread, its liveliness token); they share the session, so a message from
one to another never leaves the process. The sim's loop runs on the main thread.

Run as ``python -m deploy.compose --spec FILE``, FILE a JSON object ``{"services": {NAME:
[flags...]}}`` with each service's flags as ``reactive-nav service NAME`` takes them; the
session is opened from the sim's connection flags.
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
from common.node import Node, configure_logging, install_stop_handlers, zenoh_config
from deploy.services import service

log = logging.getLogger(__name__)
JOIN_TIMEOUT_S = 5.0


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m deploy.compose", description=__doc__)
    parser.add_argument("--spec", type=Path, required=True)
    parser.add_argument("--log-level", default="INFO")
    args = parser.parse_args(argv)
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
    with zenoh.open(zenoh_config(parsed["sim"])) as session:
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
                thread = threading.Thread(target=node.spin, args=(stop,), name=name, daemon=True)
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
    return 0


if __name__ == "__main__":
    sys.exit(main())
