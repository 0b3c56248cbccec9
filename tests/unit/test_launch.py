"""The launcher (``gcf-mesh up``) without processes: what it hands its children, what it
keeps of the supervisor's output, and the summary file it leaves."""

from __future__ import annotations

import io
import json
import tracemalloc
from pathlib import Path
from typing import Any

import pytest

from gcf_mesh import launch
from gcf_mesh.launch import Mesh
from gcf_mesh.laws import load_scenario

CONFIGS = Path(__file__).resolve().parents[2] / "configs"


def _status(t: float, robots: int = 30) -> bytes:
    line = {
        "type": "status",
        "t": t,
        "robots": {
            str(i): {"e_f": 0.01 * i, "converged": False, "stale": 0, "alive": True}
            for i in range(robots)
        },
    }
    return (json.dumps(line) + "\n").encode()


def test_launcher_keeps_only_the_latest_line_of_each_kind(tmp_path: Path) -> None:
    """A 30-robot run prints a status line ten times a second; the launcher used to keep
    every one (1.6 MB/min). Now 5,000 lines cost what 1,000 do."""
    mesh = Mesh(load_scenario(CONFIGS / "fig08_triangle_column.yaml"), "t", tmp_path)
    tracemalloc.start()
    try:
        mesh.read_lines(io.BytesIO(b"".join(_status(k * 0.1) for k in range(1000))))
        first, _ = tracemalloc.get_traced_memory()
        stream = b"".join(_status(k * 0.1) for k in range(1000, 5000))
        before, _ = tracemalloc.get_traced_memory()
        mesh.read_lines(io.BytesIO(stream))
        after, _ = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    # Kept: one status line (a few kB); the 4,000 lines read, kept, would be about 20 MB.
    assert after - before < 200_000, (first, before, after)
    latest = mesh.latest("status")
    assert latest is not None and latest["t"] == pytest.approx(499.9)
    events = b"".join(
        (json.dumps({"type": "event", "event": "alive", "n": k}) + "\n").encode()
        for k in range(100)
    )
    mesh.read_lines(io.BytesIO(events + b"not json\n[1, 2]\n" + b'{"type": "summary", "x": 1}\n'))
    assert mesh.latest("event") == {"type": "event", "event": "alive", "n": 99}
    assert mesh.summary == {"type": "summary", "x": 1}
    assert set(mesh._latest) == {"status", "event", "summary"}


def test_summary_file_gets_the_denial_counts(tmp_path: Path) -> None:
    """The supervisor writes summary.json before the router stops counting denials; the
    launcher completes the file with what it printed."""
    mesh = Mesh(load_scenario(CONFIGS / "fig08_triangle_column.yaml"), "t", tmp_path)
    mesh.endpoint = "tcp/127.0.0.1:7447"
    mesh.join_endpoints = ["tcp/0.0.0.0:7448"]
    supervisors = {"type": "summary", "run": "t", "converged": True}
    mesh.summary_path.write_text(json.dumps(supervisors))
    mesh.denials_file = tmp_path / "denials.json"
    denied = {"total": 3, "by": {"robot-7 put gcf/t/robot/3/cmd": 3}}
    mesh.denials_file.write_text(json.dumps(denied))
    mesh.summary = dict(supervisors)
    summary = mesh.complete_summary()
    on_disk = json.loads(mesh.summary_path.read_text())
    assert summary == on_disk
    assert on_disk["denied"] == denied and on_disk["converged"] is True
    assert on_disk["endpoint"] == "tcp/127.0.0.1:7447"
    assert on_disk["join_endpoints"] == ["tcp/0.0.0.0:7448"]
    assert not list(tmp_path.glob("*.tmp"))


def test_no_summary_leaves_the_file_alone(tmp_path: Path) -> None:
    mesh = Mesh(load_scenario(CONFIGS / "fig08_triangle_column.yaml"), "t", tmp_path)
    assert mesh.complete_summary() is None
    assert not mesh.summary_path.exists()


def test_a_run_interrupted_before_its_start_gets_a_stand_in_summary(tmp_path: Path) -> None:
    """The supervisor was killed before it wrote anything (still importing when the grace
    ran out): the launcher writes the summary and a finished recording in its place."""
    from gcf_mesh.recording.reader import read_recording

    mesh = Mesh(
        load_scenario(CONFIGS / "fig08_triangle_column.yaml"),
        "t",
        tmp_path / "t",
        recording=tmp_path / "t.mcap",
    )
    mesh.run_dir.mkdir()
    mesh.stand_in_summary()
    summary = mesh.complete_summary()
    assert summary is not None and summary["stopped_by"] == "interrupt"
    assert summary["start_wall"] is None and summary["ticks"] == 0
    assert json.loads(mesh.summary_path.read_text())["stopped_by"] == "interrupt"
    recording = read_recording(tmp_path / "t.mcap")
    assert not recording.torn
    assert recording.messages["/gcf/summary"][-1]["summary"]["stopped_by"] == "interrupt"


