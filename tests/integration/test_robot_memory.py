"""A GCF robot process maps no numpy (nor scipy), from its start through a roster change,
and neither does a ``gcf-mesh robot --connect`` joiner (real processes: ``gcf-mesh up`` on
127.0.0.1). numpy is about 14 MB of a process's RSS; a GCF robot's tick does not use it
(README, *What a robot's tick costs*)."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import pytest

from gcf_mesh.laws import load_scenario
from tests.integration.conftest import (
    assert_ran_to_its_end,
    await_join,
    run_started,
    scenario_file,
    wait_for,
)

pytestmark = pytest.mark.integration

# numpy's and scipy's compiled extensions, as a process maps them once imported.
HEAVY_OBJECTS = ("_multiarray_umath", "numpy.libs", "/numpy/", "/scipy/")


def _heavy_mappings(pid: int) -> list[str]:
    """The mapped files of process ``pid`` that belong to numpy or scipy."""
    maps = Path(f"/proc/{pid}/maps").read_text().splitlines()
    files = {line.split()[-1] for line in maps if len(line.split()) >= 6}
    return sorted(f for f in files if any(h in f for h in HEAVY_OBJECTS))


def _peak_rss_mb(pid: int) -> float:
    status = Path(f"/proc/{pid}/status").read_text().splitlines()
    return int(next(ln for ln in status if ln.startswith("VmHWM:")).split()[1]) / 1024.0


def test_gcf_robots_and_a_joiner_map_no_numpy(up: Any, robots: Any, tmp_path: Path) -> None:
    path = scenario_file(tmp_path, "fig12_grouped.yaml", "nonumpy", time={"duration": 20.0})
    u = up(path, run="nonumpy")
    mesh = u.mesh()
    pids = {name: pid for name, pid in mesh["pids"].items() if name.startswith("robot-")}
    assert sorted(pids) == sorted(f"robot-{r}" for r in load_scenario(path).ids)
    for pid in pids.values():
        assert b"gcf_mesh.nodes.robot" in Path(f"/proc/{pid}/cmdline").read_bytes()
    # The plant is the same kind of process and does import numpy: the check can see it.
    plant = mesh["pids"]["plant"]
    wait_for(lambda: _heavy_mappings(plant), 30.0, "the plant to map numpy")
    run_started(u)
    joiner = robots("--connect", mesh["join_endpoints"][0], "--run", mesh["run"])
    line, err = await_join(joiner, "the joiner to be admitted")
    assert line.startswith("joined run"), line
    # Past the roster's effective tick (0.5 s): every robot has switched to the new
    # membership, and the joiner is ticking.
    time.sleep(3.0)
    assert joiner.poll() is None, err
    for name, pid in [*pids.items(), ("joiner", joiner.pid)]:
        assert _heavy_mappings(pid) == [], f"{name} ({_peak_rss_mb(pid):.1f} MB peak RSS)"
    joiner.terminate()
    assert joiner.wait(10) == 130, err
    # What the robots map is the point, not converging; the joiner's token went with it.
    joined = int(line.split("as robot ", 1)[1].split(",", 1)[0])
    summary = assert_ran_to_its_end(*u.finish(), lost=[joined])
    kinds = {e["event"] for e in summary["events"]}
    assert {"robot_joined", "robot_left"} <= kinds, kinds
