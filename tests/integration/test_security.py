"""Zenoh's own authentication on a real router process on 127.0.0.1: mutual TLS with the
test PKI, and username/password; a client without valid credentials is refused."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from gcf_mesh.security import (
    make_test_pki,
    tls_client,
    tls_router,
    usrpwd_client,
    usrpwd_router,
)
from gcf_mesh.transport.base import TransportError
from gcf_mesh.transport.zenoh_transport import ZenohTransport

pytestmark = pytest.mark.integration


@pytest.fixture
def router(tmp_path: Path) -> Iterator[Any]:
    procs: list[subprocess.Popen[str]] = []

    def start(listen: str, overrides: dict[str, Any]) -> str:
        conf = tmp_path / f"router-{len(procs)}.json"
        conf.write_text(json.dumps(overrides))
        proc = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "gcf_mesh.nodes.router",
                "--listen",
                listen,
                "--zenoh-config",
                str(conf),
            ],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            start_new_session=True,
        )
        procs.append(proc)
        assert proc.stdout is not None
        line = proc.stdout.readline()
        assert line.startswith("LISTEN "), proc.stderr.read() if proc.stderr else line
        return line.split()[1]

    yield start
    for proc in procs:
        proc.send_signal(signal.SIGTERM)
        try:
            proc.wait(10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
        proc.communicate()


def _round_trip(endpoint: str, overrides: dict[str, Any]) -> bool:
    """Two clients with ``overrides``: does a put from one reach the other?"""
    got = threading.Event()
    a = ZenohTransport.connect([endpoint], overrides)
    try:
        b = ZenohTransport.connect([endpoint], overrides)
        try:
            b.subscribe("sec/test", lambda k, p: got.set())
            time.sleep(0.3)
            pub = a.publisher("sec/test", command=True)
            for _ in range(10):
                pub.put(b"hello")
                if got.wait(0.2):
                    break
        finally:
            b.close()
    finally:
        a.close()
    return got.is_set()


def test_mutual_tls(router: Any, tmp_path: Path) -> None:
    pki = make_test_pki(tmp_path / "pki", ["router", "robot-1"])
    endpoint = router("tls/127.0.0.1:0", tls_router(pki, "router"))
    assert endpoint.startswith("tls/127.0.0.1:")
    assert _round_trip(endpoint, tls_client(pki, "robot-1"))
    with pytest.raises(TransportError):  # no client certificate
        ZenohTransport.connect([endpoint], tls_client(pki, None)).close()
    other = make_test_pki(tmp_path / "other", ["robot-1"])
    with pytest.raises(TransportError):  # a certificate from another CA
        ZenohTransport.connect(
            [endpoint],
            {
                "transport/link/tls": {
                    "root_ca_certificate": str(pki.ca),
                    "enable_mtls": True,
                    "connect_certificate": str(other.certs["robot-1"]),
                    "connect_private_key": str(other.keys["robot-1"]),
                }
            },
        ).close()


def test_username_and_password(router: Any, tmp_path: Path) -> None:
    users = tmp_path / "users.txt"
    users.write_text("robot1:s3cret\nrobot2:other\n")
    endpoint = router("tcp/127.0.0.1:0", usrpwd_router(users))
    assert _round_trip(endpoint, usrpwd_client("robot1", "s3cret"))
    with pytest.raises(TransportError):
        ZenohTransport.connect([endpoint], usrpwd_client("robot1", "wrong")).close()
    with pytest.raises(TransportError):
        ZenohTransport.connect([endpoint]).close()  # no credentials at all


def test_test_pki_files(tmp_path: Path) -> None:
    pki = make_test_pki(tmp_path, ["router"])
    assert pki.ca.read_text().startswith("-----BEGIN CERTIFICATE-----")
    assert (pki.keys["router"].stat().st_mode & 0o777) == 0o600
