"""Path-leader failover drills (issue 13, item 1): the path leader of a running realtime
mesh dies (SIGKILL, or a clean SIGTERM), then its successor too; a successor must lead
within 1 s of the loss being seen, take the path over, and the formation converge again;
live and recorded figures agree. The edges: a one-group formation (a follower is elected)
and the last robot alive being the path leader (nobody to elect: said, no crash)."""

from __future__ import annotations

import json
import os
import signal
import time
from pathlib import Path
from typing import Any

import pytest

from gcf_mesh.analysis.analyze import analyze_file
from gcf_mesh.recording.reader import read_recording
from tests.integration.conftest import (
    assert_replays_live,
    await_join,
    run_started,
    scenario_file,
    sleep_until,
)
from tests.integration.test_departures import FIG12, KILL_AT, _drill

pytestmark = pytest.mark.integration

SUCCESSOR_WITHIN = 1.0  # s wall from the loss seen to the successor leading (issue 13)
CIRCLE = (1.0, 0.1)  # fig12's path: v [m/s], omega [rad/s]


def _story(summary: dict[str, Any]) -> str:
    return json.dumps(
        {"events": summary["events"], "robots": summary["robots"], "f": summary["failovers"]},
        default=str,
    )


def _check_failovers(
    summary: dict[str, Any] | None,
    err: str,
    rc: int,
    chain: list[tuple[int, int]],
    back: tuple[int, ...] = (),
) -> dict[str, Any]:
    """Exit 0; each ``(lost, elected)`` of ``chain`` in order, its successor leading within
    1 s of the loss being seen and the formation converged again; the followers in
    tolerance at the end; the recording analysed to the same failover figures. ``back``:
    lost robots that joined again (as followers)."""
    assert summary is not None, err
    story = _story(summary)
    assert rc == 0, err + story
    failovers = summary["failovers"]
    assert [(f["lost"], f["elected"]) for f in failovers] == chain, story
    events = [(e["event"], e.get("robot")) for e in summary["events"]]
    for lost, elected in chain:
        assert ("leader_lost", lost) in events, events
        assert ("leader_elected", elected) in events, events
        assert (lost in summary["members"]) == (lost in back)
    assert ("no_replan", chain[0][0]) not in events
    for f in failovers:
        assert 0.0 <= f["loss_to_leader_wall_s"] < SUCCESSOR_WITHIN, story
        assert f["loss_to_leader_run_s"] > 0.0
        assert f["loss_to_converged_wall_s"] is not None, story
        assert f["loss_to_converged_run_s"] >= 0.0
        assert not f["interrupted"]
        assert "nearest the lost leader" in f["why"]
    assert summary["converged"], story
    assert summary["stopped_by"] == "duration"
    leader = chain[-1][1]
    for rid in summary["members"]:
        if rid != leader:
            final = summary["robots"][str(rid)]["error"]
            assert abs(final) < summary["tolerance"], (rid, final, story)
    # The recording: the leaves carry the new path leader; analyze replays the same figures.
    rec = read_recording(summary["recording"])
    leaves = [m for m in rec.messages["/membership"] if m["event"] == "leave"]
    assert [m["robot_id"] for m in leaves] == [lost for lost, _ in chain]
    assert [m["members"]["path_leader"] for m in leaves] == [e for _, e in chain]
    # A lost leader that came back is a follower: the path leader stays the successor.
    joins = [m for m in rec.messages["/membership"] if m["event"] == "join"]
    assert sorted(m["robot_id"] for m in joins) == sorted(back)
    assert all(m["members"]["path_leader"] == leader for m in joins)
    report = analyze_file(summary["recording"]).report()
    assert_replays_live(summary, report)
    # Each successor drives the path from its elected tick on (its own commands, recorded),
    # the first of them within 1 s of the loss being seen.
    for f in failovers:
        cmds = [
            m for m in rec.messages[f"/robot_{f['elected']}/cmd"] if m["tick"] >= f["elected_tick"]
        ]
        assert cmds, story
        first = min(cmds, key=lambda m: m["tick"])
        assert (first["v"], first["omega"]) == pytest.approx(CIRCLE), first
        sent = first["timestamp"]["sec"] + first["timestamp"]["nsec"] * 1e-9
        assert sent - f["loss_wall"] < SUCCESSOR_WITHIN, (sent, f)
    return summary


