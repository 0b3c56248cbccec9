"""``gcf-mesh up`` of a team that cannot hold its formation (real processes, real Zenoh on
127.0.0.1): refused by default (unit-tested: tests/unit/test_feasibility.py); run under
``feasibility: warn``, it says so on stderr and in the run's summary."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest
import yaml

pytestmark = pytest.mark.integration

# The path leader drives straight at 1 m/s; its follower can do 0.5: a saturation study.
SLOW = {
    "name": "slow-follower",
    "time": {"dt": 0.05, "duration": 1.0},
    "convergence": {"tolerance": 0.1},
    "robot_defaults": {"v_max": 2.0, "omega_max": 2.0},
    "robots": [
        {"id": 1, "pose": [0.0, 0.0, 0.0], "v_max": 1.0, "omega_max": 0.2},
        {"id": 2, "pose": [-1.0, 0.0, 0.0], "v_max": 0.5},
    ],
    "groups": [
        {"name": "a", "leader": 1, "members": [1, 2], "formation": {"slots": {2: [-1.0, 0.0]}}}
    ],
    "leader": {"path": {"type": "line", "v": 1.0}},
    "controller": {"law": "gcf"},
    "clock": {"mode": "lockstep"},
    "feasibility": "warn",
}


def test_up_runs_a_team_it_was_told_may_saturate_and_says_so(up: Any, tmp_path: Path) -> None:
    path = tmp_path / "slow.yaml"
    path.write_text(yaml.safe_dump(SLOW, sort_keys=False))
    rc, summary, err = up(path, run="slow").finish()
    assert rc == 1, err  # it ran, and could not converge
    assert summary is not None and summary["ticks"] > 0
    (warning,) = summary["warnings"]
    assert warning.startswith("groups[0].formation: robot 2's slot (-1, 0) m needs 1 m/s")
    assert "its v_max is 0.5 m/s (robots[1].v_max)" in warning, warning
    assert f"gcf-mesh: warning: {path}: groups[0].formation: robot 2's slot" in err, err
