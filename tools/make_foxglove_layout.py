"""Write the Foxglove layout gcf-mesh ships: ``deploy/foxglove/gcf-mesh-layout.json``.

Usage: ``python tools/make_foxglove_layout.py [--robots 20] [-o FILE]``.

The file is in the form the Foxglove app exports and imports (*Layouts > Import from file*):
``configById`` (each panel's settings, keyed ``Type!id``), ``globalVariables``,
``userNodes``, ``playbackConfig`` and ``layout`` (the split tree of panel ids). It works for
a live view (``up --foxglove``, ``gcf-mesh view``) and for a recording alike: the topics
are the same. Panels:

* **3D** (``3D!formation``): ``/scene`` (robots as arrows and spheres, orange the path
  leader, their slots as green discs, the topology's links as grey lines, ids as labels)
  over ``/tf`` (``world`` -> ``robot_<id>``), seen from above, following ``world``.
* **e_f** (``Plot!e_f``): one series per robot, ``/robot_<id>/e_f.e_f`` (Eq. 32, metres,
  signed), for ids 1 to ``--robots`` (a robot that is not there draws nothing; the leader has
  no ``e_f``).
* **Events** (``Log!events``): ``/rosout``, the supervisor's log: every event, join, leave,
  failover and formation switch, one line each, warnings for losses.
* **Links** (``Plot!links``): ``/links.loss_rate`` and ``/links.mean_delay`` [s] of every
  emulated link, one point per link and report (about one a second).
* **Event details** (``RawMessages!events``): the latest ``/events`` message, with its fields.

``tests/unit/test_layout.py`` checks that the shipped file is what this script writes and
that every topic and field it names is one the recorder writes.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

OUT = Path(__file__).resolve().parents[1] / "deploy" / "foxglove" / "gcf-mesh-layout.json"
ROBOTS = 20  # series in the e_f plot: ids 1..ROBOTS


def _plot(title: str, paths: list[dict[str, Any]]) -> dict[str, Any]:
    return {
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
        "timestampMethod": "receiveTime",
        "label": label,
        "showLine": line,
    }


def layout(robots: int = ROBOTS) -> dict[str, Any]:
    """The layout, for e_f series of robots 1..``robots``."""
    panels: dict[str, Any] = {
        "3D!formation": {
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
            "e_f per robot [m] (Eq. 32)",
            [_series(f"/robot_{i}/e_f.e_f", f"robot {i}") for i in range(1, robots + 1)],
        ),
        "Log!events": {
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


def text(robots: int = ROBOTS) -> str:
    """The layout file's text (what is shipped, for the default ``robots``)."""
    return json.dumps(layout(robots), indent=2) + "\n"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--robots", type=int, default=ROBOTS, help="e_f series: ids 1..N")
    parser.add_argument("-o", "--out", type=Path, default=OUT, help="where to write it")
    args = parser.parse_args()
    if args.robots < 1:
        parser.error(f"--robots: expected an integer >= 1, got {args.robots}")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(text(args.robots))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
