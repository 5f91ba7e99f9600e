"""The secure deployment (issue 13, item 3): `up --secure` with certificates from
`reactive-nav certs`, on real processes (supervisord, the router, every service) and real Zenoh
TLS. A session without a certificate, with one of another authority, or over plain TCP cannot
connect; the viewer identity receives the scans, but its cmd_vel (1e9 m/s, at 100 Hz) never
reaches anyone, the sim least of all; every service puts only the keys the ACL gives it."""

from __future__ import annotations

import json
import threading
import time
import uuid
from collections.abc import Iterator
from pathlib import Path

import pytest
import zenoh

from common.messages import Header, Twist
from common.topics import PUBLISHED_BY, TOPICS, info_key
from deploy import secure, supervise
from deploy.certs import make_certs
from deploy.launch import LOOPBACK, free_port
from deploy.services import SERVICE_MODULES

pytestmark = pytest.mark.xdist_group("pipeline")  # real processes: one pipeline at a time
SCENARIO = "empty"  # the lightest scene: the tag alone
HOSTILE_V = 1e9  # m/s: what the viewer sends on cmd_vel; the sim would clamp (and count) it
HOSTILE_RATE_HZ = 100
HOSTILE_S = 2.0
RECEIVE_TIMEOUT_S = 15.0
QUERY_TIMEOUT_S = 5.0


class Secure:
    def __init__(self, certs: Path, other: Path, port: int, namespace: str) -> None:
        self.certs, self.other, self.port, self.namespace = certs, other, port, namespace

    @property
    def endpoint(self) -> str:
        return secure.endpoint(LOOPBACK, self.port)

    def session(self, identity: str, certs: Path | None = None) -> zenoh.Session:
        conf = zenoh.Config.from_file(str((certs or self.certs) / f"{identity}.json5"))
        conf.insert_json5("connect/endpoints", json.dumps([self.endpoint]))
        return zenoh.open(conf)

    def key(self, topic: str) -> str:
        return TOPICS[topic].key(self.namespace)


@pytest.fixture(scope="module")
def deployed(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Secure]:
    root = tmp_path_factory.mktemp("secure")
    make_certs(root / "certs")
    make_certs(root / "other", identities=["viewer", "mixer"])  # another authority's
    run_dir = supervise.RunDir(root / "run")
    secured = Secure(root / "certs", root / "other", free_port(), f"test_{uuid.uuid4().hex[:10]}")
    argv = [
        "--scenario",
        SCENARIO,
        "--run-dir",
        str(run_dir.root),
        "--port",
        str(secured.port),
        "--host",
        LOOPBACK,
        "--namespace",
        secured.namespace,
        "--secure",
        str(secured.certs),
    ]
    try:
        assert supervise.main(argv, "up") == 0
        yield secured
    finally:
        supervise.down(run_dir)


def refused(conf: zenoh.Config) -> str:
    with pytest.raises(zenoh.ZError) as caught:
        zenoh.open(conf).close()
    return str(caught.value)


def test_a_session_without_a_certificate_cannot_connect(deployed: Secure) -> None:
    conf = zenoh.Config()
    conf.insert_json5("mode", '"client"')
    conf.insert_json5("connect/endpoints", json.dumps([deployed.endpoint]))
    conf.insert_json5("scouting/multicast/enabled", "false")
    conf.insert_json5(
        "transport/link/tls/root_ca_certificate", json.dumps(str(deployed.certs / "ca.pem"))
    )
    assert "Unable to connect" in refused(conf)


def test_a_certificate_of_another_authority_is_refused(deployed: Secure) -> None:
    conf = zenoh.Config.from_file(str(deployed.other / "mixer.json5"))
    conf.insert_json5(  # it trusts the router's authority: only its own certificate is wrong
        "transport/link/tls/root_ca_certificate", json.dumps(str(deployed.certs / "ca.pem"))
    )
    conf.insert_json5("connect/endpoints", json.dumps([deployed.endpoint]))
    assert "Unable to connect" in refused(conf)


def test_plain_tcp_is_refused(deployed: Secure) -> None:
    conf = zenoh.Config()
    conf.insert_json5("mode", '"client"')
    conf.insert_json5("connect/endpoints", json.dumps([f"tcp/{LOOPBACK}:{deployed.port}"]))
    conf.insert_json5("scouting/multicast/enabled", "false")
    assert "Unable to connect" in refused(conf)


def test_the_viewer_sees_the_scans_but_cannot_drive(deployed: Secure) -> None:
    scans = threading.Event()
    seen_v: list[float] = []
    with deployed.session(secure.VIEWER) as viewer, deployed.session(secure.LAUNCHER) as watcher:
        viewer.declare_subscriber(deployed.key("scan"), lambda _: scans.set())
        watcher.declare_subscriber(
            deployed.key("cmd_vel"),
            lambda s: seen_v.append(Twist.decode(s.payload.to_bytes()).linear.x),
        )
        assert scans.wait(RECEIVE_TIMEOUT_S), "the viewer received no scan"
        publisher = viewer.declare_publisher(deployed.key("cmd_vel"))
        hostile = Twist.planar(Header(), HOSTILE_V, 0.0).encode()
        for _ in range(round(HOSTILE_RATE_HZ * HOSTILE_S)):
            publisher.put(hostile)
            time.sleep(1 / HOSTILE_RATE_HZ)
        sim_info = query_info(watcher, deployed.namespace, "sim")
    assert seen_v, "the mixer's commands did not reach the watcher"
    assert HOSTILE_V not in seen_v  # the router dropped every one of the viewer's
    assert sim_info["clamped"] == {}  # the sim never had a command past its limits


def test_each_service_puts_only_what_the_acl_gives_it(deployed: Secure) -> None:
    with deployed.session(secure.LAUNCHER) as watcher:
        for name in SERVICE_MODULES:
            published = set(query_info(watcher, deployed.namespace, name)["publishes"])
            allowed = {TOPICS[t].key(deployed.namespace) for t in PUBLISHED_BY[name]}
            assert published and published <= allowed, name


def query_info(session: zenoh.Session, namespace: str, service: str) -> dict:
    replies = list(session.get(info_key(namespace, service), timeout=QUERY_TIMEOUT_S))
    oks = [r.ok for r in replies if r.ok is not None]
    assert oks, f"no info from {service}"
    return json.loads(oks[0].payload.to_bytes())
