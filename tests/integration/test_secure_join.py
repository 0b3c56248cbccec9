"""Joining a mesh that requires credentials (``up --users``, ``--tls``): real router,
real Zenoh authentication and access control on 127.0.0.1 (and mutual TLS)."""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any

import pytest

from gcf_mesh import keys
from gcf_mesh.messages import RobotState, VelocityCommand, encode
from gcf_mesh.recording.reader import read_recording
from gcf_mesh.security import make_test_pki
from gcf_mesh.transport.zenoh_transport import ZenohTransport
from tests.integration.conftest import assert_ran_to_its_end, await_join, scenario_file

pytestmark = pytest.mark.integration

FORGED_TICK = 99_999  # what no genuine message carries


def _secrets(tmp: Path) -> tuple[Path, Path, Path, Path]:
    users = tmp / "users.txt"
    users.write_text("robot-20:correct-horse-20\nrobot-21:battery-staple-21\n")
    pw20, pw21, wrong = tmp / "pw20", tmp / "pw21", tmp / "wrong"
    pw20.write_text("correct-horse-20\n")
    pw21.write_text("battery-staple-21\n")
    wrong.write_text("not-it\n")
    return users, pw20, pw21, wrong


def test_credentials_are_required_and_robots_cannot_forge(
    up: Any, robots: Any, tmp_path: Path
) -> None:
    users, pw20, _, wrong = _secrets(tmp_path)
    path = scenario_file(
        tmp_path,
        "fig09_triangle.yaml",
        "secure",
        time={"duration": 24.0},
        clock={"mode": "realtime", "time_scale": 2.0},
    )
    u = up(path, "--users", str(users), run="secure")
    mesh = u.mesh()
    run, endpoint = mesh["run"], mesh["join_endpoints"][0]
    # The secrets are the owner's only.
    for name in ("users.txt", "mesh-client.json", "router.json"):
        assert (u.run_dir / "auth" / name).stat().st_mode & 0o077 == 0, name
    # Refused: a wrong password, and no credentials at all (both ends say why).
    bad = robots(
        "--connect", endpoint, "--run", run, "--user", "robot-21", "--password-file", str(wrong)
    )
    _, err = bad.communicate(timeout=30)
    assert bad.returncode == 3 and "refused the session" in err, err
    anonymous = robots("--connect", endpoint, "--run", run)
    _, err = anonymous.communicate(timeout=30)
    assert anonymous.returncode == 3 and "requires credentials" in err, err
    # Admitted: robot-20 (password from a file) and robot-21 (from the environment).
    victim = robots(
        "--connect", endpoint, "--run", run, "--user", "robot-20", "--password-file", str(pw20)
    )
    line, _ = await_join(victim, "robot-20 to join")
    assert "as robot 20," in line, line
    attacker = robots(
        "--connect",
        endpoint,
        "--run",
        run,
        env={"GCF_MESH_USER": "robot-21", "GCF_MESH_PASSWORD": "battery-staple-21"},
    )
    line, _ = await_join(attacker, "robot-21 to join")
    assert "as robot 21," in line, line
    # robot-21, authenticated, tries to command robot 20, forge its state and its pose.
    forger = ZenohTransport.connect(
        [endpoint], {"transport/auth/usrpwd": {"user": "robot-21", "password": "battery-staple-21"}}
    )
    try:
        cmd = forger.publisher(keys.robot_cmd(run, 20), command=True)
        state = forger.publisher(keys.robot_state(run, 20), command=True)
        pose = forger.publisher(keys.plant_pose(run, 20), command=True)
        # On its own key (which it may use), a command that claims to be robot 20's.
        own = forger.publisher(keys.robot_cmd(run, 21), command=True)
        for n in range(20):
            now = time.time()
            cmd.put(
                encode(
                    VelocityCommand(
                        robot_id=20, seq=n, tick=FORGED_TICK, stamp=0.0, wall=now, v=2.0, omega=2.0
                    )
                )
            )
            state.put(
                encode(
                    RobotState(
                        robot_id=20,
                        seq=n,
                        tick=FORGED_TICK,
                        stamp=0.0,
                        wall=now,
                        pose=(0.0, 0.0, 0.0),
                        inputs=(2.0, 2.0),
                        reference=(0.0, 0.0),
                        formation=(0.0, 0.0, 0.0),
                        slot=(0.0, 0.0),
                        stale_neighbours=0,
                    )
                )
            )
            pose.put(b"\x00forged")
            own.put(
                encode(
                    VelocityCommand(
                        robot_id=20, seq=n, tick=FORGED_TICK, stamp=0.0, wall=now, v=2.0, omega=2.0
                    )
                )
            )
            time.sleep(0.02)
    finally:
        forger.close()
    summary = assert_ran_to_its_end(*u.finish())  # what is refused is the point, not converging
    assert {20, 21} <= set(summary["members"])
    # The victim's streams are what it sent, and nothing else reached anybody.
    rec = read_recording(summary["recording"], topics={"/robot_20/cmd", "/robot_20/state"})
    for topic in ("/robot_20/cmd", "/robot_20/state"):
        ticks = [m["tick"] for m in rec.messages[topic]]
        assert ticks and FORGED_TICK not in ticks, topic
    # The garbage pose never reached anybody; the mislabelled commands on robot 21's own
    # key were dropped, and counted, by the plant and the supervisor.
    assert summary["malformed"] >= 2 * 20, summary["malformed"]
    denied = summary["denied"]
    by_key: dict[str, int] = {}
    for a in denied["attempts"]:
        assert a["user"] == "robot-21" and a["action"] == "put", a
        by_key[a["key"]] = by_key.get(a["key"], 0) + a["count"]
    for key in (keys.robot_cmd(run, 20), keys.robot_state(run, 20), keys.plant_pose(run, 20)):
        assert by_key.get(key, 0) >= 20, (key, by_key)
    assert denied["refused_sessions"].get("invalid password", 0) >= 1, denied
    assert denied["refused_sessions"].get("expected extension", 0) >= 1, denied
    # The router's side says so in its log, once per reason and per user and key.
    log = (u.run_dir / "logs" / "router.log").read_text()
    assert "gcf-mesh router: refused a session: invalid password" in log, log
    assert f"denied robot-21 put on {keys.robot_cmd(run, 20)}" in log, log
    assert log.count(f"on {keys.robot_cmd(run, 20)}") == 1, log


