"""``gcf-mesh sim --record``: a simulation written as ``up`` records a run, on simulated
time, read back with the real ``mcap`` reader; ``analyze`` of it gives the sim's figures;
and a file on the wall clock (every file before the change) analyses to the same figures."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest
from mcap.reader import make_reader
from mcap.writer import Writer

import gcf_mesh.api as gm
from gcf_mesh.recording.logclock import log_clock_of
from gcf_mesh.recording.schemas import SCHEMAS, schema_bytes
from tests.cli_in_process import gcf_mesh

CONFIGS = Path(__file__).resolve().parents[2] / "configs"
FIG8 = CONFIGS / "fig08_triangle_column.yaml"
SWITCHES = CONFIGS / "switch_wedge_column.yaml"
NS = 1_000_000_000


def _read(path: Path) -> tuple[dict[str, str], list[tuple[str, str, int, int, Any]]]:
    """The ``gcf_mesh`` metadata, and every message as (topic, schema, log time, publish
    time, decoded JSON), through the indexed reader."""
    with open(path, "rb") as f:
        reader = make_reader(f)
        meta = dict(next(m for m in reader.iter_metadata() if m.name == "gcf_mesh").metadata)
        msgs = []
        for schema, channel, m in reader.iter_messages(log_time_order=False):
            assert schema is not None and schema.encoding == "jsonschema"
            assert schema.data == schema_bytes(schema.name)  # the recorder's own schemas
            assert channel.message_encoding == "json"
            msgs.append((channel.topic, schema.name, m.log_time, m.publish_time,
                         json.loads(m.data)))  # fmt: skip
    return meta, msgs


def _stamps(msg: dict[str, Any]) -> list[tuple[int, int]]:
    """The message's ``timestamp``, or those of its transforms or scene entities."""
    items = msg.get("transforms") or msg.get("entities") or [msg]
    return [(i["timestamp"]["sec"], i["timestamp"]["nsec"]) for i in items]


