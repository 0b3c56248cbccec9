"""Zenoh's own security for a mesh: a test PKI for mutual TLS, and the configuration
overrides that turn on mTLS and username/password authentication on routers and clients.

Credentials live in files (certificates, keys, a ``user:password`` dictionary) or the
environment; nothing secret goes on a command line. ``gcf-mesh certs DIR`` writes a test CA
and certificates with :func:`make_test_pki`; they are for tests and trials on one's own
machines, not for production.
"""

from __future__ import annotations

import datetime
import ipaddress
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

__all__ = [
    "PASSWORD_ENV",
    "USER_ENV",
    "Pki",
    "client_overrides",
    "make_test_pki",
    "tls_client",
    "tls_router",
    "usrpwd_client",
    "usrpwd_router",
]


@dataclass(frozen=True)
class Pki:
    """Paths of a test PKI: the CA certificate, and a certificate and key per name."""

    ca: Path
    certs: dict[str, Path]
    keys: dict[str, Path]


def make_test_pki(
    folder: str | Path,
    names: Sequence[str],
    hosts: Sequence[str] = ("127.0.0.1", "localhost"),
    days: int = 30,
) -> Pki:
    """Write a CA and one certificate per name (valid for ``hosts``) as PEM under ``folder``.

    Keys are EC P-256, written with mode 0600.
    """
    from cryptography import x509
    from cryptography.hazmat.primitives import hashes, serialization
    from cryptography.hazmat.primitives.asymmetric import ec
    from cryptography.x509.oid import NameOID

    out = Path(folder)
    out.mkdir(parents=True, exist_ok=True)
    now = datetime.datetime.now(datetime.timezone.utc)

    def key_file(path: Path, key: ec.EllipticCurvePrivateKey) -> None:
        path.write_bytes(
            key.private_bytes(
                serialization.Encoding.PEM,
                serialization.PrivateFormat.PKCS8,
                serialization.NoEncryption(),
            )
        )
        path.chmod(0o600)

    ca_key = ec.generate_private_key(ec.SECP256R1())
    ca_name = x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, "gcf-mesh test CA")])
    ca_cert = (
        x509.CertificateBuilder()
        .subject_name(ca_name)
        .issuer_name(ca_name)
        .public_key(ca_key.public_key())
        .serial_number(x509.random_serial_number())
        .not_valid_before(now - datetime.timedelta(minutes=5))
        .not_valid_after(now + datetime.timedelta(days=days))
        .add_extension(x509.BasicConstraints(ca=True, path_length=None), critical=True)
        .add_extension(
            x509.KeyUsage(
                digital_signature=True,
                key_cert_sign=True,
                crl_sign=True,
                content_commitment=False,
                key_encipherment=False,
                data_encipherment=False,
                key_agreement=False,
                encipher_only=False,
                decipher_only=False,
            ),
            critical=True,
        )
        .sign(ca_key, hashes.SHA256())
    )
    ca_path = out / "ca.pem"
    ca_path.write_bytes(ca_cert.public_bytes(serialization.Encoding.PEM))
    key_file(out / "ca-key.pem", ca_key)

    sans: list[x509.GeneralName] = []
    for host in hosts:
        try:
            sans.append(x509.IPAddress(ipaddress.ip_address(host)))
        except ValueError:
            sans.append(x509.DNSName(host))
    certs: dict[str, Path] = {}
    keys: dict[str, Path] = {}
    for name in names:
        key = ec.generate_private_key(ec.SECP256R1())
        cert = (
            x509.CertificateBuilder()
            .subject_name(x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, name)]))
            .issuer_name(ca_name)
            .public_key(key.public_key())
            .serial_number(x509.random_serial_number())
            .not_valid_before(now - datetime.timedelta(minutes=5))
            .not_valid_after(now + datetime.timedelta(days=days))
            .add_extension(x509.SubjectAlternativeName(sans), critical=False)
            .add_extension(x509.BasicConstraints(ca=False, path_length=None), critical=True)
            .sign(ca_key, hashes.SHA256())
        )
        certs[name] = out / f"{name}.pem"
        certs[name].write_bytes(cert.public_bytes(serialization.Encoding.PEM))
        keys[name] = out / f"{name}-key.pem"
        key_file(keys[name], key)
    return Pki(ca_path, certs, keys)


