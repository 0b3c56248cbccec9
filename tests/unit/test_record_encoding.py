"""The recorder's fast path for its high-rate topics writes, byte for byte, what
``json.dumps`` writes for the records as declared (``Record.build`` of
``gcf_mesh.recording.schemas``; Foxglove's ``/tf`` by the reference below), read back from a
real MCAP file; and every record the recorder writes validates against its schema."""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path
from typing import Any

import jsonschema
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from mcap.reader import make_reader

from gcf_mesh.laws import LAWS, load_scenario
from gcf_mesh.measurement import TickRow
from gcf_mesh.messages import LinkReport, PlantPose, RobotState, VelocityCommand
from gcf_mesh.netem import LinkStats
from gcf_mesh.recording.recorder import Recorder, scene_period
from gcf_mesh.recording.schemas import (
    FORMATION_ERROR,
    POSE_2D,
    RECORDS,
    ROBOT_STATE,
    SCHEMAS,
    VELOCITY_COMMAND,
    EventSample,
    Field,
    FollowerError,
    Record,
    schema_bytes,
    to_time,
)
from tests.unit.test_wire_properties import MESSAGES

FIG8 = Path(__file__).resolve().parents[2] / "configs" / "fig08_triangle_column.yaml"


def _dumps(obj: dict[str, Any]) -> bytes:
    return json.dumps(obj, separators=(",", ":"), allow_nan=False).encode()


def _ts(wall: float) -> dict[str, int]:
    return to_time(int(wall * 1e9))


def _quat(theta: float) -> dict[str, float]:
    return {"x": 0.0, "y": 0.0, "z": math.sin(theta / 2.0), "w": math.cos(theta / 2.0)}


def tick_records(row: TickRow, wall: float, tolerance: float) -> list[tuple[str, dict[str, Any]]]:
    """What :meth:`Recorder.tick` writes on ``e_f`` (as declared) and ``/tf`` (Foxglove's)."""
    out = [
        (f"/robot_{rid}/e_f", FORMATION_ERROR.build(FollowerError(row, m, tolerance), _ts(wall)))
        for m, rid in enumerate(row.followers)
    ]
    transforms = [
        {
            "timestamp": _ts(wall),
            "parent_frame_id": "world",
            "child_frame_id": f"robot_{rid}",
            "translation": {"x": float(row.poses[0, n]), "y": float(row.poses[1, n]), "z": 0.0},
            "rotation": _quat(float(row.poses[2, n])),
        }
        for n, rid in enumerate(row.ids)
    ]
    out.append(("/tf", {"transforms": transforms}))
    return out


# The wire's own strategies (every bound, absurd values included): what decoding can yield.
poses, states, cmds = (MESSAGES[k] for k in (PlantPose, RobotState, VelocityCommand))
wall = st.floats(1.0, 4e9, allow_nan=False)


# The fast formatters of the robots' messages: the Recorder method, and the declared record.
FAST: dict[type, tuple[str, Record]] = {
    PlantPose: ("pose", POSE_2D),
    RobotState: ("state", ROBOT_STATE),
    VelocityCommand: ("cmd", VELOCITY_COMMAND),
}


def _read(path: Path) -> list[tuple[str, bytes]]:
    with open(path, "rb") as f:
        return [(c.topic, m.data) for _, c, m in make_reader(f).iter_messages(log_time_order=False)]


@settings(max_examples=25, deadline=None)
@given(items=st.lists(st.tuples(st.one_of(poses, states, cmds), wall), min_size=1, max_size=20))
def test_messages_are_written_as_json_dumps_writes_them(tmp_path_factory: Any, items: Any) -> None:
    path = tmp_path_factory.mktemp("enc") / "run.mcap"
    rec = Recorder(path, load_scenario(FIG8), "unit")
    expected = []
    for msg, w in items:
        topic, record = FAST[type(msg)]
        getattr(rec, topic)(msg, w)
        expected.append((f"/robot_{msg.robot_id}/{topic}", _dumps(record.build(msg, _ts(w)))))
    rec.close()
    got = [(t, d) for t, d in _read(path) if t.startswith("/robot_")]
    assert got == expected


def _rows(n: int) -> tuple[Any, list[TickRow]]:
    s = load_scenario(FIG8)
    meter = LAWS["gcf"].meter(s, True)
    rng = np.random.default_rng(n)
    rows = []
    for k in range(n):
        for i in s.ids:
            x, y, th = (float(v) for v in rng.uniform(-50, 50, 3))
            meter.add_pose(k, i, (x, y, th))
        meter.add_leader_cmd(k, 1.0, 0.05)
        rows += meter.pop_ready()
    return s, rows


def test_measured_ticks_are_written_as_json_dumps_writes_them(tmp_path: Path) -> None:
    s, rows = _rows(12)
    path = tmp_path / "ticks.mcap"
    rec = Recorder(path, s, "unit")
    expected = []
    for row in rows:
        w = 1000.0 + row.t
        rec.tick(row, w)
        expected += [(t, _dumps(r)) for t, r in tick_records(row, w, s.tolerance)]
    rec.close()
    got = [(t, d) for t, d in _read(path) if t == "/tf" or t.endswith("/e_f")]
    assert got == expected
    # The scene goes out every scene_period of simulation: 0.1 s at fig 8's 5 robots.
    scenes = [t for t, _ in _read(path) if t == "/scene"]
    assert len(scenes) == len([r for r in rows if r.tick % round(0.1 / s.dt) == 0])


