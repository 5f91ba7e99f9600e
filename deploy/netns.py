"""Hosts made of Linux network namespaces, for running the pipeline split across machines on
one (issue 16; deploy/README.md#four-hosts-robot-perception-control-laptop). Each host is a
namespace with one interface, ``eth0``, a veth whose other end is a port of a bridge in a
switch namespace of its own; the hosts are addressed ``SUBNET.N/24`` in the order given.
Nothing is made in the machine's own namespace (both ends of each veth are created in place),
so hosts of two harnesses never meet, and a link is cut by setting the host's switch port
down. Needs root and iproute2's ``ip``."""

from __future__ import annotations

import shutil
import subprocess
import uuid
from collections.abc import Sequence
from dataclasses import dataclass
from types import TracebackType

SUBNET = "10.77.0"  # inside the harness's own switch: it can collide with nothing
PREFIX_LEN = 24
BRIDGE = "br0"
HOST_IF = "eth0"
IP_TIMEOUT_S = 10.0
NAMESPACE_PREFIX = "rn"  # namespaces are rn-TAG-HOST, the switch rn-TAG-sw


class NetnsError(RuntimeError):
    """A namespace, link or address that ``ip`` could not make, with what it said."""


def ip(*argv: str) -> None:
    """Run ``ip ARGV``; NetnsError with its message if it fails."""
    result = subprocess.run(
        ["ip", *argv], capture_output=True, text=True, timeout=IP_TIMEOUT_S, check=False
    )
    if result.returncode != 0:
        raise NetnsError(f"ip {' '.join(argv)}: {result.stderr.strip() or result.returncode}")


def unavailable() -> str | None:
    """Why this machine cannot make network namespaces (no ``ip``, not root), else None."""
    if shutil.which("ip") is None:
        return "no `ip` command (iproute2) on this machine"
    probe = f"{NAMESPACE_PREFIX}-probe-{uuid.uuid4().hex[:6]}"
    try:
        ip("netns", "add", probe)
    except NetnsError as exc:
        return f"cannot make a network namespace (root is needed): {exc}"
    ip("netns", "del", probe)
    return None


@dataclass(frozen=True)
class Host:
    name: str
    netns: str
    address: str  # on eth0
    port: str  # its bridge port in the switch namespace

    def argv(self, argv: Sequence[str]) -> list[str]:
        """``argv`` run inside this host."""
        return ["ip", "netns", "exec", self.netns, *argv]


class Hosts:
    """``with Hosts(["robot", "control"]) as hosts:`` the namespaces, wired to one switch, and
    gone afterwards (with every link in them)."""

    def __init__(self, names: Sequence[str], tag: str | None = None) -> None:
        if len(set(names)) != len(names) or not names:
            raise ValueError(f"hosts {list(names)}: expected distinct names")
        tag = tag or uuid.uuid4().hex[:6]
        self.switch = f"{NAMESPACE_PREFIX}-{tag}-sw"
        self.hosts = {
            name: Host(name, f"{NAMESPACE_PREFIX}-{tag}-{name}", f"{SUBNET}.{i + 1}", f"p{i}")
            for i, name in enumerate(names)
        }
        self._made: list[str] = []

    def __getitem__(self, name: str) -> Host:
        return self.hosts[name]

    def __enter__(self) -> Hosts:
        try:
            self._netns(self.switch)
            ip("-n", self.switch, "link", "add", BRIDGE, "type", "bridge")
            ip("-n", self.switch, "link", "set", BRIDGE, "up")
            for host in self.hosts.values():
                self._wire(host)
        except BaseException:
            self.close()
            raise
        return self

    def _netns(self, name: str) -> None:
        ip("netns", "add", name)
        self._made.append(name)
        ip("-n", name, "link", "set", "lo", "up")

    def _wire(self, host: Host) -> None:
        self._netns(host.netns)
        ip(
            *("link", "add", HOST_IF, "netns", host.netns, "type", "veth"),
            *("peer", "name", host.port, "netns", self.switch),
        )
        ip("-n", self.switch, "link", "set", host.port, "master", BRIDGE, "up")
        ip("-n", host.netns, "addr", "add", f"{host.address}/{PREFIX_LEN}", "dev", HOST_IF)
        ip("-n", host.netns, "link", "set", HOST_IF, "up")

    def cut(self, name: str) -> None:
        """Cut ``name``'s link (its switch port down): its packets go nowhere."""
        ip("-n", self.switch, "link", "set", self.hosts[name].port, "down")

    def mend(self, name: str) -> None:
        ip("-n", self.switch, "link", "set", self.hosts[name].port, "up")

    def close(self) -> None:
        """Delete every namespace made (their veths go with them)."""
        for name in reversed(self._made):
            ip("netns", "del", name)
        self._made.clear()

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()
