"""Formation switching with real processes (issue 13, item 2): the shipped scheduled
wedge -> column -> wedge switch under ``gcf-mesh up`` in lockstep equals ``gcf-mesh sim``
at every tick, and in realtime every node switches at the schedule's ticks, a robot that
joins after the switch is planned into the column, and ``analyze`` gives the live figures."""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from gcf_mesh.analysis.analyze import analyze_file, pose_history, robot_ids
from gcf_mesh.laws import law_of, load_scenario, with_options
from gcf_mesh.membership import decode_members
from gcf_mesh.recording.reader import read_recording
from gcf_mesh.scenario import Scenario, formations_in_force
from tests.integration.conftest import (
    CONFIGS,
    await_join,
    run_started,
    scenario_file,
    sleep_until,
)

pytestmark = pytest.mark.integration

SHIPPED = "switch_wedge_column.yaml"


def _figures(switches: list[dict[str, Any]]) -> list[tuple[int, str, float | None]]:
    return [(sw["tick"], sw["group"], sw["reform_time"]) for sw in switches]


def _switched_at_300(recording: str, spec: Scenario, until: int) -> None:
    """Every robot's recorded states carry its old slot before tick 300 and its column slot
    from tick 300 to ``until``: each node switched at that one tick."""
    before, column = formations_in_force(spec)[:2]
    rec = read_recording(recording, topics={f"/robot_{r}/state" for r in spec.ids})
    for r in spec.ids:
        states = [m for m in rec.messages[f"/robot_{r}/state"] if 0 <= m["tick"] < until]
        old = [(m["slot"]["x"], m["slot"]["y"]) for m in states if m["tick"] < 300]
        new = [(m["slot"]["x"], m["slot"]["y"]) for m in states if m["tick"] >= 300]
        assert old and new, r
        assert set(old) == {before[1].slots[r]}, r
        assert set(new) == {column[1].slots[r]}, r


