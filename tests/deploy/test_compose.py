"""``--compose`` keeps the guarantees of one process per service (issue 18, item 4): it exits
with its launcher, and a composed node whose dispatch thread dies takes its liveliness token
down and stops the process, so the launcher notices."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import threading
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pytest

from common.liveliness import Liveliness
from common.node import Node, service_parser
from deploy import compose

WAIT_S = 10.0


@dataclass
class FakeService:
    """What compose needs of a service; ``loop`` is the sim's (None: a node that spins)."""

    name: str
    loop: Callable[[threading.Event], None] | None = None

    def parser(self):
        return service_parser(self.name, "a stand-in")

    def load_params(self, _args) -> None:
        return None

    def node_info(self, _args, _params) -> dict[str, Any]:
        return {}

    def build(self, _node, _params, _args):
        return self.loop


@dataclass
class SimLoop:
    """The sim's stand-in: waits for ``stop`` (a bounded wait) after ``first()``."""

    first: Callable[[], None] = lambda: None
    stopped: list[bool] = field(default_factory=list)

    def __call__(self, stop: threading.Event) -> None:
        self.first()
        self.stopped.append(stop.wait(WAIT_S))


@pytest.fixture
def composed(tmp_path, monkeypatch, router, namespace) -> Iterator[Callable[..., int]]:
    """``composed(sim_loop, extra_flags)``: compose.main over the stand-ins sim and broken."""
    previous = {sig: signal.getsignal(sig) for sig in (signal.SIGINT, signal.SIGTERM)}

    def run(loop: SimLoop, extra: list[str]) -> int:
        services = {"sim": FakeService("sim", loop), "broken": FakeService("broken")}
        monkeypatch.setattr(compose, "service", services.__getitem__)
        flags = ["--namespace", namespace, "--mode", "client", "--connect", router, *extra]
        spec = tmp_path / "compose.json"
        spec.write_text(json.dumps({"services": dict.fromkeys(services, flags)}))
        return compose.main(["--spec", str(spec)])

    yield run
    for sig, handler in previous.items():
        signal.signal(sig, handler)


def gone_pid() -> int:
    proc = subprocess.Popen([sys.executable, "-c", ""])
    proc.wait()
    return proc.pid


def test_composed_services_exit_with_their_launcher(composed) -> None:
    loop = SimLoop()
    assert composed(loop, ["--exit-with-parent", str(gone_pid())]) == 0
    assert loop.stopped in ([], [True]), "compose did not stop with its launcher"


def test_a_composed_node_that_dies_takes_its_token_down_and_stops_the_process(
    composed, monkeypatch, client, namespace
) -> None:
    real_spin = Node.spin
    seen = threading.Event()  # the test saw the token: the node may break

    def spin(node: Node, stop: threading.Event) -> None:
        if node.name != "broken":
            real_spin(node, stop)
            return
        node.announce()
        seen.wait(WAIT_S)
        raise RuntimeError("the dispatch thread broke")

    monkeypatch.setattr(Node, "spin", spin)
    liveliness = Liveliness(client, namespace)
    token_seen: list[bool] = []

    def see_the_token() -> None:
        token_seen.append(not liveliness.wait_for(["broken"], WAIT_S))
        seen.set()

    loop = SimLoop(see_the_token)
    try:
        assert composed(loop, []) == 1
        assert token_seen == [True]
        assert loop.stopped == [True], "the process went on without the dead node"
        assert not liveliness.wait_gone(["broken"], WAIT_S), "its token stayed up"
    finally:
        liveliness.close()


def test_compose_reads_its_spec(tmp_path: Path) -> None:
    spec = tmp_path / "bad.json"
    spec.write_text(json.dumps({"services": {"nonesuch": []}}))
    assert compose.main(["--spec", str(spec)]) == 2
