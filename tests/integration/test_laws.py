"""Every registered law runs as processes: ``gcf-mesh up`` in lockstep with an ideal
network reproduces ``gcf-mesh sim`` (poses to 1e-9, the convergence time), for each law in
the registry, so a law is tested the day it is registered."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml

from gcf_mesh.laws import LAWS, law_of, parse_scenario, with_options
from tests.integration.conftest import CONFIGS

pytestmark = pytest.mark.integration


def _lockstep_example(tmp: Path, name: str) -> Path:
    """The law's example, under that law, in lockstep, 4 s long, ideal network."""
    data = yaml.safe_load((CONFIGS / LAWS[name].example).read_text())
    data["time"]["duration"] = 4.0
    data["clock"] = {"mode": "lockstep"}
    data.pop("network", None)
    spec = parse_scenario(yaml.safe_dump(data), name)
    spec = with_options(spec, law=name) if spec.law != name else spec
    path = tmp / f"{name}.yaml"
    path.write_text(spec.text)
    return path


@pytest.mark.parametrize("name", sorted(LAWS))
def test_every_law_in_lockstep_equals_the_simulator(up: Any, tmp_path: Path, name: str) -> None:
    path = _lockstep_example(tmp_path, name)
    rc, summary, err = up(path, run=f"law-{name}").finish()
    assert rc in (0, 1), err  # converged or not: the comparison is what matters
    assert summary is not None
    spec = parse_scenario(path.read_text(), str(path))
    assert spec.law == name
    run = law_of(spec).simulate(spec)
    tick = summary["ticks"] - 1
    assert tick >= 70  # the run went most of its 80 ticks
    for rid, pose in summary["final_poses"].items():
        assert np.allclose(pose, run.poses[tick, :, spec.index(int(rid))], atol=1e-9), rid
    assert summary["law"] == name
    assert summary["convergence_time"] == pytest.approx(run.convergence_time)
    assert set(summary["robots"]) == {str(r) for r in run.measured}