def test_a_run_that_started_gets_no_stand_in(tmp_path: Path) -> None:
    """Once started, the recording is the supervisor's alone: torn, ``recover`` mends it,
    and an empty one must not replace it."""
    scenario = load_scenario(CONFIGS / "fig08_triangle_column.yaml")
    mesh = Mesh(scenario, "t", tmp_path, recording=tmp_path / "t.mcap")
    mesh.read_lines(io.BytesIO(b'{"type": "event", "event": "started", "start_wall": 1.0}\n'))
    mesh.stand_in_summary()
    assert mesh.complete_summary() is None
    assert not mesh.recording.exists()


class _Proc:
    def __init__(self, pid: int) -> None:
        self.pid = pid
        self.stdout = io.BytesIO(b"")

    def poll(self) -> int:
        return 0


@pytest.mark.parametrize("max_robots", [None, 25])
def test_children_read_the_validated_copy(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, max_robots: int | None
) -> None:
    """Every child gets RUN_DIR/scenario.yaml, the text the launcher validated, with
    OPTION=VALUE arguments (a runs folder named "-x" cannot read as an option)."""
    s = load_scenario(CONFIGS / "fig08_triangle_column.yaml")
    run_dir = tmp_path / "-x" / "run"
    mesh = Mesh(s, "run", run_dir, max_robots=max_robots)
    spawned: list[tuple[str, str, list[str]]] = []

    def spawn(name: str, module: str, args: Any, **kwargs: Any) -> launch.Child:
        spawned.append((name, module, list(args)))
        child = launch.Child(name, _Proc(1000 + len(spawned)))  # type: ignore[arg-type]
        mesh.children.append(child)
        return child

    monkeypatch.setattr(mesh, "_spawn", spawn)
    monkeypatch.setattr(mesh, "_read_endpoints", lambda router: ["tcp/127.0.0.1:7447"])
    mesh.start()
    copy = run_dir / "scenario.yaml"
    assert copy.read_text() == s.text
    names = [n for n, _, _ in spawned]
    assert names == ["router", "supervisor", "plant", *(f"robot-{i}" for i in s.ids)]
    for name, _, args in spawned[1:]:
        assert f"--scenario={copy}" in args and "--run=run" in args, (name, args)
        assert all(a.startswith("--") and "=" in a for a in args), (name, args)
    sup_args = spawned[1][2]
    assert ("--max-robots=25" in sup_args) == (max_robots == 25)
    assert not any(a.startswith("--max-robots") for _, _, args in spawned[2:] for a in args)
    assert json.loads((run_dir / "mesh.json").read_text())["pids"]["plant"] == 1003


def _summary(**pace: Any) -> dict[str, Any]:
    return {
        "run": "r",
        "mode": "realtime",
        "seed": 0,
        "stopped_by": "duration",
        "t_end": 10.0,
        "robots": {},
        "links": {},
        "nodes": {},
        "malformed": 0,
        "lost": [],
        "convergence_time": 4.0,
        "recorder": {"queued": 10, "written": 8, "dropped": 0, "error": None},
        **pace,
    }


def test_the_last_line_of_up_says_whether_the_run_was_real_time() -> None:
    lines: list[str] = []
    launch.print_summary(
        _summary(
            overloaded=True,
            overload_reasons=["robots met 91.9 % of their control deadlines (floor 99 %)"],
        ),
        lines.append,
    )
    assert lines[-1].startswith("NOT real time: robots met 91.9 %")
    assert lines[-2] == "recording: 10 records, 0 dropped"
    lines.clear()
    launch.print_summary(
        _summary(overloaded=False, realtime_factor=1.0, deadlines_met=1.0, lag_p99_ticks=0),
        lines.append,
    )
    assert lines[-1].startswith("real time kept: 1.00 x real time")


def test_the_live_table_shows_the_pace() -> None:
    s = load_scenario(CONFIGS / "fig08_triangle_column.yaml")
    status = {
        "t": 3.0,
        "robots": {},
        "realtime_factor": 0.71,
        "lag_ticks": 4,
        "deadlines_met": 0.93,
        "overloaded": True,
    }
    head = launch._table(status, s).splitlines()[1]
    assert head == (
        "real time x0.71  deadlines met 93.0 %  supervisor lag 4 ticks  OVERLOADED: not real time"
    )
