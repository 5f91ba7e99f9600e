"""The secure deployment's Zenoh configurations (``up --secure DIR``, docs/security.md): TLS
with mutual authentication on every link, every session a client of the router (so all
traffic passes its access control: peers would talk to each other directly, past it), and an
access-control list that denies by default.

Who may do what (a subject is a certificate's common name, deploy/certs.py):

- every identity may receive what the router sends it and may subscribe, query and watch
  liveliness in the namespace (a robot's data is not secret from its own services or its
  operator's laptop);
- a service may put only its own output keys (common.topics.PUBLISHED_BY: the mixer alone
  ``cmd_vel`` and the head command, the sim only the sensors, the clock and the truth), hold
  only its own liveliness token and answer only its own info queries;
- the launcher (``up``) and the viewer (a laptop: ``list``, ``echo``, ``hz``, ``view``,
  ``record``) put nothing.

A denied put is dropped by the router without a word to the publisher
(docs/design.md#transport): the viewer's ``cmd_vel`` never reaches the sim. Pure:
configurations as dicts, written by the callers.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from common.topics import PUBLISHED_BY, TOPICS, info_key, liveliness_key
from deploy.router import CONFIG_DIR
from deploy.services import OPTIONAL_MODULES, SERVICE_MODULES

ROUTER = "router"
LAUNCHER = "launcher"  # `up`: waits for the services' tokens, asks their info
VIEWER = "viewer"  # a laptop: list, echo, hz, view, record
IDENTITIES = (ROUTER, *SERVICE_MODULES, *OPTIONAL_MODULES, LAUNCHER, VIEWER)
SHIPPED_ROUTER_CONFIG = CONFIG_DIR / "secure-router.json5"  # namespace tiago, certs in certs/
PROTOCOL = "tls"
LEASE_MS = 2000  # as the plain configs: a hung session's token goes in ~2 s (docs/design.md)
# what any identity may receive (egress: from the router to it) in the namespace
RECEIVE = (
    "put",
    "delete",
    "declare_subscriber",
    "declare_queryable",
    "query",
    "reply",
    "liveliness_token",
    "declare_liveliness_subscriber",
    "liveliness_query",
)
# what any identity may ask (ingress: from it to the router) in the namespace
OBSERVE = ("declare_subscriber", "query", "declare_liveliness_subscriber", "liveliness_query")
OBSERVERS = (LAUNCHER, VIEWER)


def _tls(certs: Path, identity: str, side: str) -> dict[str, Any]:
    return {
        "root_ca_certificate": str(certs / "ca.pem"),
        "enable_mtls": True,
        f"{side}_private_key": str(certs / f"{identity}.key"),
        f"{side}_certificate": str(certs / f"{identity}.pem"),
    }


def _rule(rule_id: str, messages: tuple[str, ...], flow: str, keys: list[str]) -> dict[str, Any]:
    return {
        "id": rule_id,
        "messages": list(messages),
        "flows": [flow],
        "permission": "allow",
        "key_exprs": keys,
    }


def access_control(namespace: str) -> dict[str, Any]:
    """The router's access-control list for the services of ``namespace``."""
    everything = [f"{namespace}/**"]
    rules = [
        _rule("receive", RECEIVE, "egress", everything),
        _rule("observe", OBSERVE, "ingress", everything),
    ]
    policies = []
    for service, topics in PUBLISHED_BY.items():
        rules += [
            _rule(
                f"{service}-put", ("put",), "ingress", [TOPICS[t].key(namespace) for t in topics]
            ),
            _rule(
                f"{service}-alive",
                ("liveliness_token",),
                "ingress",
                [liveliness_key(namespace, service)],
            ),
            _rule(
                f"{service}-info",
                ("declare_queryable", "reply"),
                "ingress",
                [info_key(namespace, service)],
            ),
        ]
        policies.append(
            {
                "rules": [
                    "receive",
                    "observe",
                    f"{service}-put",
                    f"{service}-alive",
                    f"{service}-info",
                ],
                "subjects": [service],
            }
        )
    policies.append({"rules": ["receive", "observe"], "subjects": list(OBSERVERS)})
    subjects = [{"id": s, "cert_common_names": [s]} for s in (*PUBLISHED_BY, *OBSERVERS)]
    return {
        "enabled": True,
        "default_permission": "deny",
        "rules": rules,
        "subjects": subjects,
        "policies": policies,
    }


def router_config(certs: Path, listen: str, namespace: str) -> dict[str, Any]:
    """The router's: listening on ``listen`` (a ``tls/HOST:PORT`` endpoint), mTLS, the ACL."""
    return {
        "mode": "router",
        "listen": {"endpoints": [listen]},
        "scouting": {"multicast": {"enabled": False}, "gossip": {"enabled": False}},
        "transport": {
            "link": {"tx": {"lease": LEASE_MS}, "tls": _tls(certs, ROUTER, "listen")},
        },
        "access_control": access_control(namespace),
    }


def client_config(certs: Path, identity: str) -> dict[str, Any]:
    """A client session of ``identity`` (the router's endpoint goes on the command line)."""
    return {
        "mode": "client",
        "scouting": {"multicast": {"enabled": False}, "gossip": {"enabled": False}},
        "transport": {
            "link": {"tx": {"lease": LEASE_MS}, "tls": _tls(certs, identity, "connect")},
        },
    }


def write(path: Path, config: dict[str, Any]) -> Path:
    """``config`` as a JSON file (JSON is JSON5), which ``--config`` takes."""
    path.write_text(json.dumps(config, indent=2) + "\n")
    return path


def endpoint(host: str, port: int) -> str:
    return f"{PROTOCOL}/{host}:{port}"