def test_path_leader_killed(up: Any, tmp_path: Path) -> None:
    u = _drill(up, tmp_path, "kill-path-leader")
    pids = u.mesh()["pids"]
    sleep_until(run_started(u) + KILL_AT)
    os.kill(pids["robot-1"], signal.SIGKILL)
    rc, summary, err = u.finish()
    # 2 and 3 are equally near 1 (4 m) and heard by as many (3): the lowest id.
    s = _check_failovers(summary, err, rc, [(1, 2)])
    # The lost leader's group kept a leader (its nearest follower) and its other member.
    assert {4, 5} <= set(s["members"])


def test_successor_killed_too(up: Any, tmp_path: Path) -> None:
    path = scenario_file(
        tmp_path,
        FIG12,
        "kill-successor",
        time={"duration": 54.0},
        # At real time, not twice: two losses and two re-formations in one run starved its
        # robots at twice real time on a busy CI machine (the formation not back by t = 54 s).
        clock={"mode": "realtime", "time_scale": 1.0},
    )
    u = up(path, run="kill-successor")
    pids = u.mesh()["pids"]
    start = run_started(u)
    sleep_until(start + 2.0 * KILL_AT)  # t = 14 s, as the drills at twice real time
    os.kill(pids["robot-1"], signal.SIGKILL)
    # t = 30 s: 2 has led since about t = 15 s (the formation re-converged in 6 to 8 s).
    sleep_until(start + 2.0 * KILL_AT + 16.0)
    os.kill(pids["robot-2"], signal.SIGKILL)
    rc, summary, err = u.finish()
    # After 2: group leaders 4 (1's place, 4 m from 2) and 3 (8 m): 4.
    _check_failovers(summary, err, rc, [(1, 2), (2, 4)])


def test_path_leader_exits_cleanly_and_comes_back_as_a_follower(
    up: Any, robots: Any, tmp_path: Path
) -> None:
    u = _drill(up, tmp_path, "term-path-leader")
    mesh = u.mesh()
    start = run_started(u)
    sleep_until(start + KILL_AT)
    os.kill(mesh["pids"]["robot-1"], signal.SIGTERM)
    sleep_until(start + KILL_AT + 2.0)
    # Until its leave has taken effect its id is in use (a busy supervisor plans the loss
    # late: seen in CI 2 s after the exit), and a robot told so asks again, as a user would.
    deadline = time.monotonic() + 20.0
    while True:
        back = robots("--connect", mesh["join_endpoints"][0], "--run", mesh["run"], "--id", "1")
        line, _ = await_join(back, "robot 1 to join again")
        if "robot id 1 is in use" not in line or time.monotonic() > deadline:
            break
        back.wait(15)
        time.sleep(1.0)
    assert "as robot 1" in line, line
    rc, summary, err = u.finish()
    s = _check_failovers(summary, err, rc, [(1, 2)], back=(1,))
    assert s["joins"]["1"]["group"] in ("a", "b", "c")


def test_one_group_elects_a_follower(up: Any, tmp_path: Path) -> None:
    """fig09: one triangle group led by the path leader; no other group leader is left, so
    a follower is elected (4 and 6 are nearest 1, and heard by as many: the lowest id) and
    the group re-forms around it."""
    path = scenario_file(
        tmp_path,
        "fig09_triangle.yaml",
        "one-group",
        time={"duration": 32.0},
        clock={"mode": "realtime", "time_scale": 2.0},
    )
    u = up(path, run="one-group")
    pids = u.mesh()["pids"]
    sleep_until(run_started(u) + KILL_AT)
    os.kill(pids["robot-1"], signal.SIGKILL)
    rc, summary, err = u.finish()
    assert summary is not None, err
    story = _story(summary)
    assert rc == 0, err + story
    (f,) = summary["failovers"]
    assert (f["lost"], f["elected"]) == (1, 4), story
    assert "no other group leader" in f["why"]
    assert f["loss_to_leader_wall_s"] < SUCCESSOR_WITHIN
    assert f["loss_to_converged_wall_s"] is not None, story
    assert summary["converged"], story
    report = analyze_file(summary["recording"]).report()
    assert report["failovers"] == summary["failovers"]


