"""``reactive-nav service NAME [flags]``: run one service as its own process."""

from __future__ import annotations

import importlib
import sys
from collections.abc import Sequence

from common.node import Service, run_service

# The processes (docs/design.md#processes-and-keys), in the order a launcher starts them (the
# sim last: it waits for the others' liveliness before its clock starts).
SERVICE_MODULES = {
    "detector": "services.detector.node",
    "laser_processing": "services.laser_processing.node",
    "spiral": "services.spiral.node",
    "ibvs": "services.ibvs.node",
    "mixer": "services.mixer.node",
    "sim": "sim_bridge.node",
}
CONTROLLERS = ("detector", "laser_processing", "spiral", "ibvs", "mixer")
# Services a run starts only when asked (run --ros2: the gateway to a ROS 2 robot's topics).
OPTIONAL_MODULES = {"ros2_gateway": "services.ros2_gateway.node"}


def service(name: str) -> Service:
    modules = {**SERVICE_MODULES, **OPTIONAL_MODULES}
    if name not in modules:
        raise KeyError(f"unknown service {name!r}: expected one of {', '.join(modules)}")
    return importlib.import_module(modules[name]).SERVICE


def main(argv: Sequence[str], command: str = "service") -> int:
    if not argv or argv[0] in ("-h", "--help"):
        names = ", ".join([*SERVICE_MODULES, *OPTIONAL_MODULES])
        print(f"usage: reactive-nav {command} NAME [flags]\nservices: {names}")
        return 0 if argv else 2
    try:
        chosen = service(argv[0])
    except KeyError as exc:
        print(f"reactive-nav {command}: {exc.args[0]}", file=sys.stderr)
        return 2
    return run_service(chosen, argv[1:])


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
