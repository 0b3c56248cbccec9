"""The notebook API (``gcf_mesh.api``) on real files: the project's recorder writes them in
``tmp_path``, its reader reads them back; the CLI runs in this process."""

from __future__ import annotations

import csv
import dataclasses
import json
import math
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from mcap.writer import Writer

import gcf_mesh.api as gm
from gcf_mesh.analysis.tables import csv_cell
from gcf_mesh.cli import app
from gcf_mesh.errors import RecordingError, ScenarioError
from gcf_mesh.laws import load_scenario, parse_formation
from gcf_mesh.laws.gcf.simulate import simulate as gcf_simulate
from gcf_mesh.membership import encode_members
from gcf_mesh.recording.recorder import Recorder
from tests.unit.test_recording import FIG8, record_sim

V0 = Path(__file__).resolve().parents[1] / "data" / "recording_v0.mcap"
TICKS = 60


def cli(capsys: pytest.CaptureFixture[str], *args: str) -> tuple[int, str, str]:
    """``gcf-mesh ARGS`` in this process."""
    with pytest.raises(SystemExit) as info:
        app(list(args), prog_name="gcf-mesh")
    out = capsys.readouterr()
    code = info.value.code
    return (code if isinstance(code, int) else 1), out.out, out.err


@pytest.fixture(scope="module")
def run_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A finished recording of the simulator's first ticks, with a join, a membership
    change and two events (sparse columns)."""
    path = tmp_path_factory.mktemp("api") / "run.mcap"
    rec, _ = record_sim(path, TICKS, close=False)
    rec.event("started", 1000.0, t=0.0, detail={"robots": 5, "start_wall": 1000.0})
    rec.event("robot_lost", 1001.0, t=1.0, robot_id=3)
    members = encode_members(parse_formation(FIG8.read_text()))  # the same members
    rec.membership("join", 4, 12, 1, members, 1000.6, group="a", slot=(0.0, 1.0))
    rec.summary({"ticks": TICKS, "last_tick": TICKS - 1, "convergence_time": None}, 2000.0)
    rec.close()
    return path


# --- load_scenario, simulate ---------------------------------------------------------------


def test_load_scenario_validates_and_names_file_and_field(tmp_path: Path) -> None:
    spec = gm.load_scenario(FIG8)
    want = load_scenario(FIG8)
    assert (spec.name, spec.source, spec.text, spec.ids) == (
        want.name,
        want.source,
        want.text,
        want.ids,
    )
    bad = tmp_path / "bad.yaml"
    bad.write_text(FIG8.read_text().replace("tolerance: 0.1 ", "tolerance: -1  "))
    with pytest.raises(ScenarioError) as info:
        gm.load_scenario(bad)
    assert info.value.field == "convergence.tolerance" and str(bad) in str(info.value)
    with pytest.raises(ScenarioError, match="file not found"):
        gm.load_scenario(tmp_path / "missing.yaml")


def test_load_scenario_takes_a_mapping_as_a_notebook_builds_it() -> None:
    """Issue 24: ``gm.load_scenario({...})`` raised a bare TypeError; a mapping is the
    scenario a notebook builds, validated as the file it would be."""
    import yaml

    data = yaml.safe_load(FIG8.read_text())
    spec = gm.load_scenario(data)
    want = load_scenario(FIG8)
    assert (spec.name, spec.ids, spec.tolerance, spec.source) == (
        want.name,
        want.ids,
        want.tolerance,
        "<mapping>",
    )
    assert yaml.safe_load(spec.text) == data  # what `up` would run is the mapping
    # numpy's numbers, as a notebook computes them; tuples as lists.
    data["convergence"]["tolerance"] = np.float64(0.2)
    data["robots"][0]["pose"] = np.array([1.0, 2.0, 0.0])
    data["robots"][1]["pose"] = (2.0, 4.0, 0.0)
    spec = gm.load_scenario(data)
    assert spec.tolerance == 0.2 and spec.robots[0].pose == (1.0, 2.0, 0.0)
    assert gm.simulate(data).summary["tolerance"] == 0.2
    # Errors name the field, as a file's do.
    data["convergence"] = {"tolrance": 0.1}
    typo = "<mapping>: convergence.tolrance: unknown key (did you mean 'tolerance'?)"
    with pytest.raises(ScenarioError, match=f"^{re.escape(typo)}$"):
        gm.load_scenario(data)
    data["convergence"] = {"tolerance": object()}
    odd = "<mapping>: convergence.tolerance: expected a mapping, a list, a number, a string, "
    with pytest.raises(ScenarioError, match=f"^{re.escape(odd)}.* got object$"):
        gm.load_scenario(data)
    with pytest.raises(ScenarioError, match="path or a mapping, got int"):
        gm.load_scenario(42)  # type: ignore[arg-type]


def test_simulate_reports_what_sim_json_prints(capsys: pytest.CaptureFixture[str]) -> None:
    r = gm.simulate(FIG8)
    code, out, _ = cli(capsys, "sim", str(FIG8), "--json")
    assert code == 0
    assert json.loads(json.dumps(r.summary)) == json.loads(out)
    assert r.convergence_time == json.loads(out)["convergence_time"] and r.converged
    # The arrays: (T, N, 3) poses in robot order, the simulator's own values.
    raw = gcf_simulate(load_scenario(FIG8))
    T, N = len(raw.times), len(r.robot_ids)
    assert r.poses.shape == (T, N, 3) and r.inputs.shape == (T, N, 2)
    assert list(r.robot_ids) == list(r.spec.ids)
    assert np.array_equal(r.poses[:, 2, :], raw.poses[:, :, 2])  # robot index 2's pose
    assert np.array_equal(r.times, raw.times) and np.array_equal(r.error, raw.error)
    assert r.error.shape == (T, len(r.measured)) and list(r.measured) == list(raw.measured)


def test_simulate_takes_sims_options(capsys: pytest.CaptureFixture[str]) -> None:
    r = gm.simulate(gm.load_scenario(FIG8), law="kanayama")
    code, out, _ = cli(capsys, "sim", str(FIG8), "--json", "--law", "kanayama")
    assert code == int(not r.converged)
    assert r.summary["law"] == "kanayama" and r.spec.law == "kanayama"
    assert json.loads(json.dumps(r.summary)) == json.loads(out)
    with pytest.raises(ScenarioError) as info:
        gm.simulate(FIG8, law="nope")
    assert info.value.field == "controller.law"


# --- read_recording: tables and arrays -----------------------------------------------------


def test_pose_table_is_the_recorded_poses(run_file: Path) -> None:
    s = load_scenario(FIG8)
    sim = gcf_simulate(s)
    view = gm.read_recording(run_file)
    assert not view.torn and view.metadata["gcf_mesh"]["scenario"] == s.name
    poses = view.table("pose")
    assert list(poses)[:4] == ["log_time", "t", "tick", "robot_id"]
    assert {"x", "y", "theta", "timestamp"} <= set(poses)
    n = len(s.ids)
    assert all(len(col) == TICKS * n for col in poses.values())
    # Robot by robot in id order, each in tick order.
    assert list(poses["robot_id"]) == [i for i in sorted(s.ids) for _ in range(TICKS)]
    for rid in s.ids:
        mine = poses["robot_id"] == rid
        assert list(poses["tick"][mine]) == list(range(TICKS))
        assert np.array_equal(poses["x"][mine], sim.poses[:TICKS, 0, s.index(rid)])
        assert np.array_equal(poses["theta"][mine], sim.poses[:TICKS, 2, s.index(rid)])
        assert np.allclose(poses["log_time"][mine], 1000.0 + np.arange(TICKS) * s.dt)
    assert poses["x"].dtype == np.float64 and poses["tick"].dtype == np.int64
    # One topic of the family is the family's rows of that robot.
    one = view.table("/robot_3/pose")
    assert np.array_equal(one["x"], poses["x"][poses["robot_id"] == 3])


def test_arrays_are_ticks_by_robots_by_fields(run_file: Path) -> None:
    s = load_scenario(FIG8)
    sim = gcf_simulate(s)
    a = gm.read_recording(run_file).arrays()
    assert a.values.shape == (TICKS, len(s.ids), 3) and a.present.all()
    assert a.fields == ("x", "y", "theta") and list(a.ticks) == list(range(TICKS))
    order = [s.index(i) for i in a.robot_ids]
    assert np.array_equal(a.values, sim.poses[:TICKS][:, :, order].transpose(0, 2, 1))
    assert np.array_equal(a.field("y"), sim.poses[:TICKS, 1][:, order])
    assert np.allclose(a.t, np.arange(TICKS) * s.dt)
    cmd = gm.read_recording(run_file).arrays("cmd")
    assert cmd.fields == ("v", "omega")
    assert np.array_equal(cmd.values[:, :, 0], sim.inputs[:TICKS, 0][:, order])
    with pytest.raises(RecordingError, match="robot family"):
        gm.read_recording(run_file).arrays("tf")


def test_tf_is_one_row_per_transform_and_scene_is_not_a_table(run_file: Path) -> None:
    view = gm.read_recording(run_file)
    tf, poses = view.table("tf"), view.table("pose")
    assert len(tf["log_time"]) == view.counts["/tf"] * 5
    assert set(tf["robot_id"]) == {1, 2, 3, 4, 5} and tf["robot_id"].dtype == np.int64
    first = tf["log_time"] == tf["log_time"][0]
    for rid, x in zip(tf["robot_id"][first], tf["translation.x"][first], strict=True):
        assert x == poses["x"][(poses["robot_id"] == rid) & (poses["tick"] == 0)][0]
    assert "scene" not in view.tables and "/scene" in view.topics
    with pytest.raises(RecordingError, match="not a table"):
        view.table("scene")
    assert view.messages("/scene")[0]["entities"]


def test_sparse_fields_are_none_never_nan_and_lists_are_json(run_file: Path) -> None:
    view = gm.read_recording(run_file)
    ev = view.table("events")
    assert list(ev["event"]) == ["started", "robot_lost"]
    assert ev["robot_id"].dtype == object and list(ev["robot_id"]) == [None, 3]
    assert list(ev["detail.robots"]) == [5, None]
    m = view.table("membership")
    assert json.loads(m["members.robots"][0])[0][0] == 1 and m["slot.y"][0] == 1.0
    assert m["members.path_leader"].tolist() == [5] and m["robot_id"].tolist() == [4]
    summary = view.table("gcf_summary")
    assert list(summary["summary.convergence_time"]) == [None]
    for name in view.tables:
        for col in view.table(name).values():
            if col.dtype.kind == "f":
                assert np.all(np.isfinite(col)), name
            elif col.dtype == object:
                assert not any(isinstance(v, float) and math.isnan(v) for v in col), name


def test_tables_are_pandas_ready(run_file: Path) -> None:
    view = gm.read_recording(run_file)
    assert view.tables == (
        "pose",
        "cmd",
        "e_f",
        "tf",
        "events",
        "rosout",
        "membership",
        "gcf_summary",
    )
    for name in view.tables:
        table = view.table(name)
        lengths = {len(c) for c in table.values()}
        assert len(lengths) == 1 and all(c.ndim == 1 for c in table.values()), name
        assert {c.dtype.kind for c in table.values()} <= {"f", "i", "b", "O"}, name
    state = gm.read_recording(V0).table("state")  # record_sim records no state
    assert {"pose.x", "inputs.v", "inputs.omega", "formation.theta"} <= set(state)
    pd = pytest.importorskip("pandas")
    df = pd.DataFrame(view.table("pose"))
    assert len(df) == TICKS * 5


def test_a_torn_file_reads_up_to_the_tear(tmp_path: Path) -> None:
    path = tmp_path / "run.mcap"
    rec, _ = record_sim(path, 100, flush_period=0.0, close=False)
    rec._file.flush()
    torn = tmp_path / "torn.mcap"
    shutil.copy(path, torn)
    with open(torn, "r+b") as f:  # cut the last record in half, as SIGKILL would
        f.truncate(path.stat().st_size - 37)
    rec.close()
    view = gm.read_recording(torn)
    assert view.torn is True and "torn" in repr(view)
    poses = view.table("pose")
    assert len(poses["log_time"]) >= 99 * 5
    a = view.arrays()
    assert a.values.shape[0] >= 99 and not np.isnan(a.values[a.present]).any()
    r = gm.report(torn)
    assert r.torn is True and r.ticks >= 90


def test_the_old_format_reads_into_tables() -> None:
    view = gm.read_recording(V0)
    assert view.tables == (
        "pose",
        "state",
        "cmd",
        "e_f",
        "tf",
        "events",
        "rosout",
        "links",
        "nodes",
        "gcf_summary",
    )
    poses = view.table("pose")
    assert len(poses["x"]) == 100 and poses["x"][0] == -3.0 and poses["robot_id"][0] == 1
    assert len(view.table("e_f")["e_f"]) == 80
    assert view.table("links")["dropped"][0] == 2
    assert view.arrays().values.shape == (20, 5, 3)
    assert gm.report(V0).ticks == 20


# --- report ---------------------------------------------------------------------------------


def test_report_is_what_analyze_json_prints(
    run_file: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    r = gm.report(run_file)
    code, out, _ = cli(capsys, "analyze", str(run_file), "--json")
    assert code == 0
    assert json.loads(json.dumps(r.as_dict())) == json.loads(out)
    assert list(r.as_dict()) == list(json.loads(out))  # and in the same order
    assert r.ticks == TICKS and r.torn is False and r.matches_live is True
    assert set(r.robots) == {"1", "2", "3", "4"} and r.switches is None
    with pytest.raises(dataclasses.FrozenInstanceError):
        r.ticks = 0  # type: ignore[misc]
    r.as_dict()["robots"].clear()  # a copy
    assert r.robots
    with pytest.raises(TypeError):
        gm.Report.from_dict({**r.as_dict(), "new_key": 1})


def test_report_of_the_old_format_is_analyze_json(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = cli(capsys, "analyze", str(V0), "--json")
    assert code == 0 and json.loads(json.dumps(gm.report(V0).as_dict())) == json.loads(out)


# --- CSV ------------------------------------------------------------------------------------


def test_analyze_csv_writes_every_table(
    run_file: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out_dir = tmp_path / "tables" / "run"
    code, out, _ = cli(capsys, "analyze", str(run_file), "--csv", str(out_dir))
    assert code == 0
    view = gm.read_recording(run_file)
    assert sorted(p.stem for p in out_dir.iterdir()) == sorted(view.tables)
    assert f"csv: {out_dir}: pose.csv ({TICKS * 5} rows)" in out
    for name in view.tables:
        table = view.table(name)
        with open(out_dir / f"{name}.csv", newline="") as f:
            header, *rows = list(csv.reader(f))
        assert header == list(table), name
        assert len(rows) == len(table["log_time"]), name
        for j, (col, values) in enumerate(table.items()):
            cells = [row[j] for row in rows]
            if values.dtype.kind == "f":
                assert [float(c) for c in cells] == values.tolist(), (name, col)
            elif values.dtype.kind == "i":
                assert [int(c) for c in cells] == values.tolist(), (name, col)
            else:
                assert cells == [csv_cell(v) for v in values.tolist()], (name, col)
    with open(out_dir / "events.csv", newline="") as f:
        events = list(csv.DictReader(f))
    assert events[0]["robot_id"] == "" and events[1]["robot_id"] == "3"
    # --json: the report only, on stdout; the files are written.
    again = tmp_path / "again"
    code, out, _ = cli(capsys, "analyze", str(run_file), "--csv", str(again), "--json")
    assert code == 0 and json.loads(out)["ticks"] == TICKS and (again / "pose.csv").exists()
    # --compare: one folder per file, as --plot.
    both = tmp_path / "both"
    code, out, _ = cli(capsys, "analyze", str(run_file), str(V0), "--compare", "--csv", str(both))
    assert code == 0 and f"csv: {both / 'recording_v0'}: pose.csv (100 rows)" in out
    assert (both / "run" / "membership.csv").exists() and (
        both / "recording_v0" / "state.csv"
    ).exists()


def test_analyze_csv_into_a_file_is_exit_2(
    run_file: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    target = tmp_path / "file"
    target.write_text("x")
    code, out, err = cli(capsys, "analyze", str(run_file), "--csv", str(target))
    assert code == 2 and out == ""
    assert err == f"gcf-mesh: error: --csv: {target}: not a directory\n"
    with pytest.raises(RecordingError, match="not a directory"):
        gm.write_csv(gm.read_recording(run_file), target)


# --- Where it breaks ------------------------------------------------------------------------


def test_bad_inputs_are_recording_errors(tmp_path: Path, run_file: Path) -> None:
    missing = tmp_path / "missing.mcap"
    text = tmp_path / "notes.txt"
    text.write_text("not a recording\n")
    empty = tmp_path / "empty.mcap"
    empty.write_bytes(b"")
    for call in (gm.read_recording, gm.report):
        with pytest.raises(RecordingError, match=f"^{missing}: file not found$"):
            call(missing)
        with pytest.raises(RecordingError, match="not an MCAP file"):
            call(text)
        with pytest.raises(RecordingError, match="not an MCAP file"):
            call(empty)
        with pytest.raises(RecordingError, match="got a directory"):
            call(tmp_path)
    view = gm.read_recording(run_file)
    with pytest.raises(RecordingError, match="no table 'posse'; tables: pose, cmd, e_f"):
        view.table("posse")
    with pytest.raises(RecordingError, match="no topic /nope"):
        view.messages("/nope")
    assert issubclass(RecordingError, ValueError)


def _raw_mcap(path: Path, messages: list[tuple[str, bytes]], empty: tuple[str, ...] = ()) -> None:
    """An MCAP file of ``messages`` (topic, JSON bytes) and channels ``empty`` with none; no
    attachment: not gcf-mesh's."""
    with open(path, "wb") as f:
        w = Writer(f)
        w.start()
        channels = {topic: w.register_channel(topic, "json", 0) for topic in empty}
        for k, (topic, data) in enumerate(messages):
            if topic not in channels:
                channels[topic] = w.register_channel(topic, "json", 0)
            w.add_message(channels[topic], k, data, k)
        w.finish()  # type: ignore[no-untyped-call]


