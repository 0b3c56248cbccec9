"""Recordings written before the schemas were refreshed are still read: ``tests/data``."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

from gcf_mesh.analysis.analyze import analyze_file
from gcf_mesh.recording.reader import read_recording

V0 = Path(__file__).resolve().parents[1] / "data" / "recording_v0.mcap"  # commit 2232b4b


def test_analyze_reads_a_recording_of_the_old_format() -> None:
    report = analyze_file(V0).report()
    assert report["torn"] is False
    assert report["scenario"] == "fig08-triangle-column"
    assert report["metadata"]["git_revision"].startswith("2232b4b")
    assert report["ticks"] == 20
    assert report["matches_live"] is True
    assert set(report["robots"]) == {"1", "2", "3", "4"}
    assert report["links"]["robot/1->robot/2"]["dropped"] == 2
    counts = report["message_counts"]
    assert counts["/robot_3/state"] == counts["/tf"] == counts["/robot_4/e_f"] == 20
    assert counts["/scene"] == 10 and counts["/rosout"] == 2 and counts["/events"] == 2


def test_the_cli_analyzes_a_recording_of_the_old_format() -> None:
    proc = subprocess.run(
        [sys.executable, "-m", "gcf_mesh", "analyze", str(V0), "--json"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout)["ticks"] == 20


def test_old_messages_read_as_they_were_written() -> None:
    rec = read_recording(V0)
    assert rec.messages["/robot_2/pose"][0]["tick"] == 0
    assert rec.messages["/gcf/summary"][-1]["summary"]["ticks"] == 20
