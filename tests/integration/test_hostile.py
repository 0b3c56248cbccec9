"""What a hostile or unlucky world does to a running mesh (issues 10 and 27), with real
processes: a robot frozen by SIGSTOP, a flood of join requests (which must cost the
formation nothing), and an authenticated robot that tries to stop the run or rewrite the
roster."""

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
from gcf_mesh.nodes.supervisor import SILENT_LOST_TICKS
from gcf_mesh.recording.reader import read_recording
from gcf_mesh.transport.zenoh_transport import ZenohTransport
from tests.integration.conftest import (
    assert_ran_to_its_end,
    await_join,
    run_started,
    scenario_file,
    sleep_until,
    wait_for,
)

pytestmark = pytest.mark.integration


def _threads(pid: int) -> int:
    return len(os.listdir(f"/proc/{pid}/task"))


def test_a_frozen_robot_is_braked_planned_around_and_planned_in_again(
    up: Any, tmp_path: Path
) -> None:
    """Issue 27, item 3: a follower frozen by SIGSTOP (its token lives: Zenoh's lease is
    10 s) was reported ``robot_silent`` and kept its slot for good. Now: braked by the
    plant, then after SILENT_LOST_TICKS (40) ticks of silence lost (``cause: silent``) and
    planned around, the formation converging without it; SIGCONT: heard, and planned in
    again as a joiner, where it stood, converging with the rest."""
    path = scenario_file(
        tmp_path,
        "fig12_grouped.yaml",
        "frozen",
        time={"duration": 52.0},
        clock={"mode": "realtime", "time_scale": 2.0},
    )
    u = up(path, run="frozen")
    pid = u.mesh()["pids"]["robot-5"]
    start = run_started(u)
    sleep_until(start + 7.0)  # t = 14 s, near convergence
    os.kill(pid, signal.SIGSTOP)
    try:
        # 8 s wall: planned around after 3 s (SILENT_LOST_FLOOR), inside the 10 s lease.
        sleep_until(start + 15.0)
    finally:
        os.kill(pid, signal.SIGCONT)
    rc, summary, err = u.finish()
    assert summary is not None, err
    story = json.dumps({"events": summary["events"], "robots": summary["robots"]}, default=str)
    assert rc == 0, err + story
    mine = [e for e in summary["events"] if e.get("robot") == 5]
    kinds = [e["event"] for e in mine]
    order = ["robot_silent", "robot_lost", "robot_left", "robot_heard", "robot_joined"]
    assert [k for k in kinds if k in order] == order, story
    ev = {e["event"]: e for e in mine}
    assert ev["robot_lost"]["cause"] == "silent", story
    assert ev["robot_lost"]["silent_ticks"] >= SILENT_LOST_TICKS
    assert ev["robot_joined"]["rejoined"] is True and ev["robot_joined"]["group"] == "a"
    left_tick, back_tick = ev["robot_left"]["tick"], ev["robot_joined"]["tick"]
    rec = read_recording(summary["recording"])
    # The rule, in ticks: its leave took effect at least 40 ticks after its last state.
    states = [m["tick"] for m in rec.messages["/robot_5/state"] if m["tick"] < left_tick]
    assert left_tick - max(states) >= SILENT_LOST_TICKS, (left_tick, max(states))
    # The roster without it, then with it again (where the plant had braked it).
    changes = [(m["event"], m["robot_id"]) for m in rec.messages["/membership"]]
    assert changes == [("leave", 5), ("join", 5)], changes
    leave, _ = rec.messages["/membership"]
    assert 5 not in [row[0] for row in leave["members"]["robots"]]
    assert leave["members"].get("suspended") is None  # the roster's, not the record's
    # Braked while frozen: still from max_age after its silence to its leave.
    dt = 0.05
    silent_t = ev["robot_silent"]["t"]
    poses = rec.messages["/robot_5/pose"]
    still = [(p["x"], p["y"]) for p in poses if silent_t + 0.6 <= p["t"] < left_tick * dt]
    assert len(still) > 10, len(still)
    assert np.ptp(np.array(still), axis=0).max() < 1e-9, "it moved while frozen"
    back = next(p for p in poses if p["tick"] >= back_tick)
    assert (back["x"], back["y"]) == pytest.approx(still[-1], abs=1e-6), "where it stood"
    # Planned around, the formation converged without it; planned in, with it.
    converged = [e["t"] for e in summary["events"] if e["event"] == "converged"]
    assert any(left_tick * dt <= t < back_tick * dt for t in converged), story
    assert summary["converged"] and summary["stopped_by"] == "duration", story
    assert 5 in summary["members"] and summary["lost"] == [], story
    assert abs(summary["robots"]["5"]["error"]) < summary["tolerance"], story


