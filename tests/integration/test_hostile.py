"""What a hostile or unlucky world does to a running mesh (issue 10), with real processes:
a robot frozen by SIGSTOP, a flood of join requests, and an authenticated robot that
tries to stop the run or rewrite the roster."""

from __future__ import annotations

import json
import os
import signal
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from gcf_mesh import keys
from gcf_mesh.laws import load_scenario
from gcf_mesh.membership import encode_members, plan_leave
from gcf_mesh.messages import Control, JoinRequest, Progress, Roster, encode
from gcf_mesh.recording.reader import read_recording
from gcf_mesh.transport.zenoh_transport import ZenohTransport
from tests.integration.conftest import (
    await_join,
    run_started,
    scenario_file,
    sleep_until,
    wait_for,
)

pytestmark = pytest.mark.integration


def _threads(pid: int) -> int:
    return len(os.listdir(f"/proc/{pid}/task"))


def test_a_frozen_robot_is_reported_silent_and_braked(up: Any, tmp_path: Path) -> None:
    path = scenario_file(
        tmp_path,
        "fig09_triangle.yaml",
        "frozen",
        time={"duration": 30.0},
        clock={"mode": "realtime", "time_scale": 1.0},
    )
    u = up(path, run="frozen")
    pid = u.mesh()["pids"]["robot-4"]
    sleep_until(run_started(u) + 8.0)
    os.kill(pid, signal.SIGSTOP)  # its token lives on (its lease is Zenoh's 10 s)
    try:
        time.sleep(5.0)
    finally:
        os.kill(pid, signal.SIGCONT)
    rc, summary, err = u.finish()
    assert rc == 0, err
    assert summary is not None and summary["converged"], summary["events"]
    events = {e["event"]: e for e in summary["events"] if e.get("robot") == 4}
    assert "robot_silent" in events and "robot_heard" in events, summary["events"]
    assert "robot_lost" not in events, "a frozen robot's token stays: it was not lost"
    silent_t, heard_t = events["robot_silent"]["t"], events["robot_heard"]["t"]
    assert heard_t - silent_t > 3.0
    # The plant braked it: once its last command was max_age old, it stood still.
    poses = read_recording(summary["recording"], topics={"/robot_4/pose"}).messages
    still = [
        (p["x"], p["y"])
        for p in poses["/robot_4/pose"]
        if silent_t + 0.6 <= p["t"] <= heard_t - 0.5
    ]
    assert len(still) > 20
    assert np.ptp(np.array(still), axis=0).max() < 1e-9, "it moved while frozen"


def test_a_join_flood_is_rate_limited_and_leaves_nothing_behind(up: Any, tmp_path: Path) -> None:
    path = scenario_file(
        tmp_path,
        "fig12_grouped.yaml",
        "flood",
        time={"duration": 40.0},
        clock={"mode": "realtime", "time_scale": 1.0},
    )
    u = up(path, run="flood")
    mesh = u.mesh()
    run, endpoint = mesh["run"], mesh["join_endpoints"][0]
    robot_pid = mesh["pids"]["robot-4"]  # group a's follower: phantoms join the smallest
    plant_pid = mesh["pids"]["plant"]
    sleep_until(run_started(u) + 2.0)
    before = _threads(robot_pid), _threads(plant_pid)
    flood = ZenohTransport.connect([endpoint])
    began = time.time()
    try:
        for n in range(100):  # 100 phantoms at 20 a second, none of which ever comes
            pub = flood.publisher(keys.join(run, f"phantom{n}"), command=True)
            pub.put(
                encode(JoinRequest(nonce=f"phantom{n}", wall=time.time(), started=0.0, want={}))
            )
            time.sleep(0.05)
    finally:
        flood.close()
    flooded = time.time() - began

    # Every admission is abandoned 5.5 s after it was made: then nothing may be left.
    def released() -> tuple[int, int] | None:
        now = _threads(robot_pid), _threads(plant_pid)
        return now if now[0] <= before[0] + 2 and now[1] <= before[1] + 2 else None

    after = wait_for(released, 30.0, "the robot's and the plant's threads to be released")
    rc, summary, err = u.finish()
    assert rc == 0, err
    assert summary is not None and summary["converged"]
    assert summary["members"] == list(range(1, 10))
    joined = [e["robot"] for e in summary["events"] if e["event"] == "robot_joined"]
    assert 0 < len(joined) <= 4 + 2 * flooded + 1, "at most the burst and 2 a second"
    assert summary["joins_rate_limited"] >= 100 - len(joined) - 5
    assert after is not None


