"""The shipped Foxglove layout (``deploy/foxglove/gcf-mesh-layout.json``): what
``tools/make_foxglove_layout.py`` writes, a well-formed layout of the app's export format,
and every topic and field it shows one that a real recording has."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from mcap.reader import make_reader

from gcf_mesh.laws import load_scenario
from gcf_mesh.messages import LinkReport
from gcf_mesh.recording.schemas import SCHEMAS
from tests.unit.test_recording import FIG8, record_sim
from tools import make_foxglove_layout

SHIPPED = Path(__file__).resolve().parents[2] / "deploy" / "foxglove" / "gcf-mesh-layout.json"


def _leaves(node: Any) -> list[str]:
    if isinstance(node, str):
        return [node]
    return _leaves(node["first"]) + _leaves(node["second"])


def _shown(panels: dict[str, Any]) -> list[str]:
    """Every message path the panels show (``/topic`` or ``/topic.field``)."""
    out: list[str] = []
    for pid, cfg in panels.items():
        kind = pid.split("!")[0]
        if kind == "3D":
            out += list(cfg["topics"])
        elif kind == "Plot":
            out += [p["value"] for p in cfg["paths"]]
        elif kind == "Log":
            out.append(cfg["topicToRender"])
        elif kind == "RawMessages":
            out.append(cfg["topicPath"])
        else:
            raise AssertionError(f"a panel this test does not know: {pid}")
    return out


def test_the_shipped_layout_is_what_the_tool_writes() -> None:
    assert SHIPPED.read_text() == make_foxglove_layout.text()


def test_the_layout_has_the_apps_form_and_the_panels_the_readme_describes() -> None:
    doc = json.loads(SHIPPED.read_text())
    assert set(doc) == {"configById", "globalVariables", "userNodes", "playbackConfig", "layout"}
    panels = doc["configById"]
    leaves = _leaves(doc["layout"])
    assert sorted(leaves) == sorted(panels) and len(leaves) == len(set(leaves))
    assert {p.split("!")[0] for p in panels} == {"3D", "Plot", "Log", "RawMessages"}
    assert panels["3D!formation"]["followTf"] == "world"
    assert panels["3D!formation"]["topics"]["/scene"]["visible"] is True
    series = [p["value"] for p in panels["Plot!e_f"]["paths"]]
    assert series == [f"/robot_{i}/e_f.e_f" for i in range(1, 21)]
    assert make_foxglove_layout.layout(50)["configById"]["Plot!e_f"]["paths"][-1]["value"] == (
        "/robot_50/e_f.e_f"
    )


def test_every_topic_and_field_the_layout_shows_is_recorded(tmp_path: Path) -> None:
    path = tmp_path / "run.mcap"
    rec, _ = record_sim(path, 40, close=False)
    stats = {"sent": 10, "delivered": 9, "dropped": 1, "delay_sum": 0.45, "delay_sq_sum": 0.03,
             "delay_max": 0.07}  # fmt: skip
    links = {"robot/1->robot/2": stats}
    report = LinkReport(
        node="robot-2", wall=1001.0, links=links, malformed=0, ticks=40, missed=0, skipped=0
    )
    rec.link_report(report, 1001.0)
    rec.event("robot_lost", 1001.0, 1.0, 3, {})
    rec.close()
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None
    schema_of = {ch.topic: summary.schemas[ch.schema_id].name for ch in summary.channels.values()}
    leader = load_scenario(FIG8).path_leader
    ids = {int(t.split("_")[1].split("/")[0]) for t in schema_of if t.startswith("/robot_")}
    for shown in _shown(json.loads(SHIPPED.read_text())["configById"]):
        topic, _, field = shown.partition(".")
        if topic.startswith("/robot_") and int(topic.split("_")[1].split("/")[0]) not in ids:
            continue  # a robot this run does not have
        if topic == f"/robot_{leader}/e_f":
            continue  # the path leader: no formation error
        assert topic in schema_of, shown
        if field:
            assert field in SCHEMAS[schema_of[topic]]["properties"], shown
