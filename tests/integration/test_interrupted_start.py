"""Ctrl-C while ``gcf-mesh up`` is still starting (issue 27, item 4): the run is not lost.

A terminal's Ctrl-C is SIGINT to the whole foreground process group, the launcher and every
child it has spawned so far, some still importing Python. Whenever it comes, ``up`` exits
130 with a summary saying the run was interrupted (on stdout with ``--json``, and in
``summary.json``), a finished MCAP recording, no child dead of a Python fatal error, and no
process left (the ``up`` fixture checks the group is empty)."""

from __future__ import annotations

import json
import os
import signal
import time
from pathlib import Path
from typing import Any

import pytest

from gcf_mesh.recording.reader import read_recording
from tests.integration.conftest import run_started, scenario_file, wait_for

pytestmark = pytest.mark.integration

FIG8 = "fig08_triangle_column.yaml"


@pytest.mark.parametrize(
    "moment",
    [
        "logs/router.log",  # the router spawned, importing (the supervisor not yet spawned)
        "logs/supervisor.log",  # the supervisor spawned, importing
        "mesh.json",  # every process spawned, most still importing
    ],
)
def test_ctrl_c_during_start_up_leaves_a_summary_and_a_recording(
    up: Any, tmp_path: Path, moment: str
) -> None:
    path = scenario_file(tmp_path, FIG8, "early", time={"duration": 600.0})
    u = up(path)
    wait_for(lambda: (u.run_dir / moment).exists(), 60.0, moment)
    os.killpg(u.proc.pid, signal.SIGINT)  # as a terminal's Ctrl-C: the whole group
    rc, summary, err = u.finish(timeout=60.0)
    assert rc == 130, err
    assert "without a summary" not in err, err
    assert summary is not None and summary["stopped_by"] == "interrupt", err
    assert summary["start_wall"] is None  # interrupted before the run started
    written = json.loads((u.run_dir / "summary.json").read_text())
    assert written["stopped_by"] == "interrupt"
    recording = read_recording(u.runs_dir / f"{u.run}.mcap")
    assert not recording.torn
    assert recording.messages["/gcf/summary"][-1]["summary"]["stopped_by"] == "interrupt"
    for log in sorted((u.run_dir / "logs").glob("*.log")):
        text = log.read_text(errors="replace")
        assert "Fatal Python error" not in text, f"{log.name}:\n{text}"
        assert "KeyboardInterrupt" not in text, f"{log.name}:\n{text}"
    mesh = json.loads((u.run_dir / "mesh.json").read_text())
    deadline = time.time() + 5.0
    while time.time() < deadline and any(_alive(p) for p in mesh["pids"].values()):
        time.sleep(0.05)
    assert not [name for name, p in mesh["pids"].items() if _alive(p)]


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    return True


def test_ctrl_c_to_the_group_once_started_stops_the_run_in_order(up: Any, tmp_path: Path) -> None:
    """The children ignore the terminal's SIGINT: the launcher stops them in order, the
    supervisor first, so the summary still reports every robot of a run that had started."""
    path = scenario_file(tmp_path, FIG8, "started", time={"duration": 600.0})
    u = up(path)
    run_started(u)
    os.killpg(u.proc.pid, signal.SIGINT)
    rc, summary, err = u.finish(timeout=60.0)
    assert rc == 130, err
    assert summary is not None and summary["stopped_by"] == "interrupt", err
    assert summary["start_wall"] is not None and summary["lost"] == []
    assert not read_recording(u.runs_dir / f"{u.run}.mcap").torn
