"""Robots joining a running mesh with ``gcf-mesh robot --connect`` (real processes, real
Zenoh on 127.0.0.1), and leaving it."""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest

from gcf_mesh import keys
from gcf_mesh.analysis.analyze import analyze_file
from gcf_mesh.messages import JoinRequest, encode
from gcf_mesh.recording.reader import read_recording
from gcf_mesh.transport.zenoh_transport import ZenohTransport
from tests.integration.conftest import (
    assert_ran_to_its_end,
    assert_replays_live,
    await_join,
    scenario_file,
)

pytestmark = pytest.mark.integration

FIG12 = "fig12_grouped.yaml"


def test_robots_join_a_running_mesh_and_one_leaves(up: Any, robots: Any, tmp_path: Path) -> None:
    path = scenario_file(
        tmp_path,
        FIG12,
        "join",
        time={"duration": 45.0},
        clock={"mode": "realtime", "time_scale": 2.0},
    )
    u = up(path, run="join")
    mesh = u.mesh()
    endpoint = mesh["join_endpoints"][0]
    # Wait until the run has started (a roster is published from then on).
    time.sleep(3.0)
    a = robots("--connect", endpoint, "--run", mesh["run"], "--id", "42", "--group", "b")
    line_a, a_err = await_join(a, "robot 42 to join")
    assert line_a.startswith("joined run") and "as robot 42, group b" in line_a, line_a
    # Without --run it finds the only run live; it gets the next id never used.
    b = robots("--connect", endpoint)
    line_b, _ = await_join(b, "the second robot to join")
    assert line_b.startswith("joined run") and "as robot 43," in line_b, line_b
    time.sleep(4.0)
    b.terminate()  # a clean exit: its liveliness token goes, the formation re-plans
    assert b.wait(10) == 130
    rc, summary, err = u.finish()
    assert a.wait(15) == 0, a_err
    assert summary is not None, err
    story = json.dumps({"events": summary["events"], "robots": summary["robots"]}, default=str)
    # The rule, not this machine's pace: the run went to its end, only the leaver lost, and
    # the formation re-formed with its joiners after the last change of membership (under
    # load a realtime formation may drift out of tolerance later: seen at t = 40.7 s of 45,
    # its robots late for 1.7 % of their deadlines; that the law holds is checked in lockstep).
    assert_ran_to_its_end(rc, summary, err, lost=[43])
    events = summary["events"]
    left = max(e["t"] for e in events if e["event"] == "robot_left")
    assert any(e["event"] == "converged" and e["t"] > left for e in events), story
    assert 42 in summary["members"] and 43 not in summary["members"]
    kinds = [(e["event"], e.get("robot")) for e in summary["events"]]
    assert ("robot_joined", 42) in kinds and ("robot_joined", 43) in kinds
    assert ("robot_left", 43) in kinds and ("robot_in_formation", 42) in kinds
    join = summary["joins"]["42"]
    assert join["group"] == "b" and join["in_formation_t"] is not None
    assert 0 < join["connect_to_formation_s"] < 60
    assert summary["malformed"] == 0
    # The recording has the joins and the leave, and analyze replays them to the same figure.
    rec = read_recording(summary["recording"], topics={"/membership"})
    assert [(m["event"], m["robot_id"]) for m in rec.messages["/membership"]] == [
        ("join", 42),
        ("join", 43),
        ("leave", 43),
    ]
    report = analyze_file(summary["recording"]).report()
    assert_replays_live(summary, report)
    # The text report and the plots take robots that came and went.
    plots = tmp_path / "plots"
    proc = subprocess.run(
        [sys.executable, "-m", "gcf_mesh", "analyze", summary["recording"], "--plot", str(plots)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 0, proc.stderr
    assert any(line.split()[:1] == ["43"] for line in proc.stdout.splitlines()), proc.stdout
    assert (plots / "trajectories.png").stat().st_size > 0


def test_join_refusals_are_clear_and_a_silent_admission_is_undone(
    up: Any, robots: Any, tmp_path: Path
) -> None:
    path = scenario_file(
        tmp_path,
        FIG12,
        "refuse",
        time={"duration": 30.0},
        clock={"mode": "realtime", "time_scale": 2.0},
    )
    u = up(path, run="refuse")
    mesh = u.mesh()
    run, endpoint = mesh["run"], mesh["join_endpoints"][0]
    taken = robots("--connect", endpoint, "--run", run, "--id", "3")
    _, err = taken.communicate(timeout=40)
    assert taken.returncode == 3
    assert "refused the join: robot id 3 is in use" in err, err
    nogroup = robots("--connect", endpoint, "--run", run, "--group", "zz")
    _, err = nogroup.communicate(timeout=40)
    assert nogroup.returncode == 3 and "no group 'zz'" in err, err
    huge = robots("--connect", endpoint, "--run", run, "--slot", "1e300,0")
    _, err = huge.communicate(timeout=40)
    assert huge.returncode == 3 and "within +-1e+06" in err, err
    # A slot 30 m out on the outside of the 0.1 rad/s turn moves at 4 m/s: it could never
    # be held by a 2 m/s robot, so the join is refused rather than admitted to lag for good.
    outer = robots("--connect", endpoint, "--run", run, "--group", "b", "--slot", "0,-30")
    _, err = outer.communicate(timeout=40)
    assert outer.returncode == 3, err
    assert "refused the join: robot 10 cannot join group b: robot 10's slot (0, -30) m" in err
    assert "needs 4 m/s" in err and "its v_max is 2 m/s" in err and "(--slot)" in err, err
    nobody = robots("--connect", endpoint, "--run", "no-such-run", "--timeout", "2")
    _, err = nobody.communicate(timeout=40)
    assert nobody.returncode == 3 and "no answer from the supervisor" in err, err
    # Asked to join, admitted (pending), never there (no robot process ever holds its token).
    ghost = ZenohTransport.connect([endpoint])
    try:
        pub = ghost.publisher(keys.join(run, "ghost"), command=True)
        for _ in range(3):
            pub.put(encode(JoinRequest(nonce="ghost", wall=time.time(), started=0.0, want={})))
            time.sleep(0.3)
    finally:
        ghost.close()
    summary = assert_ran_to_its_end(*u.finish())  # converging is not the point here
    refused = [e for e in summary["events"] if e["event"] == "join_refused"]
    assert len(refused) == 4
    kinds = [(e["event"], e.get("robot")) for e in summary["events"]]
    # Pending until its token comes, which it never does: never planned in, nothing undone.
    assert ("join_pending", 10) in kinds and ("join_abandoned", 10) in kinds, kinds
    assert ("robot_joined", 10) not in kinds and ("robot_left", 10) not in kinds, kinds
    assert summary["joins_abandoned"] == 1 and summary["joins"] == {}
    assert summary["members"] == list(range(1, 10))


def test_up_does_not_offer_joins_it_would_refuse(robots: Any, tmp_path: Path) -> None:
    """Issue 24: a lockstep ``up`` of an explicit topology printed "robots can join at ...";
    every join would have been refused. It says why no robot can join instead."""
    path = scenario_file(
        tmp_path,
        "fig08_triangle_column.yaml",
        "nojoin",
        time={"duration": 1.0},
        clock={"mode": "lockstep"},
    )
    runs = tmp_path / "runs"
    up = robots(str(path), "--headless", "--runs-dir", str(runs), "--run", "nojoin", command="up")
    out, err = up.communicate(timeout=60)
    assert up.returncode in (0, 1), err
    assert "can join at" not in out, out
    first = out.splitlines()[0]
    assert first.startswith(
        "run nojoin: no robot can join: robots can join realtime runs only (a lockstep run "
        "waits for a fixed set) (the mesh's router: tcp/127.0.0.1:"
    ), out
