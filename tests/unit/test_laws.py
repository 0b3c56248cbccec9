"""The law registry (:mod:`gcf_mesh.laws`): every registered law parses, simulates and
measures through the same calls, with the same summary shape; a file finds its law; the
command line's ``--law`` moves a formation scenario between laws as documented."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml

from gcf_mesh.errors import ScenarioError
from gcf_mesh.laws import (
    LAWS,
    formation,
    formation_laws,
    law_of,
    load_scenario,
    parse_scenario,
    with_options,
)
from gcf_mesh.laws.gcf.gains import DEFAULT_GAINS, GcfControllerSpec
from gcf_mesh.laws.lpsi.gains import DEFAULT_LPSI_GAINS, LpsiControllerSpec
from gcf_mesh.messages import RobotState

CONFIGS = Path(__file__).resolve().parents[2] / "configs"
ROBOT_KEYS = {"convergence_time", "error", "peak_error", "lyapunov_increases"}


def example(name: str, duration: float = 3.0) -> object:
    """The law's shipped example, under that law, cut to ``duration`` seconds."""
    data = yaml.safe_load((CONFIGS / LAWS[name].example).read_text())
    data["time"]["duration"] = duration
    spec = parse_scenario(yaml.safe_dump(data), f"<{name} example>")
    return with_options(spec, law=name) if spec.law != name else spec


def test_the_registry_lists_every_law_folder() -> None:
    folders = {
        p.name
        for p in (Path(__file__).resolve().parents[2] / "gcf_mesh" / "laws").iterdir()
        if (p / "__init__.py").exists()
    }
    assert set(LAWS) == {"gcf", "kanayama", "lpsi", "pfc"}
    # gcf and kanayama share a folder; every folder registers at least one law.
    assert folders == {"gcf", "pfc", "lpsi"}
    assert formation_laws() == ("gcf", "kanayama", "lpsi")


@pytest.mark.parametrize("name", sorted(LAWS))
def test_every_law_simulates_its_example_with_the_one_summary_shape(name: str) -> None:
    spec = example(name)
    assert spec.law == name and law_of(spec) is LAWS[name]
    run = LAWS[name].simulate(spec)
    summary = run.summary()
    assert summary["law"] == name
    assert {"scenario", "tolerance", "duration", "converged", "convergence_time", "robots"} <= set(
        summary
    )
    assert summary["robots"] and all(set(r) == ROBOT_KEYS for r in summary["robots"].values())
    assert run.error.shape == run.value.shape == (run.times.size, len(run.measured))
    assert np.all(np.isfinite(run.poses)) and np.all(np.isfinite(run.error))
    final = {int(k): v["error"] for k, v in summary["robots"].items()}
    assert final == {rid: float(run.error[-1, m]) for m, rid in enumerate(run.measured)}


@pytest.mark.parametrize("name", sorted(LAWS))
def test_every_laws_meter_measures_its_simulation_as_the_simulation_does(name: str) -> None:
    """Live (the supervisor's meter, fed tick by tick) and in process agree."""
    spec = example(name, duration=2.0)
    law = LAWS[name]
    run = law.simulate(spec)
    meter = law.meter(spec, True)
    for k in range(run.times.size):
        for i, rid in enumerate(spec.ids):
            meter.add_pose(k, rid, tuple(float(x) for x in run.poses[k, :, i]))
        if meter.leader is not None:
            u = run.inputs[k, :, spec.index(meter.leader)]
            meter.add_leader_cmd(k, float(u[0]), float(u[1]))
    meter.pop_ready()
    meter.flush()
    assert meter.followers == run.measured
    assert np.allclose(meter.error_matrix(), run.error, atol=1e-12, rtol=0)
    assert np.allclose(meter.value_matrix(), run.value, atol=1e-12, rtol=1e-12)


def test_a_pfc_section_makes_a_pfc_scenario_and_controller_law_the_rest() -> None:
    assert load_scenario(CONFIGS / "fig13_spiral_pfc.yaml").law == "pfc"
    assert formation(load_scenario(CONFIGS / "fig13_spiral_pfc.yaml")) is None
    spec = load_scenario(CONFIGS / "fig08_triangle_column.yaml")
    assert spec.law == "gcf" and formation(spec) is spec


def test_an_unknown_law_names_the_field_and_every_law() -> None:
    data = yaml.safe_load((CONFIGS / "fig08_triangle_column.yaml").read_text())
    data["controller"]["law"] = "desai"
    with pytest.raises(ScenarioError) as err:
        parse_scenario(yaml.safe_dump(data), "f.yaml")
    assert err.value.field == "controller.law"
    assert "gcf, kanayama, lpsi" in str(err.value)


def test_law_switch_keeps_shared_gains_and_takes_the_new_laws_defaults_otherwise() -> None:
    data = yaml.safe_load((CONFIGS / "fig08_triangle_column.yaml").read_text())
    data["controller"].update(consensus="position", max_age=0.3)
    data["controller"]["gains"]["k_x"] = 0.7
    spec = parse_scenario(yaml.safe_dump(data), "f.yaml")
    kan = with_options(spec, law="kanayama").controller
    assert isinstance(kan, GcfControllerSpec)
    assert (kan.law, kan.k_x, kan.consensus, kan.max_age) == ("kanayama", 0.7, "position", 0.3)
    lpsi = with_options(spec, law="lpsi").controller
    assert isinstance(lpsi, LpsiControllerSpec)
    assert (lpsi.a1, lpsi.a2, lpsi.max_age) == (*DEFAULT_LPSI_GAINS.values(), 0.3)
    back = with_options(with_options(spec, law="lpsi"), law="gcf").controller
    assert isinstance(back, GcfControllerSpec)
    assert (back.k_x, back.k_y, back.k_theta) == (
        DEFAULT_GAINS["k_x"],
        DEFAULT_GAINS["k_y"],
        DEFAULT_GAINS["k_theta"],
    )
    # What runs is what the text says: robot processes and recordings read the text.
    again = parse_scenario(with_options(spec, law="lpsi").text)
    assert again.law == "lpsi"


