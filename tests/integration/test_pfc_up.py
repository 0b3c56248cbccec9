"""PFC (the paper's baseline) as processes under ``gcf-mesh up``, like GCF."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

from gcf_mesh.analysis.analyze import analyze_file
from gcf_mesh.laws import load_scenario
from gcf_mesh.laws.pfc.simulate import simulate_pfc
from gcf_mesh.recording.reader import read_recording
from tests.integration.conftest import scenario_file

pytestmark = pytest.mark.integration

PFC = "fig13_spiral_pfc.yaml"


def test_pfc_lockstep_with_ideal_network_matches_the_simulator(up: Any, tmp_path: Path) -> None:
    path = scenario_file(
        tmp_path, PFC, "pfc-ideal", convergence={"hold": 1.0}, clock={"mode": "lockstep"}
    )
    u = up(path, run="pfc")
    rc, summary, err = u.finish()
    assert rc == 0, err
    assert summary is not None and summary["converged"] and summary["stopped_by"] == "hold"
    s = load_scenario(path)
    r = simulate_pfc(s)
    assert summary["convergence_time"] == pytest.approx(r.convergence_time)
    tick = summary["ticks"] - 1
    for rid, pose in summary["final_poses"].items():
        assert np.allclose(pose, r.poses[tick, :, s.index(int(rid))], atol=1e-9), rid
    # Every robot is measured (PFC has no leader) and every ring edge is emulated.
    assert set(summary["robots"]) == {str(i) for i in s.ids}
    ring = {f"robot/{j}->robot/{i}" for i in s.ids for j in s.ring_neighbours(i)}
    assert ring <= set(summary["links"])
    # The recording measures the same run.
    report = analyze_file(summary["recording"]).report()
    assert report["convergence_time"] == summary["convergence_time"]
    rec = read_recording(summary["recording"], topics={"/scene"})
    assert rec.metadata["gcf_mesh"]["law"] == "pfc"
    assert rec.messages["/scene"], "the scene is drawn for PFC runs too"


def test_pfc_converges_over_a_realistic_network(up: Any, tmp_path: Path) -> None:
    """Over links that delay, jitter and drop, in lockstep: the links' emulation is the
    same as in realtime, but no deadline is missed, so whether PFC converges is the law's
    and the network's doing, not the machine's (in realtime beside the suite's other runs,
    the ring law sometimes did not converge within the run: docs/testing.md)."""
    path = scenario_file(
        tmp_path,
        PFC,
        "pfc-lossy",
        network={"default": {"latency": 0.02, "jitter": 0.005, "loss": 0.05}},
        convergence={"hold": 1.0},
        clock={"mode": "lockstep"},
    )
    rc, summary, err = up(path, run="pfclossy").finish()
    assert rc == 0, err
    assert summary is not None and summary["converged"]
    sent = sum(int(v["sent"]) for v in summary["links"].values())
    dropped = sum(int(v["dropped"]) for v in summary["links"].values())
    # The links really dropped messages: 5 % of them, within 4.5 binomial deviations.
    assert abs(dropped / sent - 0.05) <= 4.5 * (0.05 * 0.95 / sent) ** 0.5
    # Slower than over the ideal network (the ring law feeds back its neighbours' rates,
    # which latency makes stale), and seeded: tools/reproduce_paper.py's lockstep column.
    assert summary["stopped_by"] == "hold", "converged and stayed for the hold, inside 60 s"
