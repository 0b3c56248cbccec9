"""Overload is said, not hidden: a realtime mesh in which one robot stops being scheduled
for a while (SIGSTOP, as a starved machine would do to it) reports that it was not real
time, in its summary, its recording, its events and in ``analyze``'s words."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest

from gcf_mesh.analysis.analyze import analyze_file
from gcf_mesh.launch import ROBOT_NICE
from gcf_mesh.recording.reader import read_recording
from tests.integration.conftest import run_started, scenario_file, sleep_until

pytestmark = pytest.mark.integration

FIG8 = "fig08_triangle_column.yaml"


def test_a_starved_robot_makes_the_run_say_it_was_not_real_time(up: Any, tmp_path: Path) -> None:
    path = scenario_file(
        tmp_path, FIG8, "starved", time={"duration": 10.0}, clock={"mode": "realtime"}
    )
    u = up(path, run="starved")
    pids = u.mesh()["pids"]
    pid = pids["robot-3"]
    started = run_started(u)  # every robot is live: each lowered its priority first
    # The world and the instrument come first: robots run at a lower CPU priority.
    assert os.getpriority(os.PRIO_PROCESS, pid) == ROBOT_NICE
    assert os.getpriority(os.PRIO_PROCESS, pids["plant"]) == 0
    assert os.getpriority(os.PRIO_PROCESS, pids["supervisor"]) == 0
    sleep_until(started + 3.0)
    os.kill(pid, signal.SIGSTOP)
    try:
        time.sleep(1.5)  # 30 control ticks of one robot: 6 % of the run's deadlines
    finally:
        os.kill(pid, signal.SIGCONT)
    rc, summary, err = u.finish()
    assert summary is not None, err
    assert rc in (0, 1), err  # the run ends as any run does: converged or not
    assert summary["start_wall"] == pytest.approx(started, abs=1e-6)  # time zero, kept
    assert summary["overloaded"] is True
    assert summary["deadlines_met"] < 0.99
    assert any("control deadlines" in r for r in summary["overload_reasons"])
    # The plant kept its clock: the factor is about one, and never above it.
    assert 0.9 < summary["realtime_factor"] <= 1.02
    assert isinstance(summary["lag_p99_ticks"], int) and summary["lag_p99_ticks"] >= 0
    assert summary["recorder"]["dropped"] == 0 and summary["recorder"]["error"] is None
    # Said when it happened (once), and recorded.
    said = [e for e in summary["events"] if e["event"] == "overloaded"]
    assert len(said) == 1, [e["event"] for e in summary["events"]]
    rec = read_recording(summary["recording"])
    assert "overloaded" in [m["event"] for m in rec.messages["/events"]]
    recorded = rec.messages["/gcf/summary"][-1]["summary"]
    assert recorded["overloaded"] is True
    # analyze says the same, from the file, in numbers and in words.
    report = analyze_file(summary["recording"]).report()
    assert report["overloaded"] is True
    assert report["deadlines_met"] == pytest.approx(summary["deadlines_met"])
    words = subprocess.run(
        [sys.executable, "-m", "gcf_mesh", "analyze", summary["recording"]],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert words.stdout.strip().splitlines()[-1].startswith("NOT real time: robots met")
