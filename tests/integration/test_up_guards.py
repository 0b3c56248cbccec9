"""``gcf-mesh up`` as a real process: it refuses what it cannot run before it starts
anything, and the processes it does start read the scenario it validated, not the file."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest
import yaml

from tests.integration.conftest import scenario_file

pytestmark = pytest.mark.integration


@pytest.mark.parametrize(
    ("changes", "field"),
    [
        ({"time": {"dt": 0.05, "duration": 1e12}}, "time.duration"),
        ({"name": "--help"}, "name"),
        ({"network": {"default": {"latency": 1e308}}}, "network.default.latency"),
    ],
    ids=["duration 1e12", "name --help", "latency 1e308"],
)
def test_refused_before_anything_starts(
    up: Any, tmp_path: Path, changes: dict[str, Any], field: str
) -> None:
    path = scenario_file(tmp_path, "fig08_triangle_column.yaml", "bad")
    data = yaml.safe_load(path.read_text())
    data.update(changes)
    path.write_text(yaml.safe_dump(data))
    u = up(path)
    rc, summary, err = u.finish(timeout=60)
    assert rc == 2 and summary is None, err
    assert len(err.splitlines()) == 1 and f"{path}: {field}: " in err, err
    assert not u.runs_dir.exists()  # no run folder, so no process was ever spawned


def test_children_read_the_validated_copy_not_the_file(up: Any, tmp_path: Path) -> None:
    """The user's file is replaced by garbage once every process is spawned; the run goes
    on, because they all read RUN_DIR/scenario.yaml."""
    path = scenario_file(
        tmp_path,
        "fig08_triangle_column.yaml",
        "copy",
        time={"duration": 2.0},
        clock={"mode": "lockstep"},
    )
    text = path.read_text()
    u = up(path, "--max-robots", "7")
    mesh = u.mesh()
    path.write_text("garbage: [\n")
    rc, summary, err = u.finish()
    assert rc in (0, 1), err
    assert summary is not None and summary["stopped_by"] == "duration"
    assert (u.run_dir / "scenario.yaml").read_text() == text
    on_disk = json.loads((u.run_dir / "summary.json").read_text())
    assert on_disk["endpoint"] == mesh["endpoint"] == summary["endpoint"]


def test_a_listen_address_in_use_fails_fast_saying_so(up: Any, tmp_path: Path) -> None:
    """Issue 24: ``--listen`` on a port in use waited 16 s and said only "the zenoh router
    did not start listening"; the reason was in logs/router.log alone."""
    import socket
    import time

    path = scenario_file(tmp_path, "fig08_triangle_column.yaml", "busy", clock={"mode": "lockstep"})
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        began = time.monotonic()
        u = up(path, "--listen", f"tcp/127.0.0.1:{port}")
        rc, summary, err = u.finish(timeout=60)
        took = time.monotonic() - began
    assert rc == 3 and summary is None, err
    assert took < 8.0, took  # the router's exit is noticed, not waited out
    assert len(err.splitlines()) == 1, err
    assert "the zenoh router could not listen (address already in use): " in err, err
    assert f"127.0.0.1:{port}: Address already in use" in err, err  # the router's own words
    assert ".rs:" not in err and str(u.run_dir / "logs" / "router.log") in err, err
