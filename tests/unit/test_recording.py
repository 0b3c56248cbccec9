"""The MCAP recorder and reader on a synthetic run: counts, attachment, torn files, recover."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from mcap.reader import make_reader

from gcf_mesh.analysis.analyze import analyze_file
from gcf_mesh.laws import LAWS, load_scenario
from gcf_mesh.laws.gcf.simulate import simulate
from gcf_mesh.measurement import TickMeter
from gcf_mesh.messages import PlantPose, VelocityCommand
from gcf_mesh.recording.reader import read_recording, recover
from gcf_mesh.recording.recorder import Recorder

FIG8 = Path(__file__).resolve().parents[2] / "configs" / "fig08_triangle_column.yaml"


def cli(*args: str) -> subprocess.CompletedProcess[str]:
    """``gcf-mesh ARGS`` as a real subprocess."""
    return subprocess.run(
        [sys.executable, "-m", "gcf_mesh", *args], capture_output=True, text=True, timeout=120
    )


def record_sim(
    path: Path, ticks: int, flush_period: float = 1.0, close: bool = True
) -> tuple[Recorder, TickMeter]:
    """Record the simulator's first ``ticks`` ticks as if they had come over the wire."""
    s = load_scenario(FIG8)
    r = simulate(s)
    rec = Recorder(path, s, "unit", flush_period=flush_period)
    meter = LAWS["gcf"].meter(s, True)
    lead = s.path_leader
    for k in range(ticks):
        wall = 1000.0 + k * s.dt
        for n, rid in enumerate(s.ids):
            x, y, th = (float(v) for v in r.poses[k, :, n])
            msg = PlantPose(robot_id=rid, seq=k, tick=k, stamp=k * s.dt, wall=wall, pose=(x, y, th))
            rec.pose(msg, wall)
            meter.add_pose(k, rid, msg.pose)
            v, w = (float(u) for u in r.inputs[k, :, n])
            rec.cmd(
                VelocityCommand(
                    robot_id=rid, seq=k, tick=k, stamp=k * s.dt, wall=wall, v=v, omega=w
                ),
                wall,
            )
            if rid == lead:
                meter.add_leader_cmd(k, v, w)
        for row in meter.pop_ready():
            rec.tick(row, wall)
    if close:
        _, overall = meter.convergence()
        rec.summary(
            {
                "ticks": len(meter.times),
                "last_tick": meter.next_tick - 1,
                "convergence_time": overall,
            },
            2000.0,
        )
        rec.close()
    return rec, meter


def test_round_trip_counts_attachment_metadata(tmp_path: Path) -> None:
    path = tmp_path / "run.mcap"
    rec, meter = record_sim(path, 200)
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary is not None
        topics = {c.topic: c for c in summary.channels.values()}
        counts = summary.statistics.channel_message_counts  # type: ignore[union-attr]
        by_topic = {topics_id.topic: counts[cid] for cid, topics_id in summary.channels.items()}
        atts = list(reader.iter_attachments())
        meta = {m.name: m.metadata for m in reader.iter_metadata()}
    assert by_topic == rec.counts
    assert by_topic["/robot_1/pose"] == 200 and by_topic["/robot_5/cmd"] == 200
    assert by_topic["/robot_1/e_f"] == len(meter.times) and "/robot_5/e_f" not in by_topic
    assert by_topic["/tf"] == len(meter.times)
    assert by_topic["/scene"] == len(range(0, len(meter.times), 2))  # every 0.1 s at dt 0.05
    assert topics["/tf"].message_encoding == "json"
    assert atts[0].data == FIG8.read_bytes() and atts[0].media_type == "application/yaml"
    assert meta["gcf_mesh"]["scenario"] == "fig08-triangle-column"
    assert set(meta["gcf_mesh"]) >= {"seed", "version", "git_revision", "run"}


def test_analyze_recomputes_the_recorded_convergence(tmp_path: Path) -> None:
    path = tmp_path / "run.mcap"
    _, meter = record_sim(path, 400)
    report = analyze_file(path).report()
    _, overall = meter.convergence()
    assert report["convergence_time"] == overall is not None
    assert report["matches_live"] is True
    assert report["torn"] is False
    # And it equals the simulator's own figure on the same ticks.
    assert overall == pytest.approx(6.1)


