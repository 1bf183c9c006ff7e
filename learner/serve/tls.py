"""TLS for ``mpo serve``'s front: a certificate and key read from PEM files, or a
self-signed pair made at start (for a loopback or test deployment, where no CA exists).

A pair travels as bytes (``TlsPair``) in the Serve application's arguments, as the models
do, so the node that runs the front needs no copy of the files. A client trusts the front
by its certificate (``PolicyClient(..., tls_ca=cert.pem)``): for the self-signed pair,
the ``cert.pem`` that ``write_self_signed`` leaves beside the export.
"""

from __future__ import annotations

import datetime
import ipaddress
import os
from dataclasses import dataclass
from pathlib import Path

from learner.contract.config import ConfigError

SELF_SIGNED_DAYS = 30


@dataclass(frozen=True)
class TlsPair:
    cert: bytes  # PEM
    key: bytes  # PEM, unencrypted


def read_pair(cert_file: Path, key_file: Path) -> TlsPair:
    """The PEM files, checked to look like a certificate and a private key."""
    pair = []
    for path, marker in ((cert_file, b"CERTIFICATE"), (key_file, b"PRIVATE KEY")):
        try:
            data = Path(path).read_bytes()
        except OSError as err:
            raise ConfigError(f"TLS: cannot read {path}: {err.strerror}") from None
        if b"-----BEGIN " not in data or marker not in data:
            raise ConfigError(f"TLS: {path} holds no PEM {marker.decode().lower()}")
        pair.append(data)
    return TlsPair(*pair)


def self_signed(hosts: list[str], days: int = SELF_SIGNED_DAYS) -> TlsPair:
    """A new EC P-256 key and a self-signed certificate for ``hosts`` (names or IP
    addresses, as subject alternative names; the first is the common name)."""
    from cryptography import x509
    from cryptography.hazmat.primitives import hashes, serialization
    from cryptography.hazmat.primitives.asymmetric import ec
    from cryptography.x509.oid import NameOID

    if not hosts:
        raise ValueError("self_signed: no host to sign for")
    names = []
    for host in dict.fromkeys(hosts):  # once each, in order
        try:
            names.append(x509.IPAddress(ipaddress.ip_address(host)))
        except ValueError:
            names.append(x509.DNSName(host))
    key = ec.generate_private_key(ec.SECP256R1())
    subject = x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, hosts[0])])
    now = datetime.datetime.now(datetime.UTC)
    cert = (
        x509.CertificateBuilder()
        .subject_name(subject)
        .issuer_name(subject)
        .public_key(key.public_key())
        .serial_number(x509.random_serial_number())
        .not_valid_before(now - datetime.timedelta(minutes=5))
        .not_valid_after(now + datetime.timedelta(days=days))
        .add_extension(x509.SubjectAlternativeName(names), critical=False)
        .add_extension(x509.BasicConstraints(ca=True, path_length=None), critical=True)
        .sign(key, hashes.SHA256())
    )
    return TlsPair(
        cert.public_bytes(serialization.Encoding.PEM),
        key.private_bytes(
            serialization.Encoding.PEM,
            serialization.PrivateFormat.PKCS8,
            serialization.NoEncryption(),
        ),
    )


def serve_hosts(host: str) -> list[str]:
    """The names a self-signed front's certificate covers: loopback, and ``host`` when it
    is a particular interface (not 0.0.0.0 or ::)."""
    hosts = ["localhost", "127.0.0.1", "::1"]
    if host not in ("", "0.0.0.0", "::"):
        hosts.insert(0, host)
    return hosts


def write_self_signed(folder: Path, host: str) -> tuple[TlsPair, Path]:
    """A self-signed pair for ``host``, its certificate written to ``folder/tls/cert.pem``
    (what clients trust) and its key to ``folder/tls/key.pem`` (mode 0600). Returns the
    pair and the certificate's path."""
    pair = self_signed(serve_hosts(host))
    out = Path(folder) / "tls"
    out.mkdir(parents=True, exist_ok=True)
    (out / "cert.pem").write_bytes(pair.cert)
    key_path = out / "key.pem"
    fd = os.open(key_path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    with os.fdopen(fd, "wb") as f:
        f.write(pair.key)
    os.chmod(key_path, 0o600)
    return pair, out / "cert.pem"
