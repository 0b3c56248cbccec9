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

from tests.integration.conftest import run_started, scenario_file, sleep_until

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
    sleep_until(run_started(u) + 3.0)  # 60 ticks of the run, and a few 1 s flushes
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


def test_a_lockstep_recording_holds_the_ticks_sim_has(up: Any, tmp_path: Path) -> None:
    """Issue 24: a recording held 602 ticks where ``sim`` of the same file had 601. A run
    samples t = 0 .. duration at dt: duration / dt + 1 ticks; the lockstep plant published
    the poses of one tick more (and the robots answered them), all recorded."""
    path = scenario_file(
        tmp_path, FIG8, "ticks", time={"duration": 1.0}, clock={"mode": "lockstep"}
    )
    sim = cli("sim", str(path), "--json")
    assert sim.returncode in (0, 1), sim.stderr
    ticks = json.loads(sim.stdout)["ticks"]
    assert ticks == round(1.0 / 0.05) + 1
    rc, summary, err = up(path).finish()
    assert rc in (0, 1), err
    assert summary is not None and summary["ticks"] == ticks
    topics, _ = _messages(Path(summary["recording"]))
    for family in ("pose", "cmd", "e_f"):
        for topic in (t for t in topics if t.startswith("/robot_") and t.endswith(f"/{family}")):
            recorded = sorted(m["tick"] for m in topics[topic])
            assert recorded == list(range(ticks)), (topic, recorded[-3:])


def test_a_lockstep_run_is_recorded_on_its_simulated_time(up: Any, tmp_path: Path) -> None:
    """Issue 24: a lockstep recording was stamped with the wall clock, so Foxglove played a
    30 s run in 4.8 s. Its log times are now the run's: tick k at origin + k * dt, the
    payloads' timestamps the same; analyze still gives the live (and the sim's) figures,
    and a layout for the run names its robots."""
    from gcf_mesh.recording.logclock import log_clock_of

    duration, dt = 10.0, 0.05
    path = scenario_file(
        tmp_path, FIG8, "simtime", time={"duration": duration}, clock={"mode": "lockstep"}
    )
    began = time.time()
    rc, summary, err = up(path).finish()
    elapsed = time.time() - began
    assert rc == 0, err
    assert summary is not None and summary["ticks"] == round(duration / dt) + 1
    mcap = Path(summary["recording"])
    with open(mcap, "rb") as f:
        reader = make_reader(f)
        meta = dict(next(m for m in reader.iter_metadata() if m.name == "gcf_mesh").metadata)
        got = [(c.topic, m.log_time, json.loads(m.data)) for _, c, m in reader.iter_messages()]
    clock = log_clock_of(meta)
    assert meta["clock"] == "lockstep" and clock.kind == "simulated"
    assert clock.origin_ns is not None and clock.origin_ns % 10**9 == 0
    ticked = [(log, msg) for topic, log, msg in got if topic.startswith("/robot_")]
    assert len(ticked) > 5 * summary["ticks"]
    for log, msg in ticked:
        # A state from before the start (tick -1) at the start.
        assert log == clock.origin_ns + round(max(msg["tick"], 0) * dt * 1e9), msg
        assert msg["timestamp"] == {"sec": log // 10**9, "nsec": log % 10**9}
    # The run's duration, whatever the wall clock did (on a loaded machine, longer).
    span = max(log for log, _ in ticked) - min(log for log, _ in ticked)
    assert span == round(duration * 1e9), f"span {span / 1e9} s, the run took {elapsed:.1f} s"
    assert all(log >= clock.origin_ns for _, log, _ in got)
    report = json.loads(cli("analyze", str(mcap), "--json").stdout)
    assert report["matches_live"] is True
    assert report["convergence_time"] == summary["convergence_time"]
    sim = json.loads(cli("sim", str(path), "--json").stdout)
    assert round(report["convergence_time"], 6) == sim["convergence_time"]
    layout = cli("layout", str(mcap.with_suffix("")), "-o", str(tmp_path / "layout.json"))
    assert layout.returncode == 0, layout.stderr
    series = json.loads((tmp_path / "layout.json").read_text())["configById"]["Plot!e_f"]
    assert [p["value"] for p in series["paths"]] == [f"/robot_{i}/e_f.e_f" for i in (1, 2, 3, 4)]
