"""Kill drills: robots of a running realtime mesh die (SIGKILL), one or two at once, a
follower, a group leader or a robot that joined; the run must end normally (exit 0), the
formation re-planned and converged again, and the recording readable and analysed to the
live figures. Before issue 10, the first departure killed the supervisor."""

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

pytestmark = pytest.mark.integration

FIG12 = "fig12_grouped.yaml"  # groups a: 1 (path leader), 4, 5; b: 2, 6, 7; c: 3, 8, 9
KILL_AT = 7.0  # s wall after the start: t = 14 s of simulation (time scale 2), near convergence


def _drill(up: Any, tmp_path: Path, name: str, duration: float = 44.0) -> Any:
    """fig12 at twice real time for ``duration`` s of run time: 44 s where a group loses
    its leader (its re-forming took up to 16 s after the loss, under load, at t = 14 s),
    less where a follower goes (2 s after it)."""
    path = scenario_file(
        tmp_path,
        FIG12,
        name,
        time={"duration": duration},
        clock={"mode": "realtime", "time_scale": 2.0},
    )
    return up(path, run=name)


def _kill(pid: int) -> None:
    os.kill(pid, signal.SIGKILL)


def _check_after(summary: dict[str, Any] | None, err: str, rc: int, gone: list[int]) -> None:
    """Exit 0, every robot in ``gone`` lost and left, the rest converged, the recording
    analysed to the live figures."""
    assert summary is not None, err
    # What happened, should it fail: the events and every robot's figures.
    story = json.dumps({"events": summary["events"], "robots": summary["robots"]}, default=str)
    assert rc == 0, err + story
    events = [(e["event"], e.get("robot")) for e in summary["events"]]
    for rid in gone:
        assert ("robot_lost", rid) in events, events
        assert ("robot_left", rid) in events, events
        assert rid not in summary["members"]
    assert summary["converged"], story
    assert summary["stopped_by"] == "duration"
    leader = 1
    for rid in summary["members"]:
        if rid != leader:
            final = summary["robots"][str(rid)]["error"]
            assert abs(final) < summary["tolerance"], (rid, final)
    left = [m for m in read_recording(summary["recording"]).messages["/membership"]]
    assert sorted(m["robot_id"] for m in left if m["event"] == "leave") == sorted(gone)
    report = analyze_file(summary["recording"]).report()
    assert_replays_live(summary, report)


@pytest.mark.parametrize(
    ("who", "gone"),
    [("follower", [5]), ("group_leader", [2]), ("two_at_once", [6, 8])],
)
def test_robots_killed_mid_run(up: Any, tmp_path: Path, who: str, gone: list[int]) -> None:
    u = _drill(up, tmp_path, f"kill-{who}", 32.0 if who == "follower" else 44.0)
    pids = u.mesh()["pids"]
    sleep_until(run_started(u) + KILL_AT)
    for rid in gone:
        _kill(pids[f"robot-{rid}"])
    rc, summary, err = u.finish()
    _check_after(summary, err, rc, gone)
    if who == "group_leader":
        # Its nearest follower took its place: group b still has a leader, and two members.
        assert summary is not None
        assert 2 not in summary["members"] and {6, 7} <= set(summary["members"])


def test_a_joined_robot_killed_mid_run(up: Any, robots: Any, tmp_path: Path) -> None:
    u = _drill(up, tmp_path, "kill-joined", 32.0)
    mesh = u.mesh()
    run_started(u)  # joins are answered from then on
    joined = robots("--connect", mesh["join_endpoints"][0], "--run", mesh["run"], "--id", "20")
    line, _ = await_join(joined, "robot 20 to join")
    assert "as robot 20" in line, line
    time.sleep(4.0)
    _kill(joined.pid)
    rc, summary, err = u.finish()
    _check_after(summary, err, rc, [20])