def test_last_robot_alive_is_the_path_leader(up: Any, tmp_path: Path) -> None:
    """Two robots: the follower dies, then the path leader: nobody is left to elect. The
    supervisor says so (no_successor) and the run ends with its summary."""
    path = scenario_file(
        tmp_path,
        FIG12,
        "last-robot",
        robots=[
            {"id": 1, "pose": [0.0, 0.0, 0.0], "v_max": 1.0, "omega_max": 0.2},
            {"id": 4, "pose": [-5.0, 2.0, 0.0]},
        ],
        groups=[
            {
                "name": "a",
                "leader": 1,
                "members": [1, 4],
                "formation": {"shape": "wedge", "spacing": 1.5},
            }
        ],
        leaders_formation=None,
        time={"duration": 16.0},
        clock={"mode": "realtime", "time_scale": 2.0},
    )
    text = path.read_text().replace("leaders_formation: null\n", "")
    path.write_text(text)
    u = up(path, run="last-robot")
    pids = u.mesh()["pids"]
    start = run_started(u)
    sleep_until(start + 2.0)
    os.kill(pids["robot-4"], signal.SIGKILL)
    sleep_until(start + 3.0)
    os.kill(pids["robot-1"], signal.SIGKILL)
    rc, summary, err = u.finish()
    assert summary is not None, err
    story = _story(summary)
    events = [(e["event"], e.get("robot")) for e in summary["events"]]
    assert ("robot_left", 4) in events, story
    assert ("leader_lost", 1) in events, story
    assert ("no_successor", 1) in events, story
    reason = next(e["reason"] for e in summary["events"] if e["event"] == "no_successor")
    assert "nobody to elect" in reason
    (f,) = summary["failovers"]
    assert f["elected"] is None and f["loss_to_leader_wall_s"] is None
    assert "Traceback" not in err, err
    assert summary["stopped_by"] in ("duration", "plant_lost"), story
    assert rc in (0, 1), err + story


def test_the_successor_continues_a_waypoint_path_where_the_leader_left_it(
    up: Any, tmp_path: Path
) -> None:
    # Fig. 12's team on two waypoints: east to (6, 0), then north to (6, 40). By t = 14 s
    # (in sim) the path leader has passed the first and drives north (y = 5 m): a successor
    # that restarted the path would turn back south to (6, 0).
    goal = (6.0, 40.0)
    path = scenario_file(
        tmp_path,
        FIG12,
        "waypoints",
        time={"duration": 44.0},
        clock={"mode": "realtime", "time_scale": 2.0},
        leader={
            "id": 1,
            "path": {
                "type": "waypoints",
                "points": [[6.0, 0.0], list(goal)],
                "m": 0.5,
                "k": 0.2,
                "k_heading": 1.0,
                "tolerance": 0.5,
            },
        },
    )
    u = up(path, run="waypoints")
    pids = u.mesh()["pids"]
    sleep_until(run_started(u) + KILL_AT)
    os.kill(pids["robot-1"], signal.SIGKILL)
    rc, summary, err = u.finish()
    assert summary is not None, err
    story = _story(summary)
    assert rc in (0, 1), err  # converged or not is not the point here
    (failover,) = summary["failovers"]
    assert (failover["lost"], failover["elected"]) == (1, 2), story
    assert failover["path_index"] == 1, story  # the leader's state: the second waypoint
    assert failover["loss_to_leader_wall_s"] < SUCCESSOR_WITHIN, story
    rec = read_recording(summary["recording"])
    poses = sorted(
        (m for m in rec.messages["/robot_2/pose"] if m["tick"] >= failover["elected_tick"]),
        key=lambda m: m["tick"],
    )
    first, last = poses[0], poses[-1]

    def to_goal(m: dict[str, Any]) -> float:
        return float(((m["x"] - goal[0]) ** 2 + (m["y"] - goal[1]) ** 2) ** 0.5)

    # On to the second waypoint: north, and nearer it by more than 10 m of the ~15 m it
    # could drive (0.5 m/s and up, for the 30 s left), never back toward the first.
    assert last["y"] - first["y"] > 10.0, (first, last)
    assert to_goal(first) - to_goal(last) > 10.0, (first, last)
    assert min(m["y"] for m in poses) > first["y"] - 1.0, story
    # The recording carries the path state: the lost leader's before, the successor's after.
    led = [m for m in rec.messages["/robot_2/state"] if m["tick"] >= failover["elected_tick"]]
    assert led and {m["path_index"] for m in led} == {1}, story
    before = [m for m in rec.messages["/robot_1/state"] if m["tick"] >= 200]
    assert before and {m["path_index"] for m in before} == {1}, story


