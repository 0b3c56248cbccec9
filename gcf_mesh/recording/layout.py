"""Foxglove layouts: the panels gcf-mesh ships, for one run's robots (``gcf-mesh layout``).

A layout is the file the Foxglove app exports and imports (*Layouts > Import from file*):
``configById`` (each panel's settings, keyed ``Type!id``, its title in
``foxglovePanelTitle``), ``globalVariables``, ``userNodes``, ``playbackConfig`` and
``layout`` (the split tree of panel ids). Panels:

* **Formation** (``3D!formation``): ``/scene`` (robots as arrows and spheres, orange the
  path leader, their slots as green discs, the topology's links as grey lines, ids as
  labels) over ``/tf`` (``world`` -> ``robot_<id>``), seen from above, following ``world``.
* **e_f** (``Plot!e_f``): one series per measured robot, ``/robot_<id>/e_f.e_f`` (Eq. 32,
  metres, signed), against the log time (a lockstep run's is its simulated time,
  :mod:`gcf_mesh.recording.logclock`). The path leader has no ``e_f``: the panel's title
  names it, and a robot that became path leader (a failover) is marked in its series'
  label, with the time it took over.
* **Events** (``Log!events``): ``/rosout``, the supervisor's log.
* **Links** (``Plot!links``): ``/links.loss_rate`` and ``/links.mean_delay`` [s] of every
  emulated link, one point per link and report (about one a second).
* **Event details** (``RawMessages!events``): the latest ``/events`` message.

:func:`layout` takes a :class:`Robots`: :func:`robots_of_scenario` (a scenario file: its
robots), :func:`robots_of_recording` (a recording: the robots recorded, joined robots
included, and the leaders its membership changes elected), or :func:`numbered` (ids
``1..N``: the generic layout shipped in ``deploy/foxglove/``, ``tools/make_foxglove_layout.py``).
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from gcf_mesh.errors import RecordingError
from gcf_mesh.laws import formation, law_of, load_scenario, parse_recorded
from gcf_mesh.membership import decode_members
from gcf_mesh.recording.reader import check_recording, read_recording
from gcf_mesh.scenario import RunSpec

__all__ = [
    "Robots",
    "layout",
    "layout_text",
    "numbered",
    "robots_of",
    "robots_of_recording",
    "robots_of_scenario",
]

_E_F_TOPIC = re.compile(r"^/robot_(\d+)/e_f$")


@dataclass(frozen=True)
class Robots:
    """The robots a layout shows.

    ``measured``: the ids whose ``e_f`` is plotted, in order; ``leaders``: each robot that
    was the path leader, with the simulation time [s] it led from (the first at 0.0; empty
    for a law without one, such as PFC); ``name``: the scenario's, for the titles (empty:
    a generic layout); ``law``: the scenario's law (PFC's ``e_f`` is its ring error).
    """

    measured: tuple[int, ...]
    leaders: dict[int, float] = field(default_factory=dict)
    name: str = ""
    law: str = ""


def numbered(robots: int) -> Robots:
    """Ids ``1..robots``, no leader named: a layout for any run of at most that many."""
    if robots < 1:
        raise ValueError(f"robots: expected an integer >= 1, got {robots}")
    return Robots(tuple(range(1, robots + 1)))


def robots_of_scenario(spec: RunSpec) -> Robots:
    """The robots of a scenario: those its law measures (a formation law: every robot but
    the path leader; PFC: every robot)."""
    meter = law_of(spec).meter(spec, False)
    planned = formation(spec)
    leaders = {planned.path_leader: 0.0} if planned is not None else {}
    return Robots(tuple(sorted(meter.followers)), leaders, spec.name, spec.law)


def robots_of_recording(path: str | Path) -> Robots:
    """The robots of a recorded run: every robot with a recorded ``e_f`` (joined robots
    included, a robot that left too), and the path leaders: the scenario's (its
    attachment), then each one its membership changes named (a failover).

    Raises
    ------
    RecordingError
        If ``path`` is not a recording (:func:`~gcf_mesh.recording.reader.check_recording`),
        holds no scenario, or no robot's ``e_f``.
    """
    p = check_recording(path)
    rec = read_recording(p, topics={"/membership"})
    measured = sorted({int(m.group(1)) for t in rec.log_times if (m := _E_F_TOPIC.match(t))})
    texts = [(n, d) for n, d in rec.attachments.items() if n.endswith((".yaml", ".yml"))]
    if not texts:
        raise RecordingError(f"{p}: no scenario attachment: not a gcf-mesh recording")
    if not measured:
        raise RecordingError(f"{p}: no robot's e_f is recorded: nothing to plot")
    spec = parse_recorded(texts[0][1].decode(), f"{p}:{texts[0][0]}")
    planned = formation(spec)
    leaders: dict[int, float] = {}
    if planned is not None:
        leaders[planned.path_leader] = 0.0
        for msg in rec.messages.get("/membership", []):
            lead = decode_members(planned, msg["members"]).path_leader
            leaders.setdefault(lead, int(msg["tick"]) * spec.dt)
    return Robots(tuple(measured), leaders, spec.name, spec.law)


def robots_of(path: str | Path) -> Robots:
    """The robots of ``path``: a recording (``.mcap``, or a run's folder) or else a
    scenario file (any law's).

    Raises
    ------
    RecordingError
        For a recording that cannot be read (:func:`robots_of_recording`).
    ScenarioError
        For a scenario that cannot be loaded.
    """
    p = Path(path)
    if p.is_dir() or p.suffix.lower() == ".mcap":
        return robots_of_recording(p)
    return robots_of_scenario(load_scenario(p))


def _label(rid: int, leaders: dict[int, float]) -> str:
    since = leaders.get(rid)
    if since is None:
        return f"robot {rid}"
    return f"robot {rid} (path leader from t = {since:g} s)"


def _plot(title: str, paths: list[dict[str, Any]]) -> dict[str, Any]:
    return {
        "foxglovePanelTitle": title,
        "title": title,
        "paths": paths,
        "showXAxisLabels": True,
        "showYAxisLabels": True,
        "showLegend": True,
        "legendDisplay": "floating",
        "showPlotValuesInLegend": False,
        "isSynced": True,
        "xAxisVal": "timestamp",
        "sidebarDimension": 240,
    }


def _series(value: str, label: str, line: bool = True) -> dict[str, Any]:
    return {
        "value": value,
        "enabled": True,
        # The log time: a lockstep recording's is its simulated time, so the x axis is the
        # run's seconds (the payloads' timestamp is the same time).
        "timestampMethod": "receiveTime",
        "label": label,
        "showLine": line,
    }


def _e_f_title(robots: Robots) -> str:
    # PFC records its ring error on the e_f topics (docs/recordings.md).
    title = (
        "ring error per robot [m] (PFC)" if robots.law == "pfc" else "e_f per robot [m] (Eq. 32)"
    )
    first = [rid for rid, t in robots.leaders.items() if t == 0.0]
    if first:
        title += f"; path leader: robot {first[0]} (no e_f)"
    return f"{robots.name}: {title}" if robots.name else title


def layout(robots: Robots) -> dict[str, Any]:
    """The layout (the app's import format, module docstring) for ``robots``."""
    prefix = f"{robots.name}: " if robots.name else ""
    panels: dict[str, Any] = {
        "3D!formation": {
            "foxglovePanelTitle": f"{prefix}formation from above"
            + ("" if robots.law == "pfc" else " (path leader orange)"),
            "cameraState": {
                "distance": 40.0,
                "perspective": False,
                "phi": 0.0,
                "thetaOffset": 0.0,
                "target": [0.0, 0.0, 0.0],
                "targetOffset": [0.0, 0.0, 0.0],
                "targetOrientation": [0.0, 0.0, 0.0, 1.0],
                "fovy": 45.0,
                "near": 0.5,
                "far": 5000.0,
            },
            "followMode": "follow-none",
            "followTf": "world",
            "scene": {"enableStats": False},
            "transforms": {},
            "topics": {"/scene": {"visible": True}},
            "layers": {
                "grid": {
                    "visible": True,
                    "frameLocked": True,
                    "label": "Grid",
                    "instanceId": "grid",
                    "layerId": "foxglove.Grid",
                    "frameId": "world",
                    "size": 60,
                    "divisions": 60,
                    "lineWidth": 1,
                    "color": "#248eff40",
                    "position": [0, 0, 0],
                    "rotation": [0, 0, 0],
                    "order": 1,
                }
            },
            "imageMode": {},
        },
        "Plot!e_f": _plot(
            _e_f_title(robots),
            [
                _series(f"/robot_{rid}/e_f.e_f", _label(rid, robots.leaders))
                for rid in robots.measured
            ],
        ),
        "Log!events": {
            "foxglovePanelTitle": "events (/rosout)",
            "searchTerms": [],
            "minLogLevel": 1,
            "topicToRender": "/rosout",
            "nameFilter": {},
        },
        "Plot!links": _plot(
            "links: loss rate, mean delay [s]",
            [
                _series("/links.loss_rate", "loss rate", line=False),
                _series("/links.mean_delay", "mean delay [s]", line=False),
            ],
        ),
        "RawMessages!events": {
            "foxglovePanelTitle": "latest event (/events)",
            "topicPath": "/events",
            "diffEnabled": False,
            "diffMethod": "custom",
            "diffTopicPath": "",
            "showFullMessageForDiff": False,
            "expansion": "all",
        },
    }
    tree = {
        "direction": "row",
        "splitPercentage": 55,
        "first": "3D!formation",
        "second": {
            "direction": "column",
            "splitPercentage": 45,
            "first": "Plot!e_f",
            "second": {
                "direction": "column",
                "splitPercentage": 55,
                "first": {
                    "direction": "row",
                    "splitPercentage": 60,
                    "first": "Log!events",
                    "second": "RawMessages!events",
                },
                "second": "Plot!links",
            },
        },
    }
    return {
        "configById": panels,
        "globalVariables": {},
        "userNodes": {},
        "playbackConfig": {"speed": 1.0},
        "layout": tree,
    }


def layout_text(robots: Robots) -> str:
    """:func:`layout` as the file's text (indented JSON, a final newline)."""
    return json.dumps(layout(robots), indent=2) + "\n"