def test_mutual_tls_join(up: Any, robots: Any, tmp_path: Path) -> None:
    pki = make_test_pki(tmp_path / "pki", ["router", "robot"])
    users, pw20, _, _ = _secrets(tmp_path)
    path = scenario_file(
        tmp_path,
        "fig09_triangle.yaml",
        "tls",
        time={"duration": 20.0},
        clock={"mode": "realtime", "time_scale": 2.0},
    )
    u = up(
        path,
        "--users",
        str(users),
        "--tls",
        str(tmp_path / "pki"),
        "--listen",
        "tls/127.0.0.1:0",
        run="tls",
    )
    mesh = u.mesh()
    (endpoint,) = mesh["join_endpoints"]
    assert endpoint.startswith("tls/127.0.0.1:")
    creds = ["--user", "robot-20", "--password-file", str(pw20)]
    # Without a certificate of the CA, the TLS endpoint refuses it.
    nocert = robots("--connect", endpoint, "--run", mesh["run"], *creds, "--ca", str(pki.ca))
    _, err = nocert.communicate(timeout=30)
    assert nocert.returncode == 3 and "refused the session" in err, err
    ok = robots(
        "--connect",
        endpoint,
        "--run",
        mesh["run"],
        *creds,
        "--ca",
        str(pki.ca),
        "--cert",
        str(pki.certs["robot"]),
        "--key",
        str(pki.keys["robot"]),
    )
    line, _ = await_join(ok, "the robot with a certificate to join")
    assert "as robot 20," in line, line
    summary = assert_ran_to_its_end(*u.finish())  # admitted by its certificate is the point
    assert 20 in summary["members"]
    assert json.dumps(summary["joins"]["20"]["group"])
