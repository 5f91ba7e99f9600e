"""``reactive-nav``: one command for every job. Each subcommand lives in its own module and
takes the rest of the command line, so ``reactive-nav CMD --help`` shows that command's flags;
``reactive-nav --version`` prints the version."""

from __future__ import annotations

import importlib
import importlib.metadata
import sys
import tomllib
from collections.abc import Sequence
from pathlib import Path

DISTRIBUTION = "reactive-nav"
PYPROJECT = Path(__file__).resolve().parents[1] / "pyproject.toml"

# subcommand -> (module with main(argv) -> int, one line of help)
COMMANDS: dict[str, tuple[str, str]] = {
    "service": (
        "deploy.services",
        "run one service: sim, detector, laser_processing, spiral, ibvs, mixer",
    ),
    "run": (
        "deploy.run",
        "run a scenario end to end: router, every service, metrics.json, report.png",
    ),
    "suite": (
        "deploy.suite",
        "run every catalogue scene (or a rooms folder) and tabulate the outcomes",
    ),
    "compare": (
        "deploy.compare",
        "two suites' runs side by side: outcomes changed, sooner, later, the nearest pass",
    ),
    "demo": ("deploy.demo", "what `make demo` runs: the armchair scene end to end"),
    "scene": (
        "sim_bridge.preview",
        "draw a scenario: top.png (top-down) and camera.png (head camera)",
    ),
    "rooms": ("sim_bridge.rooms", "write random solvable rooms as scenario files"),
    "robots": (
        "deploy.robots",
        "a scene of several robots in seeded variations, every robot's outcome tabulated",
    ),
    "bench": ("deploy.bench", "print the benchmark figures (and write them as JSON)"),
    "up": ("deploy.supervise", "start the router and every service under supervisord"),
    "down": ("deploy.supervise", "stop what `up` started"),
    "status": ("deploy.supervise", "show the supervised services"),
    "router": ("deploy.router", "a standalone Zenoh router (default tcp/0.0.0.0:7447)"),
    "fleet": (
        "deploy.fleet",
        "many robots on one router, each its own namespace and room; crosstalk counted",
    ),
    "watch": (
        "deploy.watch",
        "record a deployment's run from any host: metrics.json and trace.csv at its outcome",
    ),
    "list": ("deploy.inspect", "list live services and their keys"),
    "echo": ("deploy.inspect", "print the decoded messages of a key"),
    "hz": ("deploy.inspect", "print the rate of a key"),
    "topics": ("deploy.inspect", "list every key with its message type and rate"),
    "pub": ("deploy.inspect", "publish a message on a key, once or at a rate"),
    "record": ("deploy.bag", "record every key of a namespace into a rosbag2 MCAP bag"),
    "bag": (
        "deploy.bag",
        "bag info BAG: a bag's duration, channels, types and counts; bag convert BAG.spool",
    ),
    "view": ("deploy.view", "a live Foxglove WebSocket view of a namespace (ws://HOST:8765)"),
    "replay": ("deploy.replay", "the controllers on a recorded run's sensor data (--check)"),
    "certs": ("deploy.certs", "a CA and a certificate per identity for up --secure (mTLS, ACL)"),
    "faults": ("deploy.faults", "a kill or a hang of a service under up, and what the robot did"),
    "fuzz": ("deploy.fuzz", "random and mutated payloads into every decoder: only MessageError"),
}


def usage() -> str:
    width = max(map(len, COMMANDS))
    lines = ["usage: reactive-nav COMMAND [ARGS...] | --version", "", "commands:"]
    lines += [f"  {name:<{width}}  {text}" for name, (_, text) in COMMANDS.items()]
    return "\n".join(lines)


def version() -> str:
    """The installed package's version, else (a checkout that is not installed) pyproject's."""
    try:
        return importlib.metadata.version(DISTRIBUTION)
    except importlib.metadata.PackageNotFoundError:
        with PYPROJECT.open("rb") as f:
            return tomllib.load(f)["project"]["version"]


def main(argv: Sequence[str] | None = None) -> int:
    args = list(sys.argv[1:] if argv is None else argv)
    if not args or args[0] in ("-h", "--help"):
        print(usage())
        return 0 if args else 2
    if args[0] in ("-V", "--version"):
        print(f"{DISTRIBUTION} {version()}")
        return 0
    command, rest = args[0], args[1:]
    if command not in COMMANDS:
        print(f"reactive-nav: unknown command {command!r}\n\n{usage()}", file=sys.stderr)
        return 2
    module = importlib.import_module(COMMANDS[command][0])
    from common.node import keep_freed_memory  # as every service does: images at 30 Hz

    keep_freed_memory()
    return int(module.main(rest, command=command) or 0)


if __name__ == "__main__":
    sys.exit(main())
