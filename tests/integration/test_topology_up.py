"""The graphs without grouping as processes: ``gcf-mesh up`` in lockstep with an ideal
network equals ``gcf-mesh sim`` (poses to 1e-9, the convergence time) under ``star`` and
``nearest`` (which change only the adjacency) and ``range`` (whose graph each robot
rebuilds every tick from its own pose and the positions its neighbours' states carry, as
``sim`` does; the run includes followers cut off from everyone, who brake)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml

from gcf_mesh.laws import law_of, load_scenario
from tests.integration.conftest import CONFIGS, scenario_file

pytestmark = pytest.mark.integration

FIG12 = "fig12_grouped.yaml"

CASES = {
    "star": ({"mode": "star"}, 4.0),
    "nearest": ({"mode": "nearest", "k": 1}, 4.0),  # k = 1: three spanning-tree edges added
    # 5.5 m connects fig12's start (5.39 m would); robot 9, at 0.3 m/s, falls out of range
    # of everyone after about 1.4 s and brakes (cut off), to the end.
    "range": ({"mode": "range", "radius": 5.5}, 6.0),
}


@pytest.mark.parametrize("mode", sorted(CASES))
def test_lockstep_equals_sim_on_each_graph_without_grouping(
    up: Any, tmp_path: Path, mode: str
) -> None:
    topology, duration = CASES[mode]
    robots = yaml.safe_load((CONFIGS / FIG12).read_text())["robots"]
    slow: dict[str, Any] = {}
    if mode == "range":
        next(r for r in robots if r["id"] == 9)["v_max"] = 0.3
        slow = {"feasibility": "warn"}  # robot 9 cannot keep up: on purpose
    path = scenario_file(
        tmp_path,
        FIG12,
        mode,
        topology=topology,
        robots=robots,
        time={"duration": duration},
        clock={"mode": "lockstep"},
        **slow,
    )
    spec = load_scenario(path)
    run = law_of(spec).simulate(spec)
    if mode == "range":
        assert run.extras["cut_off_ticks"] > 50  # the braking path is compared too
    if mode == "nearest":
        assert len(spec.added_edges) == 3  # and the added spanning-tree edges
    rc, summary, err = up(path, run=f"topo-{mode}").finish()
    assert rc in (0, 1), err  # converged or not: the comparison is what matters
    assert summary is not None
    tick = summary["ticks"] - 1
    assert tick >= spec.steps - 10  # the run went (almost) all its ticks
    for rid, pose in summary["final_poses"].items():
        assert np.allclose(pose, run.poses[tick, :, spec.index(int(rid))], atol=1e-9), rid
    assert summary["convergence_time"] == pytest.approx(run.convergence_time)


def _loop(tmp: Path) -> Path:
    """Three robots, range 1 m: the path leader drives a 2 m circle, follower 2 behind it;
    robot 3 (0.05 m/s) is soon out of range of everyone and brakes, and its last estimate
    goes stale. When the formation comes round again, robot 2 comes within range of it a
    tick before robot 3 sees robot 2: robot 2 must not use the stale estimate (sim drops
    it as the robot process does), then robot 3 hears robot 2 and drives again, for a while
    (about 0.6 s, then it is left behind again)."""
    doc = {
        "name": "loop",
        "time": {"dt": 0.05, "duration": 14.0},
        "convergence": {"tolerance": 0.1},
        "robot_defaults": {"v_max": 2.0, "omega_max": 2.0},
        "robots": [
            {"id": 1, "pose": [0.0, 0.0, 0.0], "v_max": 1.0, "omega_max": 1.0},
            {"id": 2, "pose": [-1.0, 0.0, 0.0]},
            {"id": 3, "pose": [-1.0, -1.0, 0.0], "v_max": 0.05},
        ],
        "groups": [
            {
                "name": "a",
                "leader": 1,
                "members": [1, 2, 3],
                "formation": {"slots": {2: [-1.0, 0.0], 3: [-2.0, 0.0]}},
            }
        ],
        "leader": {"id": 1, "path": {"type": "circle", "v": 1.0, "omega": 0.5}},
        "topology": {"mode": "range", "radius": 1.0},
        "controller": {"law": "gcf"},
        "clock": {"mode": "lockstep"},
        "feasibility": "warn",  # robot 3 at 0.05 m/s cannot keep up: on purpose
    }
    path = tmp / "loop.yaml"
    path.write_text(yaml.safe_dump(doc, sort_keys=False))
    return path


def test_lockstep_equals_sim_when_a_stale_robot_comes_back_in_range(
    up: Any, tmp_path: Path
) -> None:
    path = _loop(tmp_path)
    spec = load_scenario(path)
    run = law_of(spec).simulate(spec)
    braked = np.all(run.inputs[:, :, spec.index(3)] == 0.0, axis=1)
    first = int(np.argmax(braked))
    assert braked[first : first + 200].all()  # braked far longer than max_age (10 ticks)
    assert not braked[first + 200 :].all()  # and drove again when robot 2 came round
    rc, summary, err = up(path, run="topo-loop").finish()
    assert rc in (0, 1), err
    assert summary is not None
    tick = summary["ticks"] - 1
    assert tick >= spec.steps - 10
    for rid, pose in summary["final_poses"].items():
        assert np.allclose(pose, run.poses[tick, :, spec.index(int(rid))], atol=1e-9), rid
    assert summary["convergence_time"] == pytest.approx(run.convergence_time)