def tls_router(pki: Pki, name: str) -> dict[str, Any]:
    """Overrides for a router that accepts only clients with a certificate from the CA."""
    return {
        "transport/link/tls": {
            "root_ca_certificate": str(pki.ca),
            "listen_certificate": str(pki.certs[name]),
            "listen_private_key": str(pki.keys[name]),
            "enable_mtls": True,
        }
    }


def tls_client(pki: Pki, name: str | None) -> dict[str, Any]:
    """Overrides for a client that checks the router against the CA and, when ``name`` is
    given, presents its own certificate (without one an mTLS router refuses it)."""
    if name is None:
        return _tls_client(pki.ca, None, None)
    return _tls_client(pki.ca, pki.certs[name], pki.keys[name])


def _tls_client(ca: str | Path, cert: str | Path | None, key: str | Path | None) -> dict[str, Any]:
    tls: dict[str, Any] = {"root_ca_certificate": str(ca)}
    if cert is not None:
        tls.update(enable_mtls=True, connect_certificate=str(cert), connect_private_key=str(key))
    return {"transport/link/tls": tls}


def usrpwd_router(dictionary_file: str | Path) -> dict[str, Any]:
    """Overrides for a router that admits only the ``user:password`` lines of a file."""
    return {"transport/auth/usrpwd": {"dictionary_file": str(dictionary_file)}}


def usrpwd_client(user: str, password: str) -> dict[str, Any]:
    """Overrides for a client authenticating as ``user``."""
    return {"transport/auth/usrpwd": {"user": user, "password": password}}


PASSWORD_ENV = "GCF_MESH_PASSWORD"
"""Environment variable a robot or node reads its password from (never a command line)."""
USER_ENV = "GCF_MESH_USER"


def client_overrides(
    user: str | None = None,
    password_file: str | Path | None = None,
    ca: str | Path | None = None,
    cert: str | Path | None = None,
    key: str | Path | None = None,
) -> dict[str, Any]:
    """Zenoh overrides for a client from credential *files* and the environment.

    The user name is ``user`` or ``$GCF_MESH_USER``; its password the first line of
    ``password_file`` or ``$GCF_MESH_PASSWORD``. ``ca`` checks the router's certificate;
    ``cert`` and ``key`` (both or neither) are the client's own for mutual TLS. Raises
    ``ValueError`` naming what is missing or unreadable.
    """
    import os

    out: dict[str, Any] = {}
    user = user or os.environ.get(USER_ENV)
    if user:
        if password_file is not None:
            try:
                password = Path(password_file).read_text(encoding="utf-8").splitlines()[0]
            except (OSError, IndexError, UnicodeDecodeError) as exc:
                raise ValueError(f"cannot read a password from {password_file}: {exc}") from None
        elif PASSWORD_ENV in os.environ:
            password = os.environ[PASSWORD_ENV]
        else:
            raise ValueError(f"user {user!r} needs --password-file or ${PASSWORD_ENV}")
        out.update(usrpwd_client(user, password))
    elif password_file is not None:
        raise ValueError(f"a password file needs a user (--user or ${USER_ENV})")
    if (cert is None) != (key is None):
        raise ValueError("--cert and --key go together")
    if cert is not None and ca is None:
        raise ValueError("--cert needs --ca (the certificate authority of the router)")
    if ca is not None:
        for label, path in (("--ca", ca), ("--cert", cert), ("--key", key)):
            if path is not None and not Path(path).is_file():
                raise ValueError(f"{label}: no such file {path}")
        out.update(_tls_client(ca, cert, key))
    return out