def test_a_pfc_scenario_cannot_switch_law() -> None:
    spec = load_scenario(CONFIGS / "fig13_spiral_pfc.yaml")
    with pytest.raises(ScenarioError, match="pfc scenarios run only under pfc"):
        with_options(spec, law="gcf")


def test_lpsi_needs_an_off_axis_point() -> None:
    data = yaml.safe_load((CONFIGS / "fig08_triangle_column.yaml").read_text())
    data["controller"] = {"law": "lpsi"}
    data["d"] = 0.0
    with pytest.raises(ScenarioError) as err:
        parse_scenario(yaml.safe_dump(data), "f.yaml")
    assert err.value.field == "d" and "d > 0" in str(err.value)


def test_lpsi_gains_are_checked_and_unknown_ones_refused() -> None:
    data = yaml.safe_load((CONFIGS / "fig08_triangle_column.yaml").read_text())
    data["controller"] = {"law": "lpsi", "gains": {"a1": -1.0}}
    with pytest.raises(ScenarioError) as err:
        parse_scenario(yaml.safe_dump(data), "f.yaml")
    assert err.value.field == "controller.gains.a1"
    data["controller"] = {"law": "lpsi", "gains": {"k_x": 1.0}}
    with pytest.raises(ScenarioError) as err:
        parse_scenario(yaml.safe_dump(data), "f.yaml")
    assert err.value.field == "controller.gains.k_x" and "unknown key" in str(err.value)


def test_lpsi_robot_tick_equals_the_simulators_step() -> None:
    """A follower's controller in a robot process computes, from its leader's published
    state, what the simulator computes for it (same extrapolation, same law)."""
    spec = example("lpsi", duration=1.0)
    run = LAWS["lpsi"].simulate(spec)
    dt = spec.dt
    for rid in spec.ids:
        ctl = LAWS["lpsi"].controller(spec, rid, None)
        leader = getattr(ctl, "leader", None)
        if leader is None:
            continue
        j, i = spec.index(leader), spec.index(rid)
        for k in (1, 7, 15):
            st = RobotState(
                robot_id=leader,
                seq=k,
                tick=k - 1,
                stamp=(k - 1) * dt,
                wall=1.0,
                pose=tuple(float(x) for x in run.poses[k - 1, :, j]),
                inputs=tuple(float(x) for x in run.inputs[k - 1, :, j]),
                formation=(0.0, 0.0, 0.0),
                reference=(0.0, 0.0),
                slot=(0.0, 0.0),
                stale_neighbours=0,
            )
            pose = tuple(float(x) for x in run.poses[k, :, i])
            out = ctl.tick(pose, (0.0, 0.0), [st], k * dt)
            assert out is not None
            assert math.isclose(out[0][0], run.inputs[k, 0, i], abs_tol=1e-9)
            assert math.isclose(out[0][1], run.inputs[k, 1, i], abs_tol=1e-9)
        # Without its leader's state a follower brakes (None), whatever else it hears.
        assert ctl.tick((0.0, 0.0, 0.0), (0.0, 0.0), [], dt) is None


def test_the_formation_laws_share_one_leader_branch() -> None:
    """Issue 25, item 2: GCF, Kanayama and l-psi robots are one
    :class:`~gcf_mesh.laws.formation.FormationController`; the path leader's tick, its
    limits and its path law are written once (no law defines its own ``tick``), and a
    successor's controller carries the running path law on."""
    from gcf_mesh.laws.formation import FormationController, path_leader_tick

    for law in formation_laws():
        s = with_options(load_scenario(CONFIGS / "fig08_triangle_column.yaml"), law=law)
        f = formation(s)
        assert f is not None
        leader = LAWS[law].controller(s, f.path_leader, None)
        assert isinstance(leader, FormationController), law
        assert "tick" not in type(leader).__dict__ and "path_index" not in type(leader).__dict__
        pose = (0.5, -0.2, 0.3)
        assert leader.tick(pose, (0.0, 0.0), [], 2.0) == path_leader_tick(
            leader.path, pose, 2.0, leader.v_max, leader.w_max
        )
        # The running path law (a waypoint law keeps state) carries on to the controller
        # that replaces the leader's at a membership change, and only the leader's does.
        running = leader.path = lambda pose, t: (0.1, 0.0)
        assert _leaders_path(law, s, leader) is running, law
        assert _leaders_path(law, s, None) is not running
        follower = LAWS[law].controller(s, next(r for r in s.ids if r != f.path_leader), None)
        assert _leaders_path(law, s, follower) is not running


def _leaders_path(law: str, s: Any, previous: Any) -> object:
    """The path law of the path leader's controller built to replace ``previous``."""
    from gcf_mesh.laws.formation import FormationController

    c = LAWS[law].controller(s, s.path_leader, previous)
    assert isinstance(c, FormationController)
    return c.path
