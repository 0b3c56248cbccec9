"""``gcf-mesh formation``: switching a formation in a running realtime mesh on demand (real
processes, real Zenoh on 127.0.0.1), refusals, and access control on a ``--users`` mesh."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

from gcf_mesh.analysis.analyze import analyze_file
from gcf_mesh.recording.reader import read_recording
from tests.integration.conftest import run_started, scenario_file, sleep_until

pytestmark = pytest.mark.integration


def _formation(robots: Any, run: str, endpoint: str, *args: str) -> tuple[int, str, str]:
    proc = robots(run, "--connect", endpoint, *args, command="formation")
    out, err = proc.communicate(timeout=60)
    return proc.returncode, out, err


def test_a_live_switch_is_made_at_one_tick_and_bad_requests_are_refused(
    up: Any, robots: Any, tmp_path: Path
) -> None:
    path = scenario_file(
        tmp_path,
        "fig12_grouped.yaml",
        "live",
        time={"duration": 30.0},
        clock={"mode": "realtime", "time_scale": 1.0},
    )
    u = up(path, run="live-switch")
    mesh = u.mesh()
    run, endpoint = mesh["run"], mesh["join_endpoints"][0]
    start = run_started(u)
    sleep_until(start + 10.0)  # the wedges are formed by then (sim: 7.55 s)
    rc, out, err = _formation(robots, run, endpoint, "--group", "b", "--shape", "column")
    assert rc == 0, err
    assert out.startswith("switched: b switches at tick "), out
    tick = int(out.split("tick ")[1].split()[0])
    assert 200 < tick < 300
    rc, out, err = _formation(robots, run, endpoint, "--group", "zz", "--shape", "wedge")
    assert rc == 3 and "refused" in err and "no group 'zz'" in err, err
    rc, out, err = _formation(robots, run, endpoint, "--group", "a", "--shape", "blob")
    assert rc == 3 and "refused" in err and "expected one of" in err, err
    rc, out, err = _formation(
        robots, run, endpoint, "--group", "a", "--shape", "wedge", "--spacing", "-1"
    )
    assert rc == 2 and "--spacing" in err, err
    rc, out, err = _formation(
        robots, "no-such-run", endpoint, "--group", "a", "--shape", "wedge", "--timeout", "2"
    )
    assert rc == 3 and "no answer" in err, err
    rc_up, summary, up_err = u.finish()
    assert rc_up in (0, 1), up_err
    assert summary is not None
    assert summary["formations_refused"] == 2
    [switch] = summary["switches"]
    assert (switch["tick"], switch["group"], switch["source"]) == (tick, "b", "request")
    assert switch["formation"] == {"shape": "column", "spacing": 1.5}  # its own spacing
    assert switch["robots"] == [6, 7]
    assert switch["reformed"], json.dumps(summary["switches"])
    assert summary["converged"]
    refused = [e for e in summary["events"] if e["event"] == "switch_refused"]
    assert len(refused) == 2
    rec = read_recording(summary["recording"], topics={"/formation"})
    [record] = rec.messages["/formation"]
    assert (record["tick"], record["group"], record["source"]) == (tick, "b", "request")
    report = analyze_file(summary["recording"]).report()
    assert [(s["tick"], s["reform_time"]) for s in report["switches"]] == [
        (tick, switch["reform_time"])
    ]


def test_only_an_operator_may_change_formations_on_a_users_mesh(
    up: Any, robots: Any, tmp_path: Path
) -> None:
    users = tmp_path / "users.txt"
    users.write_text("robot-20:correct-horse-20\noperator-ann:tr0ub4dor-ann\n")
    robot_pw, ann_pw, wrong = tmp_path / "pw20", tmp_path / "pw-ann", tmp_path / "wrong"
    robot_pw.write_text("correct-horse-20\n")
    ann_pw.write_text("tr0ub4dor-ann\n")
    wrong.write_text("not-it\n")
    path = scenario_file(
        tmp_path,
        "fig12_grouped.yaml",
        "secure",
        time={"duration": 20.0},
        clock={"mode": "realtime", "time_scale": 2.0},
    )
    u = up(path, "--users", str(users), run="secure-switch")
    mesh = u.mesh()
    run, endpoint = mesh["run"], mesh["join_endpoints"][0]
    # The operator may (asked until the run has started: before, nothing answers).
    rc, out, err = _formation(
        robots, run, endpoint, "--group", "c", "--shape", "line", "--spacing", "1.2",
        "--user", "operator-ann", "--password-file", str(ann_pw), "--timeout", "40",
    )  # fmt: skip
    assert rc == 0 and out.startswith("switched: c switches at tick "), (out, err)
    ask = ("--group", "c", "--shape", "wedge", "--timeout", "3")
    # A robot's credentials do not allow it: the router drops the request, nothing answers
    # (the run is running: the operator's was answered).
    rc, _, err = _formation(
        robots, run, endpoint, *ask, "--user", "robot-20", "--password-file", str(robot_pw)
    )
    assert rc == 3 and "no answer" in err, err
    rc, _, err = _formation(robots, run, endpoint, *ask)  # no credentials
    assert rc == 3 and "refused the session" in err, err
    rc, _, err = _formation(
        robots, run, endpoint, *ask, "--user", "operator-ann", "--password-file", str(wrong)
    )
    assert rc == 3 and "refused the session" in err, err
    _, summary, up_err = u.finish()
    assert summary is not None, up_err
    assert [(s["group"], s["source"]) for s in summary["switches"]] == [("c", "request")]
    assert summary["formations_refused"] == 0