def test_a_file_of_zero_messages(tmp_path: Path) -> None:
    path = tmp_path / "none.mcap"
    Recorder(path, load_scenario(FIG8), "unit").close()  # attachment and metadata only
    view = gm.read_recording(path)
    assert view.topics == () and view.tables == () and not view.torn
    assert view.scenario_text == FIG8.read_text()
    # A topic of the README's list that has no message: an empty table.
    for name in ("pose", "membership", "tf"):
        assert {k: len(v) for k, v in view.table(name).items()} == {"log_time": 0}
    a = view.arrays()
    assert a.values.shape == (0, 0, 3) and a.ticks.shape == (0,)
    with pytest.raises(RecordingError, match=r"no table 'x'; tables: none \(no messages\)"):
        view.table("x")
    assert gm.write_csv(view, tmp_path / "csv") == [] and (tmp_path / "csv").is_dir()
    assert gm.report(path).ticks == 0
    raw = tmp_path / "raw.mcap"
    _raw_mcap(raw, [], empty=("/robot_1/pose", "/events"))  # channels, no messages
    view = gm.read_recording(raw)
    assert view.topics == ()
    for name in ("pose", "events"):
        assert {k: len(v) for k, v in view.table(name).items()} == {"log_time": 0}
    with pytest.raises(RecordingError, match="no scenario attachment"):
        gm.report(raw)