def test_a_non_finite_measurement_is_refused_as_json_dumps_refuses_it(tmp_path: Path) -> None:
    s, rows = _rows(1)
    row = rows[0]
    row.e_f[0] = math.nan
    rec = Recorder(tmp_path / "nan.mcap", s, "unit")
    with pytest.raises(ValueError, match="finite"):
        rec.tick(row, 1000.0)
    rec.close()


def test_the_scene_is_decimated_for_large_teams() -> None:
    assert scene_period(5) == pytest.approx(0.1)
    assert scene_period(20) == pytest.approx(0.1)
    assert scene_period(100) == pytest.approx(0.5)  # 200 entities a second, as at 20 robots
    assert scene_period(1000) == pytest.approx(5.0)


def test_every_message_validates_against_the_schema_of_its_channel(tmp_path: Path) -> None:
    """Every record kind the recorder writes, against the schemas it ships (Foxglove's
    official ones for /scene, /tf and /rosout): every field they require is there."""
    s, rows = _rows(12)
    path = tmp_path / "all.mcap"
    rec = Recorder(path, s, "unit")
    head: dict[str, Any] = {"seq": 3, "tick": 3, "stamp": 0.15, "wall": 1000.0}
    rec.pose(PlantPose(robot_id=1, pose=(0.5, -1.0, 0.1), **head), 1000.0)
    rec.state(
        RobotState(
            robot_id=2,
            pose=(0.5, -1.0, 0.1),
            inputs=(0.4, -0.2),
            reference=(0.6, -1.1),
            formation=(0.0, 0.5, 0.0),
            slot=(-1.0, 0.5),
            stale_neighbours=1,
            path_index=1,
            **head,
        ),
        1000.0,
    )
    rec.cmd(VelocityCommand(robot_id=3, v=0.4, omega=-0.2, **head), 1000.0)
    for row in rows:
        rec.tick(row, 1000.0 + row.t)
    stats = LinkStats(
        sent=10, delivered=9, dropped=1, delay_sum=0.09, delay_sq_sum=0.001, delay_max=0.02
    )
    report = LinkReport(
        node="robot-2",
        wall=1001.0,
        links={"robot/1->robot/2": stats.as_dict()},
        malformed=0,
        ticks=12,
        missed=1,
        skipped=0,
        out_of_window=2,
    )
    rec.link_report(report, 1001.0)
    rec.event("started", 1001.0)
    rec.event("robot_lost", 1001.5, t=0.6, robot_id=2, detail={"age": 0.4})
    rec.membership("join", 6, 12, 1, {"robots": []}, 1002.0, group="B", slot=(-2.0, 1.0))
    rec.membership("leave", 6, 20, 2, {}, 1003.0)
    rec.formation_switch(
        30, "leaders", "schedule", 3, {"shape": "column", "spacing": 1.5}, {"robots": []}, 1003.0
    )
    rec.log("error", "a line", 1003.0)
    rec.summary({"ticks": 12, "convergence_time": None}, 1004.0)
    rec.close()
    seen = set()
    with open(path, "rb") as f:
        for schema, _, message in make_reader(f).iter_messages():
            assert schema is not None and schema.data == schema_bytes(schema.name)
            jsonschema.Draft202012Validator(SCHEMAS[schema.name]).validate(json.loads(message.data))
            seen.add(schema.name)
    assert seen == set(SCHEMAS)


def test_the_fast_formatters_write_every_declared_field(tmp_path: Path) -> None:
    """Each fast formatter against its declaration: the tests above compare bytes with
    ``Record.build``, so a field added to a declaration and not to its formatter fails them
    (shown here with one extra field on each), and the schema would refuse the record."""
    s, rows = _rows(1)
    head: dict[str, Any] = {"robot_id": 1, "seq": 0, "tick": 0, "stamp": 0.0, "wall": 1000.0}
    messages = [
        PlantPose(pose=(0.5, -1.0, 0.1), **head),
        RobotState(
            pose=(0.5, -1.0, 0.1),
            inputs=(0.4, -0.2),
            reference=(0.6, -1.1),
            formation=(0.0, 0.5, 0.0),
            slot=(-1.0, 0.5),
            stale_neighbours=0,
            path_index=2,  # a path leader's waypoint state
            **head,
        ),
        VelocityCommand(v=0.4, omega=-0.2, **head),
    ]
    path = tmp_path / "fast.mcap"
    rec = Recorder(path, s, "unit")
    sources: list[tuple[str, Record, Any]] = []
    for msg in messages:
        method, record = FAST[type(msg)]
        getattr(rec, method)(msg, 1000.0)
        sources.append((f"/robot_1/{method}", record, msg))
    rec.tick(rows[0], 1000.0)
    sources.append(
        (
            f"/robot_{rows[0].followers[0]}/e_f",
            FORMATION_ERROR,
            FollowerError(rows[0], 0, s.tolerance),
        )
    )
    rec.close()
    written = dict(_read(path))
    extra = Field("extra", "number", "A new field [m]", lambda _: 1.0)
    for topic, record, source in sources:
        data = written[topic]
        assert data == _dumps(record.build(source, _ts(1000.0)))
        grown = dataclasses.replace(record, fields=(*record.fields, extra))
        assert data != _dumps(grown.build(source, _ts(1000.0)))
        assert not jsonschema.Draft202012Validator(grown.schema()).is_valid(json.loads(data))


def test_an_absent_field_is_left_out_and_a_required_one_refused() -> None:
    event = RECORDS["gcf_mesh.Event"].build(EventSample("started", None, None, None), _ts(1.0))
    assert event == {"timestamp": _ts(1.0), "event": "started", "detail": {}}
    with pytest.raises(ValueError, match="summary is required"):
        RECORDS["gcf_mesh.Summary"].build(None, _ts(1.0))
