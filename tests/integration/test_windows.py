"""The windows every node holds received ticks and stamps to (issue 10) never drop genuine
traffic: realtime with emulated latency, jitter and loss at twice real time and a robot
that joined, and lockstep with delays; no node counts a message out of window."""

from __future__ import annotations

import contextlib
from pathlib import Path
from typing import Any

import pytest

from gcf_mesh import keys
from gcf_mesh.messages import LinkReport, decode
from gcf_mesh.transport.zenoh_transport import ZenohTransport
from tests.integration.conftest import (
    assert_ran_to_its_end,
    await_join,
    run_started,
    scenario_file,
    sleep_until,
)

pytestmark = pytest.mark.integration

LOSSY = {"default": {"latency": 0.1, "jitter": 0.03, "loss": 0.1}}


def _listen(endpoint: str, run: str) -> tuple[ZenohTransport, dict[str, LinkReport]]:
    latest: dict[str, LinkReport] = {}

    def on_report(key: str, payload: bytes) -> None:
        with contextlib.suppress(ValueError):
            r = decode(payload, LinkReport)
            if r.node not in latest or r.ticks >= latest[r.node].ticks:
                latest[r.node] = r

    client = ZenohTransport.connect([endpoint])
    client.subscribe(keys.link_stats_all(run), on_report)
    return client, latest


def test_realtime_traffic_is_never_out_of_window(up: Any, robots: Any, tmp_path: Path) -> None:
    path = scenario_file(
        tmp_path,
        "fig09_triangle.yaml",
        "window",
        network=LOSSY,
        time={"duration": 24.0},
        clock={"mode": "realtime", "time_scale": 2.0},
    )
    u = up(path, run="window")
    mesh = u.mesh()
    client, reports = _listen(mesh["endpoint"], mesh["run"])
    try:
        sleep_until(run_started(u) + 1.0)
        joiner = robots("--connect", mesh["join_endpoints"][0], "--run", mesh["run"])
        line, _ = await_join(joiner, "a robot to join")
        assert "joined run" in line, line
        rc, summary, err = u.finish()
    finally:
        client.close()
    summary = assert_ran_to_its_end(rc, summary, err)  # the windows are the point
    (joined,) = summary["joins"]
    assert {"plant", "robot-1", f"robot-{joined}"} <= set(reports)
    counted = {n: (r.out_of_window, r.malformed) for n, r in reports.items()}
    assert all(c == (0, 0) for c in counted.values()), counted
    assert summary["rejected"]["out_of_window"] == 0, summary["rejected"]


def test_lockstep_traffic_is_never_out_of_window(up: Any, tmp_path: Path) -> None:
    path = scenario_file(
        tmp_path,
        "fig08_triangle_column.yaml",
        "lockwindow",
        network={"default": {"latency": 0.12, "jitter": 0.02}},
        time={"duration": 10.0},
        clock={"mode": "lockstep"},
    )
    u = up(path, run="lockwindow")
    mesh = u.mesh()
    client, reports = _listen(mesh["endpoint"], mesh["run"])
    try:
        rc, summary, err = u.finish()
    finally:
        client.close()
    assert rc in (0, 1), err  # 10 s may be short of convergence: not the point here
    assert summary is not None and summary["ticks"] >= 200
    assert {"plant", *(f"robot-{i}" for i in range(1, 6))} <= set(reports)
    counted = {n: (r.out_of_window, r.malformed) for n, r in reports.items()}
    assert all(c == (0, 0) for c in counted.values()), counted