def test_any_topic_is_a_table_as_written(tmp_path: Path) -> None:
    path = tmp_path / "raw.mcap"
    _raw_mcap(
        path,
        [
            ("/robot_7/pose", b'{"t":0.5,"tick":10,"x":1,"y":2.5,"theta":0.0}'),
            ("/custom/thing", b'{"a":{"b":[1,2]},"c":true}'),
        ],
    )
    view = gm.read_recording(path)
    assert view.tables == ("pose", "custom_thing")
    pose = view.table("pose")
    assert list(pose) == ["log_time", "t", "tick", "robot_id", "x", "y", "theta"]
    assert pose["robot_id"].tolist() == [7] and pose["x"].dtype == np.int64  # as written
    thing = view.table("custom_thing")
    assert thing["a.b"].tolist() == ["[1,2]"] and thing["c"].dtype == bool
    assert view.arrays().values.tolist() == [[[1.0, 2.5, 0.0]]]
    _raw_mcap(
        path,
        [("/robot_1/pose", b'{"tick":0,"x":1,"y":2,"theta":0}'), ("/robot_1/pose", b'{"x":1}')],
    )
    view = gm.read_recording(path)
    assert view.table("pose")["tick"].tolist() == [0, None]
    with pytest.raises(RecordingError, match="pose: column tick, y, theta is not a number"):
        view.arrays()