def test_torn_file_is_read_up_to_the_tear_and_recovered(tmp_path: Path) -> None:
    path = tmp_path / "run.mcap"
    # flush_period 0: every message closes a chunk, as if a flush had just happened.
    rec, _ = record_sim(path, 300, flush_period=0.0, close=False)
    rec._file.flush()
    torn = tmp_path / "torn.mcap"
    size = path.stat().st_size
    shutil.copy(path, torn)
    with open(torn, "r+b") as f:  # cut the last record in half, as SIGKILL would
        f.truncate(size - 37)
    rec.close()
    with open(torn, "rb") as f, pytest.raises(Exception):  # noqa: B017
        list(make_reader(f).iter_messages())
    got = read_recording(torn)
    assert got.torn is True
    assert got.count("/robot_1/pose") >= 299
    report = analyze_file(torn).report()
    assert report["torn"] is True and report["ticks"] >= 290
    fixed = tmp_path / "fixed.mcap"
    copied, was_torn = recover(torn, fixed)
    assert was_torn is True and copied == sum(got.counts.values())
    with open(fixed, "rb") as f:
        reader = make_reader(f)
        assert reader.get_summary() is not None
        assert sum(1 for _ in reader.iter_messages()) == copied
        assert next(reader.iter_attachments()).data == FIG8.read_bytes()


def test_values_are_finite_json(tmp_path: Path) -> None:
    path = tmp_path / "run.mcap"
    record_sim(path, 50)
    got = read_recording(path)
    e = [m["e_f"] for m in got.messages["/robot_3/e_f"]]
    assert np.all(np.isfinite(e)) and got.messages["/robot_3/e_f"][0]["tick"] == 0


def test_meter_skips_a_tick_that_lost_a_pose() -> None:
    from gcf_mesh.measurement import WAIT_TICKS

    s = load_scenario(FIG8)
    meter = LAWS["gcf"].meter(s, True)
    pose = (0.0, 0.0, 0.0)
    for k in range(3 + WAIT_TICKS + 1):
        for rid in s.ids:
            if not (k == 3 and rid == 2):  # robot 2's pose of tick 3 never arrives
                meter.add_pose(k, rid, pose)
        meter.add_leader_cmd(k, 1.0, 0.0)
    rows = meter.pop_ready()
    assert [r.tick for r in rows] == [t for t in range(3 + WAIT_TICKS + 1) if t != 3]
    assert meter.skipped == 1


def test_recover_refuses_its_own_source_and_non_recordings(tmp_path: Path) -> None:
    path = tmp_path / "run.mcap"
    record_sim(path, 20)
    before = path.read_bytes()

    same = cli("recover", str(path), str(path))
    assert same.returncode == 2 and "another file" in same.stderr
    assert path.read_bytes() == before
    junk = tmp_path / "junk.mcap"
    junk.write_text("hello")
    bad = cli("recover", str(junk), str(tmp_path / "out.mcap"))
    assert bad.returncode == 2 and "not a recording" in bad.stderr
    assert not (tmp_path / "out.mcap").exists()


def test_analyze_compare_two_runs(tmp_path: Path) -> None:
    import json

    a, b = tmp_path / "a.mcap", tmp_path / "b.mcap"
    record_sim(a, 200)
    record_sim(b, 60)

    both = cli("analyze", "--compare", str(a), str(b), "--json")
    assert both.returncode == 0, both.stderr
    reports = json.loads(both.stdout)
    assert [r["ticks"] for r in reports] == [200, 60]
    assert reports[0]["converged"] is True and reports[1]["converged"] is False
    table = cli("analyze", "--compare", str(a), str(b))
    assert table.returncode == 0 and "a.mcap" in table.stdout and "never" in table.stdout
    lone = cli("analyze", str(a), str(b))
    assert lone.returncode == 2 and "--compare" in lone.stderr


def test_meter_convergence_equals_the_core_definition(tmp_path: Path) -> None:
    from gcf_mesh.core.metrics import convergence_times

    s = load_scenario(FIG8)
    for ticks in (30, 130, 400):
        _, meter = record_sim(tmp_path / f"r{ticks}.mcap", ticks)
        per, overall = meter.convergence()
        want = convergence_times(meter.times, meter.error_matrix(), s.tolerance)
        assert list(per.values()) == want
        assert overall == (None if None in want else max(t for t in want if t is not None))


def _feed_members(rec: Recorder, meter: TickMeter, spec: object, ticks: range, leader: int) -> None:
    """Poses for ``spec``'s members at their start poses, and the leader's zero command."""
    from gcf_mesh.scenario import Scenario

    assert isinstance(spec, Scenario)
    for k in ticks:
        wall = 1000.0 + k * spec.dt
        for rid in spec.ids:
            x, y, th = (float(v) for v in spec.start_poses()[:, spec.index(rid)])
            msg = PlantPose(
                robot_id=rid, seq=k, tick=k, stamp=k * spec.dt, wall=wall, pose=(x, y, th)
            )
            rec.pose(msg, wall)
            meter.add_pose(k, rid, msg.pose)
        meter.add_leader_cmd(k, 0.0, 0.0)
        for row in meter.pop_ready():
            rec.tick(row, wall)


