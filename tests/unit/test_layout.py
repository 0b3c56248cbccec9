"""The shipped Foxglove layout (``deploy/foxglove/gcf-mesh-layout.json``): what
``tools/make_foxglove_layout.py`` writes, a well-formed layout of the app's export format,
and every topic and field it shows one that a real recording has; and ``gcf-mesh layout``'s
layouts for one run (a scenario's robots, a recording's, joined robots and a new path leader
included), and what it refuses."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path
from typing import Any

from mcap.reader import make_reader

import gcf_mesh.api as gm
from gcf_mesh.laws import LAWS, load_scenario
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


# --- gcf-mesh layout: a layout for one run's robots ---------------------------------------


def _cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "gcf_mesh", *args], capture_output=True, text=True, timeout=120
    )


def _e_f_series(doc: dict[str, Any]) -> list[tuple[str, str]]:
    return [(p["value"], p["label"]) for p in doc["configById"]["Plot!e_f"]["paths"]]


def test_a_layout_for_fig8_names_exactly_its_robots_topics(tmp_path: Path) -> None:
    out = tmp_path / "deep" / "fig8.json"
    done = _cli("layout", str(FIG8), "-o", str(out))
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == f"{out}: Foxglove layout, e_f of robots 1, 2, 3, 4"
    doc = json.loads(out.read_text())
    assert _e_f_series(doc) == [(f"/robot_{i}/e_f.e_f", f"robot {i}") for i in (1, 2, 3, 4)]
    panels = doc["configById"]
    assert sorted(_leaves(doc["layout"])) == sorted(panels)
    assert all(cfg["foxglovePanelTitle"] for cfg in panels.values())  # every panel titled
    assert "path leader: robot 5 (no e_f)" in panels["Plot!e_f"]["foxglovePanelTitle"]
    # Every topic and field it shows is in that run's recording (a simulation of it).
    recorded = gm.read_recording(gm.simulate(FIG8).record(tmp_path / "fig8.mcap"))
    for shown in _shown(panels):
        topic, _, field = shown.partition(".")
        if topic in ("/links", "/rosout", "/events"):
            continue  # a simulation has no emulated links; its events come at convergence
        assert topic in recorded.topics, shown
        if field:
            assert field in recorded.messages(topic)[0], shown


def test_a_layout_for_pfc_plots_every_robot_s_ring_error(tmp_path: Path) -> None:
    out = tmp_path / "pfc.json"
    done = _cli("layout", str(FIG8.with_name("fig13_spiral_pfc.yaml")), "-o", str(out))
    assert done.returncode == 0, done.stderr
    panels = json.loads(out.read_text())["configById"]
    assert _e_f_series(json.loads(out.read_text())) == [
        (f"/robot_{i}/e_f.e_f", f"robot {i}") for i in range(1, 10)
    ]  # no leader: every robot is measured
    assert panels["Plot!e_f"]["foxglovePanelTitle"] == (
        "fig13-spiral-pfc: ring error per robot [m] (PFC)"
    )
    assert panels["3D!formation"]["foxglovePanelTitle"] == "fig13-spiral-pfc: formation from above"


def test_a_layout_from_a_recording_has_its_robots_joined_ones_and_the_new_leader(
    tmp_path: Path,
) -> None:
    from gcf_mesh.membership import encode_members, plan_failover, plan_join
    from gcf_mesh.recording.recorder import Recorder
    from tests.unit.test_recording import _feed_members

    s = load_scenario(FIG8.with_name("fig12_grouped.yaml"))
    joined = plan_join(s, group="a")
    after, election = plan_failover(joined.scenario, s.path_leader)
    path = tmp_path / "run.mcap"
    rec = Recorder(path, s, "unit")
    meter = LAWS["gcf"].meter(s, True)
    meter.change(20, joined.scenario)
    meter.change(40, after)
    _feed_members(rec, meter, s, range(20), s.path_leader)
    rec.membership("join", joined.robot_id, 20, 1, encode_members(joined.scenario), 1001.0)
    _feed_members(rec, meter, joined.scenario, range(20, 40), s.path_leader)
    rec.membership("leave", s.path_leader, 40, 2, encode_members(after), 1002.0)
    _feed_members(rec, meter, after, range(40, 60), election.robot)
    rec.close()
    out = tmp_path / "layout.json"
    done = _cli("layout", str(path), "-o", str(out))
    assert done.returncode == 0, done.stderr
    series = _e_f_series(json.loads(out.read_text()))
    recorded = sorted(int(t.split("_")[1].split("/")[0]) for t in
                      gm.read_recording(path).topics if t.endswith("/e_f"))  # fmt: skip
    assert joined.robot_id in recorded and s.path_leader not in recorded
    assert [v for v, _ in series] == [f"/robot_{i}/e_f.e_f" for i in recorded]
    labels = dict((int(v.split("_")[1].split("/")[0]), label) for v, label in series)
    assert labels[election.robot] == f"robot {election.robot} (path leader from t = 2 s)"
    assert labels[joined.robot_id] == f"robot {joined.robot_id}"


def test_layout_refuses_bad_input_with_exit_2(tmp_path: Path) -> None:
    from gcf_mesh.recording.recorder import Recorder

    not_mcap = tmp_path / "x.mcap"
    not_mcap.write_text("hello")
    bad_yaml = tmp_path / "bad.yaml"
    bad_yaml.write_text(FIG8.read_text().replace("tolerance: 0.1", "tolrance: 0.1"))
    empty = tmp_path / "empty.mcap"
    Recorder(empty, load_scenario(FIG8), "unit").close()  # a scenario, no robot's e_f
    cases = {
        str(tmp_path / "missing.mcap"): "file not found",
        str(not_mcap): "not an MCAP file",
        str(bad_yaml): "tolrance",
        str(empty): "no robot's e_f is recorded",
        str(tmp_path): "expected a recording (.mcap) or a run's folder",
    }
    for source, why in cases.items():
        done = _cli("layout", source, "-o", str(tmp_path / "out.json"))
        assert done.returncode == 2, (source, done.stderr)
        assert why in done.stderr and done.stderr.count("\n") == 1, done.stderr
    done = _cli("layout", str(FIG8), "-o", str(tmp_path))
    assert done.returncode == 2 and "is a directory" in done.stderr
    assert not (tmp_path / "out.json").exists()
