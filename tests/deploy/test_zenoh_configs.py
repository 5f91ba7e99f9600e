"""The shipped Zenoh configurations (deploy/zenoh/*.json5): each loads, says what the README
says, and works: a router from router.json5, a peer from one-host.json5 and a client from
multi-host-client.json5 see each other's liveliness tokens."""

from __future__ import annotations

import argparse
import json
from collections.abc import Iterator
from pathlib import Path

import pytest
import zenoh

from common.liveliness import Liveliness
from common.node import zenoh_config
from common.topics import liveliness_key
from deploy.launch import endpoint, free_port
from deploy.router import CONFIG_DIR, DEFAULT_LISTEN, ROUTER_CONFIG, router_config
from deploy.secure import SHIPPED_ROUTER_CONFIG
from deploy.supervise import MULTI_HOST_CONFIG, ONE_HOST_CONFIG

SERVICE_CONFIGS = (ONE_HOST_CONFIG, MULTI_HOST_CONFIG)
LEASE_MS = 2000  # docs/design.md#transport: a hung node noticed in ~2 s
ALIVE_TIMEOUT_S = 5.0


def get(config: zenoh.Config, key: str) -> object:
    return json.loads(config.get_json(key))


def service_args(config_file: Path, mode: str, connect: str) -> argparse.Namespace:
    """A service's connection flags with ``--config config_file``."""
    listen = ["tcp/127.0.0.1:0"] if mode == "peer" else []
    return argparse.Namespace(
        mode=mode,
        connect=[connect],
        listen=listen,
        config=config_file,
        cfg=[],
        multicast_scouting=False,
    )


def test_every_shipped_file_is_tested() -> None:
    shipped = [
        ROUTER_CONFIG,
        *SERVICE_CONFIGS,
        SHIPPED_ROUTER_CONFIG,
    ]  # the last: test_secure_config
    assert sorted(CONFIG_DIR.glob("*.json5")) == sorted(shipped)


def test_router_config() -> None:
    config = zenoh.Config.from_file(str(ROUTER_CONFIG))
    assert get(config, "mode") == "router"
    assert get(config, "listen/endpoints") == [DEFAULT_LISTEN]
    assert get(config, "scouting/multicast/enabled") is False


@pytest.mark.parametrize("path", SERVICE_CONFIGS, ids=lambda p: p.name)
def test_service_configs_scout_nothing_and_announce_a_short_lease(path: Path) -> None:
    config = zenoh.Config.from_file(str(path))
    assert get(config, "scouting/multicast/enabled") is False
    assert get(config, "transport/link/tx/lease") == LEASE_MS


def test_one_host_peer_joins_on_loopback_only() -> None:
    config = zenoh.Config.from_file(str(ONE_HOST_CONFIG))
    assert get(config, "mode") == "peer"
    assert get(config, "connect/endpoints") == ["tcp/127.0.0.1:7447"]
    assert get(config, "listen/endpoints") == ["tcp/127.0.0.1:0"]


def test_multi_host_client_takes_the_router_from_the_command_line() -> None:
    config = zenoh.Config.from_file(str(MULTI_HOST_CONFIG))
    assert get(config, "mode") == "client"
    assert get(config, "connect/endpoints") == []


def test_router_config_defaults_and_overrides() -> None:
    assert get(router_config([]), "listen/endpoints") == [DEFAULT_LISTEN]
    from_file = router_config([], ROUTER_CONFIG)
    assert get(from_file, "listen/endpoints") == [DEFAULT_LISTEN]
    overridden = router_config(["tcp/127.0.0.1:7999"], ROUTER_CONFIG)
    assert get(overridden, "listen/endpoints") == ["tcp/127.0.0.1:7999"]
    for config in (from_file, overridden):
        assert get(config, "mode") == "router"
        assert get(config, "scouting/multicast/enabled") is False


@pytest.fixture
def file_router() -> Iterator[str]:
    """A router from router.json5, on a free loopback port instead of 0.0.0.0:7447."""
    connect = endpoint(free_port())
    with zenoh.open(router_config([connect], ROUTER_CONFIG)):
        yield connect


def test_a_peer_and_a_client_from_the_files_meet_through_the_router(
    file_router: str, namespace: str
) -> None:
    peer = zenoh.open(zenoh_config(service_args(ONE_HOST_CONFIG, "peer", file_router)))
    client = zenoh.open(zenoh_config(service_args(MULTI_HOST_CONFIG, "client", file_router)))
    with peer, client:
        peer_token = peer.liveliness().declare_token(liveliness_key(namespace, "peer"))
        client_token = client.liveliness().declare_token(liveliness_key(namespace, "client"))
        for session in (peer, client):
            liveliness = Liveliness(session, namespace)
            try:
                assert liveliness.wait_for(["peer", "client"], ALIVE_TIMEOUT_S) == set()
            finally:
                liveliness.close()
        peer_token.undeclare()
        client_token.undeclare()