def test_two_leaders_killed_at_once_are_one_change_and_a_live_robot_leads(
    up: Any, tmp_path: Path
) -> None:
    """Issue 27, item 2: SIGKILL of the path leader (1) and a group leader (3) in the same
    instant. Before, the outcome depended on which loss was handled first (a dead robot
    elected, then replaced; or a group re-planned, then re-planned again). The losses seen
    within the supervisor's window (0.4 s wall) are one change, planned once: exactly one
    ``replanned``, both leaves at its tick and version, a live robot elected (2: the group
    leader left nearest 1, out-degree over c's new leader 8), and the formation converges
    again. (Group leader 2 with 1 elects 3, whose plan puts 6 and 7 within 1.5 m of the
    circle's centre, where GCF does not converge, in ``sim`` too: see docs/failover.md.)"""
    u = _drill(up, tmp_path, "kill-two-leaders")
    pids = u.mesh()["pids"]
    sleep_until(run_started(u) + KILL_AT)
    os.kill(pids["robot-1"], signal.SIGKILL)
    os.kill(pids["robot-3"], signal.SIGKILL)
    rc, summary, err = u.finish()
    assert summary is not None, err
    story = _story(summary)
    assert rc == 0, err + story
    events = summary["events"]
    (replanned,) = [e for e in events if e["event"] == "replanned"]
    assert sorted(replanned["lost"]) == [1, 3] and replanned["elected"] == 2, story
    left = [e for e in events if e["event"] == "robot_left"]
    assert sorted(e["robot"] for e in left) == [1, 3], story
    assert {e["tick"] for e in left} == {replanned["tick"]}, story
    elected = [e["robot"] for e in events if e["event"] == "leader_elected"]
    assert elected == [2], story
    (f,) = summary["failovers"]
    assert (f["lost"], f["elected"]) == (1, 2), story
    assert f["elected_tick"] == replanned["tick"]
    assert 0.0 <= f["loss_to_leader_wall_s"] < SUCCESSOR_WITHIN, story
    assert f["loss_to_converged_run_s"] is not None and not f["interrupted"], story
    assert summary["converged"] and summary["stopped_by"] == "duration", story
    assert sorted(summary["members"]) == [2, 4, 5, 6, 7, 8, 9]
    for rid in summary["members"]:
        if rid != 2:
            final = summary["robots"][str(rid)]["error"]
            assert abs(final) < summary["tolerance"], (rid, final, story)
    # The one change in the recording: both leaves, one version, the new path leader 2;
    # the elected robot was alive: its own commands drive the path from its tick on.
    rec = read_recording(summary["recording"])
    leaves = [m for m in rec.messages["/membership"] if m["event"] == "leave"]
    assert sorted(m["robot_id"] for m in leaves) == [1, 3]
    assert len({m["version"] for m in leaves}) == 1
    assert {m["members"]["path_leader"] for m in leaves} == {2}
    cmds = [m for m in rec.messages["/robot_2/cmd"] if m["tick"] >= f["elected_tick"]]
    assert cmds, story
    first = min(cmds, key=lambda m: m["tick"])
    assert (first["v"], first["omega"]) == pytest.approx(CIRCLE), first
    assert_replays_live(summary, analyze_file(summary["recording"]).report())
