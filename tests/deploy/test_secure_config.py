"""The secure deployment's configurations, without a network (issue 13, item 3): the ACL
denies by default and lets only the mixer put the base's and the head's commands, the viewer
and the launcher put nothing, every session is a client with mTLS; `reactive-nav certs` makes
an authority and a certificate per identity, each named by its common name; the shipped
deploy/zenoh/secure-router.json5 is what `up --secure` generates."""

from __future__ import annotations

import json
import stat
from pathlib import Path

import pytest
import zenoh
from cryptography import x509
from cryptography.x509.oid import NameOID

from common.topics import PUBLISHED_BY, TOPICS
from deploy import certs, secure

NS = "tiago"


def puts_allowed(acl: dict, subject: str) -> set[str]:
    rules = {r["id"]: r for r in acl["rules"]}
    granted = [r for p in acl["policies"] if subject in p["subjects"] for r in p["rules"]]
    return {
        key
        for rule_id in granted
        if "put" in rules[rule_id]["messages"] and rules[rule_id]["flows"] == ["ingress"]
        for key in rules[rule_id]["key_exprs"]
    }


def test_only_the_mixer_may_drive_and_the_observers_put_nothing() -> None:
    acl = secure.access_control(NS)
    assert acl["enabled"] is True and acl["default_permission"] == "deny"
    drive = {TOPICS["cmd_vel"].key(NS), TOPICS["head_command"].key(NS)}
    who_drives = {s["id"] for s in acl["subjects"] if puts_allowed(acl, s["id"]) & drive}
    assert who_drives == {"mixer"}
    assert puts_allowed(acl, secure.VIEWER) == set()
    assert puts_allowed(acl, secure.LAUNCHER) == set()
    assert puts_allowed(acl, "sim") == {TOPICS[t].key(NS) for t in PUBLISHED_BY["sim"]}
    assert TOPICS["truth"].key(NS) in puts_allowed(acl, "sim")


def test_every_topic_has_a_publisher_and_every_subject_its_certificate_name() -> None:
    published = {t for topics in PUBLISHED_BY.values() for t in topics}
    assert published == set(TOPICS)
    acl = secure.access_control(NS)
    assert all(s["cert_common_names"] == [s["id"]] for s in acl["subjects"])


def test_sessions_are_clients_with_mutual_tls(tmp_path: Path) -> None:
    client = secure.client_config(tmp_path, "mixer")
    assert client["mode"] == "client"
    assert client["scouting"] == {"multicast": {"enabled": False}, "gossip": {"enabled": False}}
    tls = client["transport"]["link"]["tls"]
    assert tls["enable_mtls"] is True
    assert tls["connect_certificate"] == str(tmp_path / "mixer.pem")
    router = secure.router_config(tmp_path, "tls/0.0.0.0:7447", NS)
    assert router["listen"]["endpoints"] == ["tls/0.0.0.0:7447"]
    assert router["transport"]["link"]["tls"]["listen_private_key"] == str(tmp_path / "router.key")


def test_the_shipped_router_config_is_the_generated_one() -> None:
    path = secure.SHIPPED_ROUTER_CONFIG
    text = "\n".join(line for line in path.read_text().splitlines() if not line.startswith("//"))
    assert json.loads(text) == secure.router_config(Path("certs"), "tls/0.0.0.0:7447", NS)
    zenoh.Config.from_file(str(path))  # and Zenoh takes it


def test_certs_names_each_identity_and_keeps_the_keys_private(tmp_path: Path) -> None:
    written = certs.make_certs(tmp_path / "c", router_hosts=["robot.local", "10.0.0.2"])
    assert {"ca.pem", "ca.key", "router.pem", "viewer.json5"} <= set(written)
    ca = x509.load_pem_x509_certificate((tmp_path / "c" / "ca.pem").read_bytes())
    for name in secure.IDENTITIES:
        cert = x509.load_pem_x509_certificate((tmp_path / "c" / f"{name}.pem").read_bytes())
        assert cert.subject.get_attributes_for_oid(NameOID.COMMON_NAME)[0].value == name
        cert.verify_directly_issued_by(ca)
        mode = (tmp_path / "c" / f"{name}.key").stat().st_mode
        assert stat.S_IMODE(mode) == 0o600
    router = x509.load_pem_x509_certificate((tmp_path / "c" / "router.pem").read_bytes())
    names = router.extensions.get_extension_for_class(x509.SubjectAlternativeName).value
    assert {"localhost", "robot.local"} <= set(names.get_values_for_type(x509.DNSName))
    assert {str(a) for a in names.get_values_for_type(x509.IPAddress)} == {"127.0.0.1", "10.0.0.2"}


def test_certs_never_overwrites_an_authority(tmp_path: Path) -> None:
    certs.make_certs(tmp_path / "c", identities=["viewer"])
    with pytest.raises(FileExistsError):
        certs.make_certs(tmp_path / "c")
    assert certs.main([str(tmp_path / "c")]) == 2