def test_a_join_flood_is_rate_limited_and_leaves_nothing_behind(up: Any, tmp_path: Path) -> None:
    path = scenario_file(
        tmp_path,
        "fig12_grouped.yaml",
        "flood",
        time={"duration": 26.0},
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
    summary = assert_ran_to_its_end(*u.finish())
    assert summary["members"] == list(range(1, 10))
    kinds = [e["event"] for e in summary["events"]]
    pending = [e["robot"] for e in summary["events"] if e["event"] == "join_pending"]
    assert 0 < len(pending) <= 4 + 2 * flooded + 1, "at most the burst and 2 a second"
    assert summary["joins_rate_limited"] >= 100 - len(pending) - 5
    # Pending until a token that never comes: nobody was planned in (issue 27).
    assert "robot_joined" not in kinds and summary["joins_abandoned"] == len(pending)
    assert after is not None


def test_a_flood_of_phantom_joins_costs_the_formation_nothing(
    up: Any, robots: Any, tmp_path: Path
) -> None:
    """Issue 27, item 1: a client (no credentials are needed without ``--users``) floods
    join requests and never becomes a robot. Every admission stays pending (no token), so
    nobody is re-planned: the membership changes once, when a real robot that asks during
    the flood joins. (Before issue 27 each phantom was planned in and the formation
    re-formed around it: the first convergence came 24.6 s later or never.) The rule is
    asserted, not a convergence time: two realtime meshes side by side on a busy machine
    miss their deadlines apart (docs/testing.md)."""
    duration = 40.0  # s of the run: 20 s wall at time scale 2
    u = up(
        scenario_file(
            tmp_path,
            "fig12_grouped.yaml",
            "phantoms",
            time={"duration": duration},
            clock={"mode": "realtime", "time_scale": 2.0},
        ),
        run="phantoms",
    )
    mesh = u.mesh()
    run, endpoint = mesh["run"], mesh["join_endpoints"][0]
    start = run_started(u)
    flood = ZenohTransport.connect([endpoint])
    real: Any = None
    try:
        # 250 phantoms at 20 a second from t = 1 s to t = 26 s of the run, through the
        # formation's forming (it converges at about t = 13.3 s; sim says so too).
        sleep_until(start + 0.5)
        for n in range(250):
            if n == 190:  # t = 20 s: a real robot asks, among the phantoms
                real = robots("--connect", endpoint, "--run", run)
            pub = flood.publisher(keys.join(run, f"phantom{n}"), command=True)
            pub.put(
                encode(JoinRequest(nonce=f"phantom{n}", wall=time.time(), started=0.0, want={}))
            )
            time.sleep(0.05)
    finally:
        flood.close()
    line, _ = await_join(real, "the real robot to join")
    assert line.startswith("joined run"), line
    rid = int(line.split("as robot ", 1)[1].split(",", 1)[0])
    summary = assert_ran_to_its_end(*u.finish())
    story = json.dumps({"events": summary["events"], "robots": summary["robots"]}, default=str)
    events = summary["events"]
    pending = [e["robot"] for e in events if e["event"] == "join_pending"]
    joined = [e for e in events if e["event"] == "robot_joined"]
    # The rule: admissions stayed pending; the real robot alone was planned in, once.
    assert len(pending) >= 10 and rid in pending, story
    assert [e["robot"] for e in joined] == [rid], story
    abandoned = [e["robot"] for e in events if e["event"] == "join_abandoned"]
    assert sorted([*abandoned, rid]) == sorted(pending), story
    assert summary["joins_abandoned"] == len(abandoned)
    assert summary["members"] == [*range(1, 10), rid], story
    assert "robot_left" not in [e["event"] for e in events], story
    rec = read_recording(summary["recording"], topics={"/membership"})
    assert [(m["event"], m["robot_id"]) for m in rec.messages["/membership"]] == [("join", rid)]


def test_an_authenticated_robot_cannot_stop_the_run_or_rewrite_the_roster(
    up: Any, robots: Any, tmp_path: Path
) -> None:
    users = tmp_path / "users.txt"
    users.write_text("robot-21:battery-staple-21\n")
    path = scenario_file(
        tmp_path,
        "fig09_triangle.yaml",
        "hijack",
        time={"duration": 22.0},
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
    # Not stopped, and robot 3 never planned out (whether it converged is not the point).
    summary = assert_ran_to_its_end(*u.finish())
    assert 3 in summary["members"]
    rec = read_recording(summary["recording"], topics={"/membership"})
    changes = [(m["event"], m["robot_id"]) for m in rec.messages["/membership"]]
    assert changes == [("join", 21)], "a forged roster changed the membership"
    by_key: dict[str, int] = {}
    for a in summary["denied"]["attempts"]:
        by_key[a["key"]] = by_key.get(a["key"], 0) + a["count"]
    assert by_key.get(keys.control(run), 0) >= 10, by_key
    assert by_key.get(keys.roster(run), 0) >= 10, by_key
    assert by_key.get(keys.progress(run), 0) >= 10, by_key
    assert heard == []  # denied at the router: nothing got through to the listener
    wait_for(lambda: attacker.poll() is not None, 15.0, "the joined robot to stop with the run")


def test_a_stop_forged_on_a_mesh_without_users_is_reported_as_a_stop_request(
    up: Any, tmp_path: Path
) -> None:
    """Without ``--users`` any client may publish on the run's control key, and the plant
    and robots obey a stop: the run ends. The summary says a stop was requested (not that
    the plant was lost), and ``up`` exits as for a stop asked for (130), not a failure."""
    path = scenario_file(tmp_path, "fig09_triangle.yaml", "forged-stop", time={"duration": 600.0})
    u = up(path, run="forged-stop")
    run_started(u)
    mesh = u.mesh()
    forger = ZenohTransport.connect([mesh["endpoint"]])
    sent = time.time()
    try:
        stop = forger.publisher(keys.control(mesh["run"]), command=True)
        stop.put(encode(Control(command="stop", stamp=0.0, wall=sent)))
        rc, summary, err = u.finish(timeout=60.0)
    finally:
        forger.close()
    assert summary is not None, err
    events = [e["event"] for e in summary["events"]]
    assert summary["stopped_by"] == "stop_request", events
    assert rc == 130, err
    assert "plant_lost" not in events and summary["lost"] == []
    (requested,) = [e for e in summary["events"] if e["event"] == "stop_requested"]
    assert requested["requested_wall"] >= sent
