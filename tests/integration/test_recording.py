"""Recording real ``gcf-mesh up`` runs, and reading them back with the real MCAP readers."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import jsonschema
import pytest
from mcap.reader import make_reader

from tests.integration.conftest import scenario_file

pytestmark = pytest.mark.integration

FIG8 = "fig08_triangle_column.yaml"


def cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "gcf_mesh", *args], capture_output=True, text=True, timeout=120
    )


def _messages(path: Path) -> tuple[dict[str, list[dict[str, Any]]], dict[str, dict[str, Any]]]:
    """Every message by topic, and every channel's JSON schema, via the indexed reader."""
    by_topic: dict[str, list[dict[str, Any]]] = {}
    schemas: dict[str, dict[str, Any]] = {}
    with open(path, "rb") as f:
        for schema, channel, message in make_reader(f).iter_messages():
            assert schema is not None and schema.encoding == "jsonschema"
            assert channel.message_encoding == "json"
            schemas.setdefault(channel.topic, json.loads(schema.data))
            by_topic.setdefault(channel.topic, []).append(json.loads(message.data))
    return by_topic, schemas


def test_recorded_run_matches_what_was_published(up: Any, tmp_path: Path) -> None:
    path = scenario_file(
        tmp_path,
        FIG8,
        "rec",
        convergence={"hold": 2.0},
        clock={"mode": "realtime", "time_scale": 2.0},
    )
    u = up(path)
    rc, summary, err = u.finish()
    assert rc == 0, err
    assert summary is not None
    mcap = Path(summary["recording"])
    assert mcap == u.runs_dir / f"{u.run}.mcap"
    msgs, schemas = _messages(mcap)
    nodes = {m["node"]: m for m in msgs["/nodes"]}  # the last report of each node
    for name, counts in summary["nodes"].items():  # the same reports, every counter
        assert {k: nodes[name][k] for k in counts} == counts, name
    for rid in range(1, 6):
        poses = [m["tick"] for m in msgs[f"/robot_{rid}/pose"]]
        cmds = [m["tick"] for m in msgs[f"/robot_{rid}/cmd"]]
        states = [m["tick"] for m in msgs[f"/robot_{rid}/state"] if m["tick"] >= 0]
        # Nothing lost on the way to the recorder: every message published, in order, once.
        # (A plant a whole tick late, or a robot that woke a tick late, skips it, counted.)
        assert poses == sorted(set(poses)) and poses[0] == 0
        assert len(poses) + nodes["plant"]["skipped"] == nodes["plant"]["ticks"]
        assert cmds == sorted(set(cmds)) and cmds == states
        assert len(cmds) == nodes[f"robot-{rid}"]["ticks"]
        assert len(cmds) + nodes[f"robot-{rid}"]["skipped"] >= cmds[-1] + 1
        assert len(poses) >= summary["ticks"]
    for rid in range(1, 5):
        assert len(msgs[f"/robot_{rid}/e_f"]) == summary["ticks"]
    assert len(msgs["/tf"]) == summary["ticks"]
    assert {"started", "converged", "alive"} <= {m["event"] for m in msgs["/events"]}
    assert msgs["/gcf/summary"][-1]["summary"]["convergence_time"] == summary["convergence_time"]
    # Every message is valid against the schema its channel declares.
    for topic, items in msgs.items():
        validator = jsonschema.validators.validator_for(schemas[topic])(schemas[topic])
        for item in items:
            validator.validate(item)
    # Foxglove's well-known schemas are where Foxglove looks for them.
    with open(mcap, "rb") as f:
        summary_section = make_reader(f).get_summary()
    assert summary_section is not None
    names = {
        c.topic: summary_section.schemas[c.schema_id].name
        for c in summary_section.channels.values()
    }
    assert names["/tf"] == "foxglove.FrameTransforms"
    assert names["/scene"] == "foxglove.SceneUpdate"
    assert names["/rosout"] == "foxglove.Log"

    # analyze recomputes the live convergence time from the recorded poses.
    proc = cli("analyze", str(mcap), "--json")
    assert proc.returncode == 0, proc.stderr
    report = json.loads(proc.stdout)
    assert report["convergence_time"] == summary["convergence_time"]
    assert report["matches_live"] is True and report["torn"] is False
    assert report["message_counts"]["/robot_1/pose"] == len(msgs["/robot_1/pose"])
    plots = tmp_path / "plots"
    assert cli("analyze", str(mcap), "--plot", str(plots)).returncode == 0
    assert {p.name for p in plots.iterdir()} == {"trajectories.png", "e_f.png", "lyapunov.png"}


def test_sigkilled_supervisor_leaves_a_readable_file(up: Any, tmp_path: Path) -> None:
    path = scenario_file(tmp_path, FIG8, "torn", time={"duration": 600.0})
    u = up(path)
    mesh = u.mesh()
    time.sleep(6.0)  # the run starts, and a few 1 s flushes happen
    os.kill(int(mesh["pids"]["supervisor"]), signal.SIGKILL)
    rc, summary, _ = u.finish(timeout=20.0)
    assert rc == 3 and summary is None  # no summary: the supervisor died
    mcap = u.runs_dir / f"{u.run}.mcap"
    with open(mcap, "rb") as f, pytest.raises(Exception):  # noqa: B017
        make_reader(f).get_summary()
    proc = cli("analyze", str(mcap), "--json")
    assert proc.returncode == 0, proc.stderr
    report = json.loads(proc.stdout)
    assert report["torn"] is True and report["ticks"] > 20
    assert report["live_convergence_time"] is None
    fixed = tmp_path / "fixed.mcap"
    proc = cli("recover", str(mcap), str(fixed))
    assert proc.returncode == 0, proc.stderr
    with open(fixed, "rb") as f:
        reader = make_reader(f)
        assert reader.get_summary() is not None
        count = sum(1 for _ in reader.iter_messages())
    assert count == sum(report["message_counts"].values())
    again = json.loads(cli("analyze", str(fixed), "--json").stdout)
    assert again["torn"] is False and again["ticks"] == report["ticks"]
