"""A robot on another "host": a network namespace the test makes (``ip netns`` and a veth
pair), attaching over TCP to a running ``gcf-mesh up`` that listens on the veth address."""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import signal
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from gcf_mesh import keys
from gcf_mesh.recording.reader import read_recording
from gcf_mesh.security import make_test_pki
from tests.integration.conftest import assert_ran_to_its_end, await_join, scenario_file

pytestmark = pytest.mark.integration


def _ip(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(["ip", *args], capture_output=True, text=True, timeout=10)


@pytest.fixture
def namespace() -> Iterator[tuple[str, str, str]]:
    """A namespace joined to this one by a veth pair: ``(name, host address, its address)``
    on a /30 of 10.0.0.0/8 picked from the pid, so parallel runs do not collide."""
    if shutil.which("ip") is None:
        pytest.skip("no `ip` command: cannot make a network namespace here")
    if os.geteuid() != 0:
        pytest.skip("network namespaces need root (CAP_NET_ADMIN)")
    pid = os.getpid()
    name, host_if, ns_if = f"gcf-{pid}", f"gvh{pid % 100000}", f"gvn{pid % 100000}"
    a, b = 100 + pid % 100, (pid // 100) % 250
    host, guest = f"10.{a}.{b}.1", f"10.{a}.{b}.2"
    made = _ip("netns", "add", name)
    if made.returncode != 0:
        pytest.skip(f"`ip netns add` is not permitted here: {made.stderr.strip()}")
    try:
        for args in (
            ("link", "add", host_if, "type", "veth", "peer", "name", ns_if),
            ("link", "set", ns_if, "netns", name),
            ("addr", "add", f"{host}/30", "dev", host_if),
            ("link", "set", host_if, "up"),
            ("netns", "exec", name, "ip", "addr", "add", f"{guest}/30", "dev", ns_if),
            ("netns", "exec", name, "ip", "link", "set", ns_if, "up"),
            ("netns", "exec", name, "ip", "link", "set", "lo", "up"),
        ):
            done = _ip(*args)
            assert done.returncode == 0, f"ip {' '.join(args)}: {done.stderr}"
        yield name, host, guest
    finally:
        _ip("netns", "del", name)  # takes its end of the veth pair, and so the pair, along
        with contextlib.suppress(Exception):
            _ip("link", "del", host_if)


def test_robot_in_another_namespace_joins_over_tcp(
    up: Any, robots: Any, tmp_path: Path, namespace: tuple[str, str, str]
) -> None:
    name, host, _guest = namespace
    # The namespace reaches this side only over the veth pair (127.0.0.1 there is its own).
    reach = subprocess.run(
        ["ip", "netns", "exec", name, "ping", "-c", "1", "-W", "2", host],
        capture_output=True,
        text=True,
        timeout=10,
    )
    if shutil.which("ping") is not None:
        assert reach.returncode == 0, reach.stdout + reach.stderr
    path = scenario_file(
        tmp_path,
        "fig12_grouped.yaml",
        "netns",
        time={"duration": 40.0},
        clock={"mode": "realtime", "time_scale": 2.0},
    )
    u = up(path, "--listen", f"tcp/{host}:0", "--insecure", run="netns")
    mesh = u.mesh()
    (endpoint,) = mesh["join_endpoints"]
    assert endpoint.startswith(f"tcp/{host}:"), endpoint
    proc = robots("--connect", endpoint, "--run", mesh["run"], prefix=["ip", "netns", "exec", name])
    joined, lines = await_join(proc, "the robot in the namespace to join")
    assert "as robot 10," in joined, joined
    rc, summary, err = u.finish()
    assert proc.wait(15) == 0, lines
    assert rc == 0, err
    assert summary is not None and summary["converged"] and 10 in summary["members"]
    join = summary["joins"]["10"]
    assert join["in_formation_t"] is not None, summary["events"]
    rec = read_recording(summary["recording"], topics={"/membership"})
    assert [(m["event"], m["robot_id"]) for m in rec.messages["/membership"]] == [("join", 10)]


def _two_site_credentials(tmp: Path) -> None:
    """Site A's robots and trusted sites, site B's robots, and the password files of
    site B's router and robot (what FORGE below logs in with)."""
    (tmp / "robots-a.txt").write_text("robot-29:a29\n")
    (tmp / "sites.txt").write_text("site-b:sb\n")
    (tmp / "robots-b.txt").write_text("robot-30:r30\n")
    (tmp / "site-pw").write_text("sb\n")
    (tmp / "robot-pw").write_text("r30\n")


def test_two_sites_one_router_each_with_credentials(
    up: Any, robots: Any, tmp_path: Path, namespace: tuple[str, str, str]
) -> None:
    """Site A (this namespace) runs the mesh; site B (the other namespace) has its own router,
    linked to A's, and its robot attaches to B's router on B's own loopback."""
    name, host, _ = namespace
    _two_site_credentials(tmp_path)
    path = scenario_file(
        tmp_path,
        "fig09_triangle.yaml",
        "sites",
        time={"duration": 22.0},
        clock={"mode": "realtime", "time_scale": 2.0},
    )
    u = up(
        path,
        "--listen",
        f"tcp/{host}:0",
        "--users",
        str(tmp_path / "robots-a.txt"),
        "--sites",
        str(tmp_path / "sites.txt"),
        run="sites",
    )
    mesh = u.mesh()
    (endpoint,) = mesh["join_endpoints"]
    in_b = ["ip", "netns", "exec", name]
    site_b = robots(
        "--listen",
        "tcp/127.0.0.1:7447",
        "--connect",
        endpoint,
        "--users",
        str(tmp_path / "robots-b.txt"),
        "--user",
        "site-b",
        "--password-file",
        str(tmp_path / "site-pw"),
        prefix=in_b,
        command="router",
    )
    assert site_b.stdout.readline().startswith("LISTEN "), site_b.stderr.read()
    robot = robots(
        "--connect",
        "tcp/127.0.0.1:7447",
        "--run",
        mesh["run"],
        "--user",
        "robot-30",
        "--password-file",
        str(tmp_path / "robot-pw"),
        prefix=in_b,
    )
    joined, lines = await_join(robot, "the robot at site B to join")
    assert "as robot 30," in joined, joined
    rc, summary, err = u.finish()
    assert robot.wait(15) == 0, lines
    assert rc == 0, err
    assert summary is not None and summary["converged"] and 30 in summary["members"]
    assert summary["joins"]["30"]["in_formation_t"] is not None


FORGE = """
import sys, time
from gcf_mesh import keys
from gcf_mesh.messages import VelocityCommand, encode
from gcf_mesh.transport.zenoh_transport import ZenohTransport
run = sys.argv[1]
t = ZenohTransport.connect(
    ["tcp/127.0.0.1:7447"], {"transport/auth/usrpwd": {"user": "robot-30", "password": "r30"}}
)
try:
    pub = t.publisher(keys.robot_cmd(run, 2), command=True)
    for n in range(20):
        pub.put(encode(VelocityCommand(robot_id=2, seq=n, tick=99999, stamp=0.0,
                                       wall=time.time(), v=2.0, omega=2.0)))
        time.sleep(0.02)
    time.sleep(0.5)
finally:
    t.close()
"""


def test_a_site_router_confines_its_robots_over_a_tls_uplink(
    up: Any, robots: Any, tmp_path: Path, namespace: tuple[str, str, str]
) -> None:
    """Site B's router applies the run's access control to its own robots: its uplink to
    the mesh's router is mutual TLS, trusted by the mesh router's certificate name."""
    name, host, _ = namespace
    made = make_test_pki(tmp_path / "pki", ["router", "site-b"], hosts=[host, "127.0.0.1"])
    site_pki = tmp_path / "pki-b"  # site B's own folder: the same CA, its own certificate
    site_pki.mkdir()
    shutil.copy(made.ca, site_pki / "ca.pem")
    shutil.copy(made.certs["site-b"], site_pki / "router.pem")
    shutil.copy(made.keys["site-b"], site_pki / "router-key.pem")
    _two_site_credentials(tmp_path)
    path = scenario_file(
        tmp_path,
        "fig09_triangle.yaml",
        "tlsites",
        time={"duration": 22.0},
        clock={"mode": "realtime", "time_scale": 2.0},
    )
    u = up(
        path,
        "--listen",
        f"tls/{host}:0",
        "--tls",
        str(tmp_path / "pki"),
        "--users",
        str(tmp_path / "robots-a.txt"),
        "--sites",
        str(tmp_path / "sites.txt"),
        run="tlsites",
    )
    mesh = u.mesh()
    run = mesh["run"]
    (endpoint,) = mesh["join_endpoints"]
    in_b = ["ip", "netns", "exec", name]
    denials = tmp_path / "b-denials.json"
    site_b = robots(
        "--listen", "tcp/127.0.0.1:7447", "--connect", endpoint, "--tls", str(site_pki),
        "--trust-cn", "router", "--users", str(tmp_path / "robots-b.txt"), "--run", run,
        "--user", "site-b", "--password-file", str(tmp_path / "site-pw"),
        "--count-denials", str(denials), prefix=in_b, command="router",
    )  # fmt: skip
    assert site_b.stdout.readline().startswith("LISTEN "), site_b.stderr.read()
    robot = robots(
        "--connect", "tcp/127.0.0.1:7447", "--run", run, "--user", "robot-30",
        "--password-file", str(tmp_path / "robot-pw"), prefix=in_b,
    )  # fmt: skip
    joined, lines = await_join(robot, "the robot at site B to join")
    assert "as robot 30," in joined, joined
    forge = subprocess.run(
        [*in_b, sys.executable, "-c", FORGE, run], capture_output=True, text=True, timeout=60
    )
    assert forge.returncode == 0, forge.stderr
    summary = assert_ran_to_its_end(*u.finish())  # confined is the point, not converging
    assert robot.wait(15) == 0, lines
    assert 30 in summary["members"]
    rec = read_recording(summary["recording"], topics={"/robot_2/cmd"})
    assert 99999 not in [m["tick"] for m in rec.messages["/robot_2/cmd"]]
    site_b.send_signal(signal.SIGINT)
    site_b.wait(10)
    counted = json.loads(denials.read_text())
    forged = [a for a in counted["attempts"] if a["key"] == keys.robot_cmd(run, 2)]
    assert forged and forged[0]["user"] == "robot-30" and forged[0]["count"] >= 20, counted