def test_sim_record_writes_the_run_on_simulated_time_and_analyze_gives_its_figures(
    tmp_path: Path,
) -> None:
    out = tmp_path / "sim.mcap"
    sim = gcf_mesh("sim", str(FIG8), "--record", str(out), "--json")
    assert sim.returncode == 0, sim.stderr
    simmed = json.loads(sim.stdout)
    assert simmed["recording"] == str(out)
    meta, msgs = _read(out)
    clock = log_clock_of(meta)
    assert clock.kind == "simulated" and meta["run"] == "sim" and meta["law"] == "gcf"
    assert clock.origin_ns is not None and clock.origin_ns % NS == 0  # a whole second
    spec = gm.load_scenario(FIG8)
    topics = {topic: schema for topic, schema, *_ in msgs}
    for rid in spec.ids:
        assert topics[f"/robot_{rid}/pose"] == "gcf_mesh.Pose2D"
        assert topics[f"/robot_{rid}/cmd"] == "gcf_mesh.VelocityCommand"
    followers = [i for i in spec.ids if i != spec.path_leader]
    assert sorted(t for t in topics if t.endswith("/e_f")) == [f"/robot_{i}/e_f" for i in followers]
    assert {topics[t] for t in ("/tf", "/scene", "/rosout", "/events", "/gcf/summary")} == {
        "foxglove.FrameTransforms", "foxglove.SceneUpdate", "foxglove.Log", "gcf_mesh.Event",
        "gcf_mesh.Summary",
    }  # fmt: skip
    assert set(topics.values()) <= set(SCHEMAS)
    # Tick k at origin + k * dt: Foxglove plays the 30 s run in 30 s.
    poses = [(log, msg) for topic, _, log, _, msg in msgs if topic == "/robot_1/pose"]
    assert len(poses) == simmed["ticks"] == 601
    assert all(log == clock.origin_ns + round(msg["tick"] * spec.dt * NS) for log, msg in poses)
    logs = [log for _, _, log, _, _ in msgs]
    assert (max(logs) - min(logs)) / NS == spec.duration
    for _, _, log, publish, msg in msgs:  # the payload's timestamp and publish time: the same
        assert publish == log
        assert _stamps(msg) and set(_stamps(msg)) == {(log // NS, log % NS)}
    # analyze recomputes the simulator's convergence time, robot by robot.
    analyze = gcf_mesh("analyze", str(out), "--json")
    assert analyze.returncode == 0, analyze.stderr
    rep = json.loads(analyze.stdout)
    assert rep["convergence_time"] is not None
    assert round(rep["convergence_time"], 6) == simmed["convergence_time"]
    assert rep["matches_live"] is True and rep["ticks"] == simmed["ticks"]
    for rid, row in simmed["robots"].items():
        assert rep["robots"][rid]["convergence_time"] == row["convergence_time"], rid


def test_sim_record_refuses_a_folder_before_running(tmp_path: Path) -> None:
    done = gcf_mesh("sim", str(FIG8), "--record", str(tmp_path))
    assert done.returncode == 2 and done.stdout == ""  # refused before the run
    assert done.stderr == (
        f"gcf-mesh: error: --record: {tmp_path}: is a directory (expected the recording's path)\n"
    )


def test_a_simulation_with_formation_switches_records_them_for_analyze(tmp_path: Path) -> None:
    run = gm.simulate(SWITCHES)
    path = run.record(tmp_path / "switches.mcap")
    rep = gm.report(path).as_dict()
    assert rep["switches"] == run.summary["switches"] and len(rep["switches"]) == 8
    assert round(rep["convergence_time"], 6) == run.convergence_time
    view = gm.read_recording(path)
    assert view.log_clock.kind == "simulated"
    assert view.log_clock.origin_ns is not None
    switches = view.table("formation")  # each logged at its own tick, not at the start
    origin = view.log_clock.origin_ns / NS
    assert list(switches["log_time"] - origin) == [15.0] * 4 + [30.0] * 4
    poses = view.table("pose")
    assert abs(poses["log_time"] - origin - poses["tick"] * run.spec.dt).max() < 1e-6


@pytest.mark.parametrize(
    ("config", "law"),
    [("fig13_spiral_pfc.yaml", None), ("fig09_triangle.yaml", "lpsi"),
     ("fig09_triangle.yaml", "kanayama")],
)  # fmt: skip
def test_every_law_s_simulation_records_what_analyze_measures_as_it(
    tmp_path: Path, config: str, law: str | None
) -> None:
    run = gm.simulate(CONFIGS / config, law=law)
    rep = gm.report(run.record(tmp_path / "run.mcap"))
    assert rep.convergence_time is not None and rep.matches_live is True
    assert round(rep.convergence_time, 6) == run.convergence_time
    assert rep.metadata["law"] == run.spec.law and rep.metadata["log_time"] == "simulated"


def _as_old_file(src: Path, dst: Path) -> None:
    """``src`` as a lockstep recording was before the change: its messages logged at a
    wall clock racing ahead of the run (six times as fast), no ``log_time`` entries."""
    with open(src, "rb") as f, open(dst, "wb") as out:
        reader = make_reader(f)
        writer = Writer(out)
        writer.start(profile="", library="gcf-mesh/old")
        schemas: dict[int, int] = {}
        channels: dict[int, int] = {}
        origin = None
        for schema, channel, m in reader.iter_messages(log_time_order=False):
            assert schema is not None
            if schema.id not in schemas:
                schemas[schema.id] = writer.register_schema(
                    schema.name, schema.encoding, schema.data
                )
            if channel.id not in channels:
                channels[channel.id] = writer.register_channel(
                    channel.topic, channel.message_encoding, schemas[schema.id]
                )
            origin = m.log_time if origin is None else origin
            wall = 1_700_000_000 * NS + (m.log_time - origin) // 6
            msg = json.loads(m.data)
            msg["timestamp"] = {"sec": wall // NS, "nsec": wall % NS}
            writer.add_message(channels[channel.id], wall, json.dumps(msg).encode(), wall)
        for a in reader.iter_attachments():
            writer.add_attachment(a.create_time, a.log_time, a.name, a.media_type, a.data)
        for md in reader.iter_metadata():
            old = {k: v for k, v in md.metadata.items() if not k.startswith("log_time")}
            writer.add_metadata(md.name, old | {"clock": "lockstep"})
        writer.finish()  # type: ignore[no-untyped-call]


def test_an_old_wall_clock_recording_analyses_to_the_same_figures(tmp_path: Path) -> None:
    new = gm.simulate(FIG8).record(tmp_path / "new.mcap")
    old = tmp_path / "old.mcap"
    _as_old_file(new, old)
    assert gm.read_recording(old).log_clock.kind == "wall"  # no entry: the wall clock
    a, b = gm.report(new).as_dict(), gm.report(old).as_dict()
    for key in ("file", "metadata"):
        a.pop(key), b.pop(key)
    assert a == b and a["convergence_time"] is not None
