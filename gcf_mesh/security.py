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
import os
import re
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from gcf_mesh.fields import printable

__all__ = [
    "MESH_USER",
    "OPERATOR_USER",
    "PASSWORD_ENV",
    "ROBOT_USER",
    "SITE_USER",
    "USER_ENV",
    "Pki",
    "access_control",
    "client_overrides",
    "endpoint_problem",
    "is_loopback",
    "listen_problem",
    "make_test_pki",
    "pki_folder",
    "read_users",
    "router_overrides",
    "tls_client",
    "tls_router",
    "usrpwd_client",
    "usrpwd_router",
    "write_secret",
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


# --- A mesh that robots join with credentials ----------------------------------------------

ROBOT_USER = re.compile(r"robot-?([1-9][0-9]*)")
"""User names of robots: ``robot-N`` (or ``robotN``) may act only as robot ``N``."""
OPERATOR_USER = re.compile(r"operator-[A-Za-z0-9_.-]+")
"""User names of operators (``operator-NAME``): they may change a running mesh's formations
(``gcf-mesh formation``) and nothing else; robots may not."""
MESH_USER = re.compile(rf"{ROBOT_USER.pattern}|{OPERATOR_USER.pattern}")
"""What a ``--users`` file may name: robots and operators."""
SITE_USER = re.compile(r"site-[A-Za-z0-9_.-]+")
"""User names of other sites' routers (``site-NAME``), trusted with everything."""


def read_users(path: str | Path, names: re.Pattern[str] = MESH_USER) -> dict[str, str]:
    """The ``user:password`` lines of a Zenoh dictionary file; every user name must match
    ``names`` (robots ``robot-N`` and operators ``operator-NAME``). Raises ``ValueError``
    naming the file and line."""
    try:
        text = Path(path).read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise ValueError(f"{path}: cannot read: {exc}") from None
    users: dict[str, str] = {}
    for n, line in enumerate(text.splitlines(), 1):
        if not line.strip() or line.lstrip().startswith("#"):
            continue
        user, sep, password = line.partition(":")
        if not sep or not user or not password:
            raise ValueError(f"{path}: line {n}: expected user:password")
        if not names.fullmatch(user):
            raise ValueError(f"{path}: line {n}: user {user!r} is not named {names.pattern}")
        users[user] = password
    if not users:
        raise ValueError(f"{path}: no user:password lines")
    return users


_EVERYTHING = [
    "put",
    "delete",
    "query",
    "reply",
    "declare_subscriber",
    "declare_queryable",
    "liveliness_token",
    "declare_liveliness_subscriber",
    "liveliness_query",
]


def access_control(
    run: str,
    robot_users: Sequence[str],
    trusted_users: Sequence[str],
    trusted_cns: Sequence[str] = (),
) -> dict[str, Any]:
    """Zenoh ``access_control`` for a run: ``trusted_users`` (the mesh's own processes,
    other sites' routers) and links whose certificate's common name is in ``trusted_cns``
    (the router a site router connects to, over mutual TLS) may do anything; a robot user
    ``robot-N`` may read everything under ``gcf/`` but publish only its own keys
    (``gcf/<run>/robot/N/**``, its link statistics), its join requests and its liveliness
    token; an operator ``operator-NAME`` (among ``robot_users``) may read everything and
    publish only formation requests (``gcf/<run>/formation/*``).

    Everything else is denied (``default_permission: deny``; in Zenoh 1.10 a matching deny
    rule beats an allow, so the policy is built from allows only).
    """
    rules: list[dict[str, Any]] = [
        {
            "id": "mesh",
            "permission": "allow",
            "flows": ["ingress", "egress"],
            "messages": _EVERYTHING,
            "key_exprs": ["**"],
        },
        {
            "id": "robots-read",
            "permission": "allow",
            "flows": ["ingress"],
            "messages": ["declare_subscriber", "declare_liveliness_subscriber", "liveliness_query"],
            "key_exprs": ["gcf/**"],
        },
        {
            "id": "robots-receive",
            "permission": "allow",
            "flows": ["egress"],
            "messages": ["put", "delete", "reply", "liveliness_token", "declare_subscriber"],
            "key_exprs": ["gcf/**"],
        },
    ]
    subjects: list[dict[str, Any]] = []
    policies: list[dict[str, Any]] = []
    # (zenoh refuses a subject with an empty list)
    trusted = [("mesh", "usernames", trusted_users), ("mesh-cn", "cert_common_names", trusted_cns)]
    for sid, kind, names in trusted:
        if names:
            subjects.append({"id": sid, kind: list(names)})
            policies.append({"id": sid, "subjects": [sid], "rules": ["mesh"]})
    for user in robot_users:
        if OPERATOR_USER.fullmatch(user):
            rules.append(
                {
                    "id": f"{user}-formation",
                    "permission": "allow",
                    "flows": ["ingress"],
                    "messages": ["put"],
                    "key_exprs": [f"gcf/{run}/formation/*"],
                }
            )
            subjects.append({"id": user, "usernames": [user]})
            policies.append(
                {
                    "id": user,
                    "subjects": [user],
                    "rules": [f"{user}-formation", "robots-read", "robots-receive"],
                }
            )
            continue
        match = ROBOT_USER.fullmatch(user)
        if match is None:
            raise ValueError(f"user {user!r} is not named robot-N or operator-NAME")
        rid = int(match.group(1))
        rules += [
            {
                "id": f"{user}-publish",
                "permission": "allow",
                "flows": ["ingress"],
                "messages": ["put", "delete"],
                "key_exprs": [
                    f"gcf/{run}/robot/{rid}/**",
                    f"gcf/{run}/stats/robot-{rid}",
                    f"gcf/{run}/join/*",
                ],
            },
            {
                "id": f"{user}-token",
                "permission": "allow",
                "flows": ["ingress"],
                "messages": ["liveliness_token"],
                "key_exprs": [f"gcf/{run}/alive/robot/{rid}"],
            },
        ]
        subjects.append({"id": user, "usernames": [user]})
        policies.append(
            {
                "id": user,
                "subjects": [user],
                "rules": [f"{user}-publish", f"{user}-token", "robots-read", "robots-receive"],
            }
        )
    return {
        "access_control": {
            "enabled": True,
            "default_permission": "deny",
            "rules": rules,
            "subjects": subjects,
            "policies": policies,
        }
    }


def router_overrides(
    run: str | None = None,
    *,
    dictionary: str | Path | None = None,
    robot_users: Sequence[str] = (),
    trusted_users: Sequence[str] = (),
    trusted_cns: Sequence[str] = (),
    tls: Pki | None = None,
    login: tuple[str, str] | None = None,
) -> dict[str, Any]:
    """A router's security overrides: clients authenticate against ``dictionary`` (and,
    given the ``run``, :func:`access_control` applies to ``robot_users``, ``trusted_users``
    and ``trusted_cns``), ``tls`` endpoints demand a certificate of the CA (its ``router``
    certificate and key are the router's own, presented on the links it makes too), and
    ``login`` is the user and password it presents to the routers it connects to.

    A site router that applies access control must trust its uplink by certificate
    (``trusted_cns``, over mutual TLS): Zenoh's user/password authenticates only the
    connecting side of a link, so the link to the other router would match no subject and
    everything on it would be denied (measured).
    """
    if run is not None and login is not None and not (trusted_cns and tls is not None):
        raise ValueError(
            "a router that connects to another can apply access control only over mutual TLS, "
            "trusting the other's certificate (--tls and --trust-cn)"
        )
    out: dict[str, Any] = {}
    usrpwd: dict[str, str] = {}
    if dictionary is not None:
        usrpwd["dictionary_file"] = str(dictionary)
        if run is not None:
            out.update(access_control(run, robot_users, trusted_users, trusted_cns))
    if login is not None:
        usrpwd["user"], usrpwd["password"] = login
    if usrpwd:
        out["transport/auth/usrpwd"] = usrpwd
    if tls is not None:
        out.update(tls_router(tls, "router"))
        link = out["transport/link/tls"]
        link.update(
            connect_certificate=link["listen_certificate"],
            connect_private_key=link["listen_private_key"],
        )
    return out


def pki_folder(folder: str | Path) -> Pki:
    """The router's part of a ``gcf-mesh certs`` folder; ``ValueError`` if a file is missing."""
    d = Path(folder)
    pki = Pki(d / "ca.pem", {"router": d / "router.pem"}, {"router": d / "router-key.pem"})
    for path in (pki.ca, pki.certs["router"], pki.keys["router"]):
        if not path.is_file():
            raise ValueError(f"{path} is missing (make it with gcf-mesh certs {d})")
    return pki


def write_secret(path: Path, text: str) -> Path:
    """Write ``text`` to ``path`` readable by its owner only (mode 0600 from the start)."""
    path.parent.mkdir(mode=0o700, parents=True, exist_ok=True)
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    os.fchmod(fd, 0o600)  # a file that existed keeps its mode through os.open
    with os.fdopen(fd, "w", encoding="utf-8") as f:
        f.write(text)
    return path


# --- What may be listened on and connected to (every command's --listen and --connect) ---


def is_loopback(endpoint: str) -> bool:
    """True for an endpoint ``PROTO/HOST:PORT`` on 127.0.0.0/8, ::1 or localhost."""
    import ipaddress

    host = endpoint.split("/", 1)[-1].rsplit(":", 1)[0].strip("[]")
    if host.lower() == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:  # a host name: it may resolve to anything
        return False


def listen_problem(endpoints: list[str], users: bool, tls: bool) -> str | None:
    """Why listening on ``endpoints`` would let anyone in, or None: a non-loopback
    endpoint needs authentication (``--users``) or mutual TLS (``--tls``, on a ``tls/`` or
    ``quic/`` endpoint)."""
    for ep in endpoints:
        if is_loopback(ep) or users:
            continue
        if tls and ep.split("/", 1)[0] in ("tls", "quic"):
            continue
        need = "--users FILE or a tls/ endpoint" if tls else "--users FILE or --tls DIR"
        return (
            f"--listen {ep}: without credentials anyone who reaches it can stop the run or "
            f"forge the roster; add {need}, or --insecure to listen openly anyway"
        )
    return None


ENDPOINT = re.compile(r"(tcp|tls|udp|quic)/[^\s/]+:([0-9]{1,5})")
"""A Zenoh endpoint as gcf-mesh takes it: ``PROTOCOL/HOST:PORT`` (HOST a name, an IPv4
address or a bracketed IPv6 one)."""


def endpoint_problem(endpoint: str) -> str | None:
    """Why ``endpoint`` is not a Zenoh endpoint gcf-mesh can use, or None.

    Every ``--connect`` and ``--listen`` of every command is checked here, before anything
    starts: Zenoh itself takes ``127.0.0.1:7447`` (no protocol) as a locator it cannot
    parse and reports it only once it tries, as "no router answered", with the path of its
    Rust source in the message.
    """
    m = ENDPOINT.fullmatch(endpoint)
    if m is None or int(m.group(2)) > 65535:
        return (
            "expected tcp/HOST:PORT (or tls/, udp/, quic/; a port up to 65535) such as "
            f"tcp/127.0.0.1:7447, got {printable(repr(endpoint), 80)}"
        )
    return None
