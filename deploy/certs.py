"""``reactive-nav certs DIR``: a certificate authority and one certificate per identity, for the
secure deployment (``up --secure DIR``, docs/security.md).

Writes ``ca.pem`` (the authority every session trusts), ``ca.key`` (keep it off the robot once
the certificates are made) and, per identity, ``NAME.pem`` and ``NAME.key``: the router's, each
service's, the launcher's (``up`` itself, which only watches) and the remote laptop's
(``viewer``); and for each but the router ``NAME.json5``, its Zenoh client configuration
(``reactive-nav list --config DIR/viewer.json5 --mode client --connect tls/ROBOT:7447``).
A certificate's common name is its identity: the router's access-control list names its
subjects by it. The router's certificate holds the names and addresses the others reach it by
(``--router-host``, repeatable; localhost and 127.0.0.1 always), since a client checks them.
Keys are EC P-256, readable by their owner only.
"""

from __future__ import annotations

import argparse
import datetime
import ipaddress
import os
import sys
from collections.abc import Sequence
from pathlib import Path

from cryptography import x509
from cryptography.hazmat.primitives import hashes, serialization
from cryptography.hazmat.primitives.asymmetric import ec
from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID

from deploy import secure
from deploy.secure import IDENTITIES, ROUTER

LOCAL_NAMES = ("localhost", "127.0.0.1")
VALID_DAYS = 365
CA_NAME = "reactive-nav CA"
KEY_MODE = 0o600


def _key() -> ec.EllipticCurvePrivateKey:
    return ec.generate_private_key(ec.SECP256R1())


def _name(common_name: str) -> x509.Name:
    return x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, common_name)])


def _alt_names(hosts: Sequence[str]) -> x509.SubjectAlternativeName:
    names: list[x509.GeneralName] = []
    for host in hosts:
        try:
            names.append(x509.IPAddress(ipaddress.ip_address(host)))
        except ValueError:
            names.append(x509.DNSName(host))
    return x509.SubjectAlternativeName(names)


def _write_key(path: Path, key: ec.EllipticCurvePrivateKey) -> None:
    data = key.private_bytes(
        serialization.Encoding.PEM,
        serialization.PrivateFormat.PKCS8,
        serialization.NoEncryption(),
    )
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, KEY_MODE)
    with os.fdopen(fd, "wb") as f:
        f.write(data)


def _write_cert(path: Path, cert: x509.Certificate) -> None:
    path.write_bytes(cert.public_bytes(serialization.Encoding.PEM))


def make_authority(
    directory: Path, now: datetime.datetime
) -> tuple[ec.EllipticCurvePrivateKey, x509.Certificate]:
    key = _key()
    cert = (
        x509.CertificateBuilder()
        .subject_name(_name(CA_NAME))
        .issuer_name(_name(CA_NAME))
        .public_key(key.public_key())
        .serial_number(x509.random_serial_number())
        .not_valid_before(now - datetime.timedelta(minutes=5))
        .not_valid_after(now + datetime.timedelta(days=VALID_DAYS))
        .add_extension(x509.BasicConstraints(ca=True, path_length=0), critical=True)
        .add_extension(
            x509.KeyUsage(
                digital_signature=True,
                content_commitment=False,
                key_encipherment=False,
                data_encipherment=False,
                key_agreement=False,
                key_cert_sign=True,
                crl_sign=True,
                encipher_only=False,
                decipher_only=False,
            ),
            critical=True,
        )
        .sign(key, hashes.SHA256())
    )
    _write_key(directory / "ca.key", key)
    _write_cert(directory / "ca.pem", cert)
    return key, cert


def make_identity(
    directory: Path,
    name: str,
    authority: tuple[ec.EllipticCurvePrivateKey, x509.Certificate],
    hosts: Sequence[str],
    now: datetime.datetime,
) -> None:
    """``NAME.key`` and ``NAME.pem``, signed by ``authority``, for ``hosts`` (its DNS names and
    addresses, as a TLS server and client both)."""
    ca_key, ca_cert = authority
    key = _key()
    cert = (
        x509.CertificateBuilder()
        .subject_name(_name(name))
        .issuer_name(ca_cert.subject)
        .public_key(key.public_key())
        .serial_number(x509.random_serial_number())
        .not_valid_before(now - datetime.timedelta(minutes=5))
        .not_valid_after(now + datetime.timedelta(days=VALID_DAYS))
        .add_extension(x509.BasicConstraints(ca=False, path_length=None), critical=True)
        .add_extension(_alt_names(hosts), critical=False)
        .add_extension(
            x509.ExtendedKeyUsage(
                [ExtendedKeyUsageOID.SERVER_AUTH, ExtendedKeyUsageOID.CLIENT_AUTH]
            ),
            critical=False,
        )
        .sign(ca_key, hashes.SHA256())
    )
    _write_key(directory / f"{name}.key", key)
    _write_cert(directory / f"{name}.pem", cert)


def make_certs(
    directory: Path, router_hosts: Sequence[str] = (), identities: Sequence[str] = IDENTITIES
) -> list[str]:
    """A new authority and a certificate for each of ``identities`` in the new ``directory``
    (FileExistsError if it exists: a CA is never overwritten); the files written."""
    directory.mkdir(parents=True, exist_ok=False)
    now = datetime.datetime.now(datetime.UTC)
    authority = make_authority(directory, now)
    hosts = [*LOCAL_NAMES, *(h for h in router_hosts if h not in LOCAL_NAMES)]
    for name in identities:
        make_identity(directory, name, authority, hosts, now)
        if name != ROUTER:
            secure.write(
                directory / f"{name}.json5", secure.client_config(directory.resolve(), name)
            )
    return sorted(p.name for p in directory.iterdir())


def main(argv: Sequence[str], command: str = "certs") -> int:
    p = argparse.ArgumentParser(
        prog=f"reactive-nav {command}",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("directory", type=Path, metavar="DIR", help="a new directory for them")
    p.add_argument(
        "--router-host",
        action="append",
        default=[],
        metavar="HOST",
        help="a name or address the router is reached by (repeatable)",
    )
    args = p.parse_args(argv)
    try:
        written = make_certs(args.directory, args.router_host)
    except FileExistsError:
        print(
            f"reactive-nav {command}: {args.directory} exists; a CA is never overwritten",
            file=sys.stderr,
        )
        return 2
    print(f"{args.directory}: {', '.join(written)}")
    return 0