def test_an_authenticated_robot_cannot_stop_the_run_or_rewrite_the_roster(
    up: Any, robots: Any, tmp_path: Path
) -> None:
    users = tmp_path / "users.txt"
    users.write_text("robot-21:battery-staple-21\n")
    path = scenario_file(
        tmp_path,
        "fig09_triangle.yaml",
        "hijack",
        time={"duration": 40.0},
        clock={"mode": "realtime", "time_scale": 2.0},
    )
    u = up(path, "--users", str(users), run="hijack")
    mesh = u.mesh()
    run, endpoint = mesh["run"], mesh["join_endpoints"][0]
    creds = {"GCF_MESH_USER": "robot-21", "GCF_MESH_PASSWORD": "battery-staple-21"}
    attacker = robots("--connect", endpoint, "--run", run, env=creds)
    line, _ = await_join(attacker, "robot-21 to join")
    assert "as robot 21," in line, line
    login = {"transport/auth/usrpwd": {"user": "robot-21", "password": "battery-staple-21"}}
    forger = ZenohTransport.connect([endpoint], login)
    # A realtime run has no subscriber of progress, and Zenoh sends nothing that nobody
    # would receive: one listens (robots may read gcf/**), so every forged put reaches the
    # router and its access control.
    listener = ZenohTransport.connect([endpoint], login)
    heard: list[bytes] = []
    listener.subscribe(keys.progress(run), lambda key, payload: heard.append(payload))
    time.sleep(0.5)  # the subscription reaches the router and the forger's session
    s = load_scenario(path)
    try:
        stop = forger.publisher(keys.control(run), command=True)
        roster = forger.publisher(keys.roster(run), command=True)
        # (A lockstep plant's pacing: only the mesh's own processes may send it.)
        progress = forger.publisher(keys.progress(run), command=True)
        for n in range(10):
            stop.put(encode(Control(command="stop", stamp=0.0, wall=time.time())))
            progress.put(encode(Progress(tick=2**31 - 1, wall=time.time())))
            roster.put(
                encode(
                    Roster(
                        version=1000 + n,
                        effective_tick=0,
                        start_wall=time.time(),
                        time_scale=2.0,
                        scenario=s.text,
                        members=encode_members(plan_leave(s, 3)),
                        replies={},
                    )
                )
            )
            time.sleep(0.05)
    finally:
        forger.close()
        listener.close()
    rc, summary, err = u.finish()
    assert summary is not None, err
    assert rc == 0, json.dumps({"events": summary["events"], "robots": summary["robots"]})
    assert summary["stopped_by"] == "duration"
    assert 3 in summary["members"] and summary["converged"]
    by_key: dict[str, int] = {}
    for a in summary["denied"]["attempts"]:
        by_key[a["key"]] = by_key.get(a["key"], 0) + a["count"]
    assert by_key.get(keys.control(run), 0) >= 10, by_key
    assert by_key.get(keys.roster(run), 0) >= 10, by_key
    assert by_key.get(keys.progress(run), 0) >= 10, by_key
    assert heard == []  # denied at the router: nothing got through to the listener
    wait_for(lambda: attacker.poll() is not None, 15.0, "the joined robot to stop with the run")
