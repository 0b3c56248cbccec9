"""The in-process simulator on the shipped scenarios, and its determinism."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from gcf_mesh.core.kinematics import rk4_step
from gcf_mesh.laws import load_scenario
from gcf_mesh.laws.gcf.simulate import simulate

CONFIGS = Path(__file__).resolve().parents[2] / "configs"
SHIPPED = sorted(p for p in CONFIGS.glob("*.yaml") if load_scenario(p).law != "pfc")


@pytest.mark.parametrize("path", SHIPPED, ids=lambda p: p.name)
def test_every_shipped_scenario_converges(path: Path) -> None:
    s = load_scenario(path)
    r = simulate(s)
    t = r.convergence_time
    assert t is not None, f"{path.name} did not converge"
    # Converged means the formation holds to the end: every follower inside the tolerance
    # from t on, and the run went on for a while after it did.
    after = r.times >= t
    assert np.all(np.abs(r.error[after]) < s.tolerance)
    assert t < r.times[-1] - 2.0
    # Initially the formation is not formed: this is not a trivially converged case.
    assert np.abs(r.error[0]).max() > 10 * s.tolerance


def test_same_scenario_gives_identical_runs() -> None:
    s = load_scenario(CONFIGS / "fig08_triangle_column.yaml")
    a, b = simulate(s), simulate(s)
    assert np.array_equal(a.poses, b.poses)


def test_simulator_integrates_the_kinematics_it_commands() -> None:
    # Replay the recorded inputs through the integrator: the poses must match tick by tick.
    s = load_scenario(CONFIGS / "fig09_triangle.yaml")
    r = simulate(s)
    poses = r.poses[0]
    for k in range(50):
        for _ in range(s.substeps):
            poses = rk4_step(poses, r.inputs[k], s.d, s.physics_dt)
        assert np.allclose(poses, r.poses[k + 1], atol=1e-12)


def test_inputs_respect_each_robots_limits() -> None:
    s = load_scenario(CONFIGS / "fig08_triangle_column.yaml")
    r = simulate(s)
    v_max = np.array([x.v_max for x in s.robots])
    w_max = np.array([x.omega_max for x in s.robots])
    assert np.all(np.abs(r.inputs[:, 0]) <= v_max + 1e-12)
    assert np.all(np.abs(r.inputs[:, 1]) <= w_max + 1e-12)
    # And the followers do use their full range at the start (far from their slots).
    assert np.abs(r.inputs[:, 0, :4]).max() == pytest.approx(2.0)


def test_leader_follows_its_circle() -> None:
    # Fig. 8's leader drives v = 1, omega = 0.2 from the origin heading 0: its axle centre
    # starts d = 0.01 m behind the point, at (-d, 0), and circles (-d, 5) with radius 5.
    s = load_scenario(CONFIGS / "fig08_triangle_column.yaml")
    r = simulate(s)
    lead = s.index(5)
    x, y, th = r.poses[:, 0, lead], r.poses[:, 1, lead], r.poses[:, 2, lead]
    cx, cy = x - s.d * np.cos(th), y - s.d * np.sin(th)
    assert np.allclose(np.hypot(cx + s.d, cy - 5.0), 5.0, atol=1e-6)


def test_unconverging_run_reports_none() -> None:
    # Followers slower than the leader can never catch up with slots ahead of them.
    s = load_scenario(CONFIGS / "fig09_triangle.yaml")
    slow = dataclasses.replace(
        s,
        robots=tuple(dataclasses.replace(x, v_max=0.3) if x.id != 1 else x for x in s.robots),
        duration=10.0,
    )
    r = simulate(slow)
    assert r.convergence_time is None
    assert r.summary()["converged"] is False