def test_the_scheduled_switch_in_lockstep_equals_sim_at_every_tick(up: Any, tmp_path: Path) -> None:
    path = scenario_file(tmp_path, SHIPPED, "lockstep", clock={"mode": "lockstep"})
    rc, summary, err = up(path, run="switch-lockstep").finish(timeout=300)
    assert rc == 0, err
    assert summary is not None
    spec = load_scenario(path)
    run = law_of(spec).simulate(spec)
    sim = run.summary()
    assert summary["ticks"] == spec.steps + 1
    assert summary["convergence_time"] == pytest.approx(sim["convergence_time"])
    assert _figures(summary["switches"]) == _figures(sim["switches"])
    # Every recorded pose of every tick, switch ticks included, is sim's to 1e-9.
    a = analyze_file(summary["recording"])
    times, poses, _, _ = pose_history(a)
    order = [spec.index(r) for r in robot_ids(a)]
    assert times.size == spec.steps + 1
    assert np.abs(poses - run.poses[:, :, order]).max() < 1e-9
    assert isinstance(spec, Scenario)
    _switched_at_300(summary["recording"], spec, 600)
    report = a.report()
    assert _figures(report["switches"]) == _figures(sim["switches"])
    assert report["convergence_time"] == sim["convergence_time"]
    # The text report lists the switches; the plots are written with them marked.
    plots = tmp_path / "plots"
    proc = subprocess.run(
        [sys.executable, "-m", "gcf_mesh", "analyze", summary["recording"], "--plot", str(plots)],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert proc.returncode == 0, proc.stderr
    assert "re-formed in" in proc.stdout
    assert sum(line.split()[-2:] == ["12.20", "s"] for line in proc.stdout.splitlines()) == 2
    for name in ("trajectories.png", "e_f.png"):
        assert (plots / name).stat().st_size > 10_000


def test_a_realtime_run_switches_on_schedule_and_a_join_keeps_the_column(
    up: Any, robots: Any, tmp_path: Path
) -> None:
    path = scenario_file(
        tmp_path, SHIPPED, "realtime", clock={"mode": "realtime", "time_scale": 1.0}
    )
    u = up(path, run="switch-realtime")
    mesh = u.mesh()
    start = run_started(u)
    # 17 s into the run: the column is in force since 15 s.
    sleep_until(start + 17.0)
    joiner = robots(
        "--connect", mesh["join_endpoints"][0], "--run", mesh["run"], "--id", "40", "--group", "c"
    )
    line, joiner_err = await_join(joiner, "robot 40 to join")
    assert "as robot 40, group c" in line, line
    rc, summary, err = u.finish(timeout=180)
    assert joiner.wait(20) == 0, joiner_err
    assert rc in (0, 1), err
    assert summary is not None
    switched = [e for e in summary["events"] if e["event"] == "formation_switched"]
    assert [(e["group"], e["tick"]) for e in switched] == [
        (g, k) for k in (300, 600) for g in ("a", "b", "c", "leaders")
    ]
    join = summary["joins"]["40"]
    assert 300 < join["tick"] < 600
    base = load_scenario(path)
    assert isinstance(base, Scenario)
    _switched_at_300(summary["recording"], base, join["tick"])
    # The join was planned into the column: group c's robots on its leader's line.
    rec = read_recording(summary["recording"], topics={"/membership", "/formation"})
    joined = decode_members(base, rec.messages["/membership"][0]["members"])
    c = joined.group_of(3)
    assert 40 in c.members and c.shape == "column"
    assert {round(joined.slots[m][1], 9) for m in c.members} == {round(joined.slots[3][1], 9)}
    # Every switch re-formed before the next one (or the end), live and replayed alike.
    for sw in summary["switches"]:
        assert sw["reformed"], json.dumps(summary["switches"])
    assert [m["tick"] for m in rec.messages["/formation"]] == [300] * 4 + [600] * 4
    report = analyze_file(summary["recording"]).report()
    assert _figures(report["switches"]) == _figures(summary["switches"])
    assert report["convergence_time"] == summary["convergence_time"]


@pytest.mark.parametrize("law", ["kanayama", "lpsi"])
def test_every_formation_law_switches_in_lockstep_as_in_sim(
    up: Any, tmp_path: Path, law: str
) -> None:
    # 4 s, switching into the column at 2 s: as test_laws.py, because l-psi chatters on this
    # team (its saturated turn rate alternates +-2 rad/s), so the rounding differences of
    # its scalar fast path grow past 1e-9 after about 4.5 s, with or without a switch.
    shipped = load_scenario(CONFIGS / SHIPPED)
    assert isinstance(shipped, Scenario)
    first = [
        {"t": 2.0, "group": sw.group, "formation": dict(sw.formation)}
        for sw in shipped.schedule
        if sw.tick == 300
    ]
    short = scenario_file(
        tmp_path,
        SHIPPED,
        "short",
        time={"duration": 4.0},
        clock={"mode": "lockstep"},
        schedule=first,
    )
    path = tmp_path / f"{law}.yaml"
    path.write_text(with_options(load_scenario(short), law=law).text)
    rc, summary, err = up(path, run=f"switch-{law}").finish(timeout=300)
    assert rc in (0, 1), err
    assert summary is not None
    spec = load_scenario(path)
    assert spec.law == law
    run = law_of(spec).simulate(spec)
    times, poses, _, _ = pose_history(a := analyze_file(summary["recording"]))
    order = [spec.index(r) for r in robot_ids(a)]
    assert times.size == spec.steps + 1
    assert np.abs(poses - run.poses[:, :, order]).max() < 1e-9
    assert _figures(summary["switches"]) == _figures(run.summary()["switches"])
    assert [sw["tick"] for sw in summary["switches"]] == [40] * 4
    # The switch mattered: without it the poses are the same up to tick 40, not after.
    assert isinstance(spec, Scenario)
    unswitched = law_of(spec).simulate(dataclasses.replace(spec, schedule=()))
    assert np.array_equal(unswitched.poses[:41], run.poses[:41])
    assert np.abs(unswitched.poses[41:] - run.poses[41:]).max() > 0.01
