"""A recording's log clock (:mod:`gcf_mesh.recording.logclock`): wall for realtime runs,
simulated for lockstep ones, and how a file says which (old files: wall)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from mcap.reader import make_reader

from gcf_mesh.laws import load_scenario, with_options
from gcf_mesh.messages import PlantPose
from gcf_mesh.recording.logclock import LogClock, log_clock_of
from gcf_mesh.recording.recorder import Recorder

CONFIGS = Path(__file__).resolve().parents[2] / "configs"
FIG8 = CONFIGS / "fig08_triangle_column.yaml"
NS = 1_000_000_000


def test_a_simulated_clock_puts_tick_k_at_origin_plus_k_dt() -> None:
    clock = LogClock.simulated(0.05, origin=1_800_000_000.75)
    assert clock.origin_ns == 1_800_000_000 * NS  # floored to a whole second
    assert [clock.of_tick(9e9, k) for k in (0, 1, 600)] == [
        1_800_000_000 * NS,
        1_800_000_000 * NS + 50_000_000,
        1_800_000_030 * NS,
    ]
    assert clock.of_tick(9e9, -1) == clock.origin_ns  # before the start: at the start
    # No tick of its own: the newest tick's; a time of its own: that time, not moving "now".
    assert clock.at(9e9) == 1_800_000_030 * NS
    assert clock.at(9e9, 45.0) == 1_800_000_045 * NS
    assert clock.at(9e9) == 1_800_000_030 * NS
    assert clock.metadata() == {"log_time": "simulated", "log_time_origin": str(clock.origin_ns)}


def test_a_wall_clock_logs_the_wall_time_given() -> None:
    clock = LogClock.wall(0.05)
    assert clock.of_tick(1000.5, 7) == 1000_500_000_000
    assert clock.at(1001.25, 3.0) == 1001_250_000_000
    assert clock.metadata() == {"log_time": "wall"}


def test_bad_clocks_are_refused() -> None:
    with pytest.raises(ValueError, match="kind: expected 'wall' or 'simulated'"):
        LogClock("tai", 0.05)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="dt: expected a positive period"):
        LogClock("simulated", 0.0)


def test_what_a_recording_says_of_its_clock_old_files_included() -> None:
    old = {"run": "x", "clock": "lockstep"}  # recorded before log_time existed: wall
    assert log_clock_of(old).kind == "wall" and log_clock_of(None).kind == "wall"
    new = log_clock_of({"clock": "lockstep", "log_time": "simulated", "log_time_origin": "5"})
    assert (new.kind, new.origin_ns, new.run_time(5 + 2 * NS)) == ("simulated", 5, 2.0)
    with pytest.raises(ValueError, match="log_time: expected 'wall' or 'simulated'"):
        log_clock_of({"log_time": "gps"})
    with pytest.raises(ValueError, match="log_time_origin: expected integer ns"):
        log_clock_of({"log_time": "simulated", "log_time_origin": "soon"})


@pytest.mark.parametrize("mode", ["lockstep", "realtime"])
def test_the_recorder_stamps_log_time_and_timestamp_alike(tmp_path: Path, mode: str) -> None:
    spec = with_options(load_scenario(FIG8), clock=mode)
    path = tmp_path / "run.mcap"
    rec = Recorder(path, spec, "unit")
    for k in range(3):  # received much faster than the run's time, as lockstep does
        wall = 1_900_000_000.0 + 0.001 * k
        rec.pose(PlantPose(robot_id=1, seq=k, tick=k, stamp=k * spec.dt, wall=wall,
                           pose=(0.0, 0.0, 0.0)), wall)  # fmt: skip
    rec.log("info", "hello", 1_900_000_001.0)
    rec.close()
    with open(path, "rb") as f:
        reader = make_reader(f)
        meta = dict(next(iter(reader.iter_metadata())).metadata)
        got = [(c.topic, m.log_time, m.publish_time, json.loads(m.data)) for _, c, m in
               reader.iter_messages(log_time_order=False)]  # fmt: skip
    clock = log_clock_of(meta)
    for _, log, publish, msg in got:  # the payload's timestamp is the log time
        assert msg["timestamp"] == {"sec": log // NS, "nsec": log % NS}
        if mode == "lockstep":
            assert publish == log
    poses = [log for topic, log, _, _ in got if topic == "/robot_1/pose"]
    line = next(log for topic, log, _, _ in got if topic == "/rosout")
    if mode == "lockstep":
        assert clock.kind == "simulated" and clock.origin_ns is not None
        assert [clock.run_time(t) for t in poses] == [0.0, 0.05, 0.1]
        assert line == poses[-1]  # a log line without a time: the newest tick's
    else:
        assert clock.kind == "wall" and meta["clock"] == "realtime"
        assert poses == [int((1_900_000_000.0 + 0.001 * k) * 1e9) for k in range(3)]
        assert line == 1_900_000_001 * NS