@pytest.mark.parametrize("who", ["follower", "group_leader", "two", "joined"])
def test_members_leaving_and_joining_are_recorded_not_a_crash(tmp_path: Path, who: str) -> None:
    # The supervisor died here when a robot left: /tf and /scene were written with the
    # scenario's robots while the tick's poses had the membership's (issue 10).
    from gcf_mesh.membership import plan_join, plan_leave

    s = load_scenario(FIG8.with_name("fig12_grouped.yaml"))
    leaders = {g.leader for g in s.groups}
    followers = [i for i in s.ids if i not in leaders]
    group_leader = next(g.leader for g in s.groups if g.leader != s.path_leader)
    after = {
        "follower": lambda: plan_leave(s, followers[0]),
        "group_leader": lambda: plan_leave(s, group_leader),
        "two": lambda: plan_leave(plan_leave(s, followers[0]), followers[-1]),
        "joined": lambda: plan_leave(plan_join(s, group="a").scenario, max(s.ids) + 1),
    }[who]()
    path = tmp_path / "run.mcap"
    rec = Recorder(path, s, "unit")
    meter = LAWS["gcf"].meter(s, True)
    meter.change(20, after)
    _feed_members(rec, meter, s, range(20), s.path_leader)
    _feed_members(rec, meter, after, range(20, 40), s.path_leader)
    rec.close()
    assert len(meter.times) == 40
    tf = read_recording(path).messages["/tf"]
    assert len(tf) == 40
    last = {t["child_frame_id"] for t in tf[-1]["transforms"]}
    assert last == {f"robot_{i}" for i in after.ids}, "the last /tf has the members of its tick"
    first = {t["child_frame_id"] for t in tf[0]["transforms"]}
    assert first == {f"robot_{i}" for i in s.ids}


def test_chunk_indexes_are_packed_and_the_file_keeps_every_index(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # The writer's per-chunk indexes grew the supervisor by megabytes an hour (soak): they
    # are kept as bytes now, and the file must be exactly as indexed as before.
    from gcf_mesh.recording import recorder as recorder_mod

    def summary_of(path: Path) -> Any:
        with open(path, "rb") as f:
            summary = make_reader(f).get_summary()
        assert summary is not None
        return summary

    packed_path, plain_path = tmp_path / "packed.mcap", tmp_path / "plain.mcap"
    rec, _ = record_sim(packed_path, 300, flush_period=0.0, close=False)
    held = rec._w._Writer__chunk_indices  # type: ignore[attr-defined]
    assert len(held) > 10 and all(isinstance(i, recorder_mod._PackedRecord) for i in held)
    rec.close()
    monkeypatch.setattr(recorder_mod.Recorder, "_pack_chunk_indexes", lambda self: None)
    record_sim(plain_path, 300, flush_period=0.0, close=False)[0].close()
    packed, plain = summary_of(packed_path), summary_of(plain_path)
    assert len(packed.chunk_indexes) == len(plain.chunk_indexes) > 10
    for a, b in zip(packed.chunk_indexes, plain.chunk_indexes, strict=True):
        assert a.message_index_offsets and len(a.message_index_offsets) == len(
            b.message_index_offsets
        )
        assert (a.chunk_length, a.message_index_length) == (b.chunk_length, b.message_index_length)
    with open(packed_path, "rb") as f:
        assert sum(1 for _ in make_reader(f).iter_messages()) == sum(
            packed.statistics.channel_message_counts.values()
        )


def test_analyze_takes_a_run_folder_for_its_recording(tmp_path: Path) -> None:
    """Issue 24: ``analyze runs/RUN/`` (the folder up makes beside ``RUN.mcap``) was a
    traceback (IsADirectoryError), exit 1."""
    import json

    runs = tmp_path / "runs"
    (runs / "r1" / "logs").mkdir(parents=True)  # as up leaves it: RUN/ beside RUN.mcap
    record_sim(runs / "r1.mcap", 40)
    # A run recorded elsewhere (--record): its summary.json names the file.
    (runs / "r2").mkdir()
    record_sim(tmp_path / "elsewhere.mcap", 30)
    (runs / "r2" / "summary.json").write_text(
        json.dumps({"recording": str(tmp_path / "elsewhere.mcap")})
    )
    for folder, recording, ticks in (
        (f"{runs / 'r1'}/", runs / "r1.mcap", 40),
        (str(runs / "r2"), tmp_path / "elsewhere.mcap", 30),
    ):
        proc = cli("analyze", folder, "--json")
        assert proc.returncode == 0, proc.stderr
        report = json.loads(proc.stdout)
        assert report["file"] == str(recording) and report["ticks"] == ticks
    # A folder without a recording: one line naming it and where the recording would be.
    (runs / "r3").mkdir()
    bad = cli("analyze", str(runs / "r3"))
    assert bad.returncode == 2, bad.stderr
    assert bad.stderr == (
        f"gcf-mesh: error: {runs / 'r3'}: expected a recording (.mcap) or a run's folder, got "
        f"a directory without one (no {runs / 'r3.mcap'} beside it, none named in its "
        "summary.json)\n"
    )