def test_robots_are_in_id_order_not_text_order(tmp_path: Path) -> None:
    path = tmp_path / "raw.mcap"
    pose = '{{"t":{t},"tick":{k},"robot_id":{i},"x":{i}.0,"y":0.0,"theta":0.0}}'
    _raw_mcap(
        path,
        [
            (f"/robot_{i}/pose", pose.format(t=0.05 * k, k=k, i=i).encode())
            for k in (0, 1)
            for i in (10, 2)
            if (i, k) != (10, 0)  # robot 10 joined at tick 1
        ],
    )
    view = gm.read_recording(path)
    assert view.table("pose")["robot_id"].tolist() == [2, 2, 10]
    a = view.arrays()
    assert a.robot_ids.tolist() == [2, 10] and a.ticks.tolist() == [0, 1]
    assert a.present.tolist() == [[True, False], [True, True]]
    assert math.isnan(a.values[0, 1, 0]) and a.values[1, 1, 0] == 10.0
    assert a.t.tolist() == [0.0, 0.05]


def test_a_non_finite_number_is_an_error_not_a_nan(tmp_path: Path) -> None:
    path = tmp_path / "nan.mcap"
    # The recorder refuses NaN (allow_nan=False); a file from elsewhere may hold one.
    _raw_mcap(path, [("/robot_1/pose", b'{"t":0.0,"tick":0,"x":NaN,"y":0.0,"theta":0.0}')])
    view = gm.read_recording(path)
    with pytest.raises(RecordingError, match="pose: x: a non-finite number"):
        view.table("pose")
    _raw_mcap(
        path, [("/events", b'{"event":"a","v":1}'), ("/events", b'{"event":"b","v":Infinity}')]
    )
    with pytest.raises(RecordingError, match="events: v: a non-finite number"):
        gm.read_recording(path).table("events")


def test_importing_gcf_mesh_does_not_import_the_api() -> None:
    code = (
        "import sys, gcf_mesh, gcf_mesh.errors; "
        "print(sorted(m for m in ('gcf_mesh.api', 'numpy', 'mcap', 'matplotlib') "
        "if m in sys.modules))"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=60, check=True
    )
    assert out.stdout.strip() == "[]"
