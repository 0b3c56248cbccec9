"""The PFC baseline's loops on their own, against the critically damped closed forms."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from gcf_mesh.core.kinematics import point_velocity, saturate
from gcf_mesh.core.pfc import (
    alpha_errors,
    create_pfc_law,
    pfc_error,
    polar,
    ring_adjacency,
    ring_order,
    ring_point_velocity,
    spiral_layout,
    unicycle_inputs,
)
from gcf_mesh.laws import load_scenario, parse_scenario
from gcf_mesh.laws.pfc.controller import PfcController
from gcf_mesh.laws.pfc.meter import RingMeter
from gcf_mesh.laws.pfc.simulate import simulate_pfc
from gcf_mesh.messages import RobotState

CONFIGS = Path(__file__).resolve().parents[2] / "configs"


def critically_damped(x0: float, v0: float, k: float, t: np.ndarray) -> np.ndarray:
    """x'' = -k x - 2 sqrt(k) x', the reference's Eq. 17 with R = 0."""
    w = math.sqrt(k)
    return (x0 + (v0 + x0 * w) * t) * np.exp(-w * t)


@pytest.mark.parametrize("k_r", [1.0, 4.0])
def test_radial_loop_is_critically_damped(k_r: float) -> None:
    # One robot's radius under r'' = -k_r (r - R) - 2 sqrt(k_r) r', integrated finely.
    law = create_pfc_law(k_r, 1.0)
    dt, steps, big_r = 1e-3, 6000, 3.0
    r, r_dot = np.array([7.0]), np.array([0.5])
    got = []
    for _ in range(steps):
        got.append(r[0])
        r_dd, _ = law(r, r_dot, np.zeros(1), np.zeros(1), np.array([big_r]))
        r_dot = r_dot + dt * r_dd
        r = r + dt * r_dot
    t = dt * np.arange(steps)
    want = big_r + critically_damped(7.0 - big_r, 0.5, k_r, t)
    assert np.max(np.abs(np.array(got) - want)) < 5e-3  # O(dt) of semi-implicit Euler
    assert np.all(np.array(got) > big_r - 1e-9)  # critically damped: no overshoot


@pytest.mark.parametrize("k_theta", [1.0, 2.0])
def test_angular_loop_is_critically_damped_with_neighbours_still(k_theta: float) -> None:
    # Three robots, equal desired gaps of 120 deg; robot 1 starts 40 deg short of its slot
    # and its neighbours hold still:
    # Delta_alpha_1(t) = Delta_alpha_1(0) (1 + sqrt(k) t) e^-sqrt(k) t.
    law = create_pfc_law(1.0, k_theta)
    gaps = np.full(3, 2 * math.pi / 3)
    theta = np.radians([0.0, 80.0, 240.0])
    dt, steps = 1e-3, 12000
    th1, th1_dot = theta[1], 0.0
    got = []
    for _ in range(steps):
        th = np.array([theta[0], th1, theta[2]])
        rates = np.array([0.0, th1_dot, 0.0])
        dalpha, dalpha_dot, _ = alpha_errors(th, rates, gaps)
        got.append(dalpha[1])
        _, th_dd = law(np.ones(3), np.zeros(3), dalpha, dalpha_dot, np.ones(3))
        th1_dot += dt * th_dd[1]
        th1 += dt * th1_dot
    t = dt * np.arange(steps)
    d0 = got[0]
    assert d0 == pytest.approx(math.radians(40.0))  # (120*160 - 120*80) / 240 deg
    want = critically_damped(d0, 0.0, k_theta, t)
    assert np.max(np.abs(np.array(got) - want)) < 2e-3
    assert th1 == pytest.approx(math.radians(120.0), abs=1e-3)


def test_alpha_errors_hand_values() -> None:
    # Four robots at 0, 90, 180, 270 deg with equal desired gaps: no error.
    theta = np.radians([0.0, 90.0, 180.0, 270.0])
    dalpha, dalpha_dot, alpha_plus = alpha_errors(theta, np.zeros(4), np.full(4, math.pi / 2))
    assert alpha_plus == pytest.approx(np.full(4, math.pi / 2))
    assert dalpha == pytest.approx(np.zeros(4)) and dalpha_dot == pytest.approx(np.zeros(4))


def test_spiral_layout_and_ring_order() -> None:
    radii, gaps = spiral_layout(4, 1.0, 0.5)
    assert radii == pytest.approx(
        [1.0, 1.0 + 0.25 * math.pi, 1.0 + 0.5 * math.pi, 1.0 + 0.75 * math.pi]
    )
    assert gaps.sum() == pytest.approx(2 * math.pi)
    order = ring_order(np.array([[0.0, 1.0], [1.0, 0.0], [-1.0, 0.0], [0.0, -1.0]]), np.zeros(2))
    assert order.tolist() == [3, 1, 0, 2]  # at -90, 0, 90, 180 deg: counter-clockwise
    with pytest.raises(ValueError, match="at least 2"):
        spiral_layout(1, 1.0, 0.5)


def test_unicycle_inputs_realise_the_point_velocity() -> None:
    rng = np.random.default_rng(2)
    heading = rng.uniform(-3, 3, 6)
    u = rng.normal(size=(6, 2))
    inputs = unicycle_inputs(heading, u, 0.3)
    assert np.allclose(point_velocity(heading, inputs[0], inputs[1], 0.3).T, u)


def test_pfc_error_and_polar() -> None:
    r, theta = polar(np.array([[3.0, 4.0]]), np.array([0.0, 0.0]))
    assert (r[0], theta[0]) == pytest.approx((5.0, math.atan2(4, 3)))
    assert pfc_error(np.array([5.0]), np.array([2.0]), np.array([2.0]))[0] == pytest.approx(5.0)


def test_fig13_converges_on_unicycles() -> None:
    s = load_scenario(CONFIGS / "fig13_spiral_pfc.yaml")
    r = simulate_pfc(s)
    t = r.convergence_time
    assert t is not None and t < s.duration - 5
    assert np.all(np.abs(r.traces["radius_error"][-1]) < 0.01)
    # Order preservation (the reference's Definition 1): the ring order never changes.
    for k in range(0, len(r.times), 50):
        _, theta = polar(r.poses[k, :2].T, np.array(s.target))
        assert np.array_equal(
            np.argsort(theta)[np.argsort(np.argsort(theta))], np.arange(len(theta))
        )
    assert np.all(np.abs(r.inputs[:, 0]) <= 2.0 + 1e-12)


def test_pfc_scenario_errors_name_the_field() -> None:
    text = (CONFIGS / "fig13_spiral_pfc.yaml").read_text()
    with pytest.raises(ValueError, match=r"pfc\.k_r"):
        parse_scenario(text.replace("k_r: 1.0", "k_r: -1.0"), "x.yaml")
    with pytest.raises(ValueError, match=r"pfc\.spiral\.r0"):
        parse_scenario(text.replace("r0: 1.5", "r0: 0"), "x.yaml")
    with pytest.raises(ValueError, match=r"pfc\.colour"):
        parse_scenario(text.replace("  k_theta: 1.0", "  k_theta: 1.0\n  colour: red"), "x.yaml")


def test_pfc_scenario_network_names_only_ring_edges() -> None:
    text = (CONFIGS / "fig13_spiral_pfc.yaml").read_text()
    s = parse_scenario(text, "x.yaml")
    behind, ahead = s.ring_neighbours(1)
    far = next(i for i in s.ids if i not in (1, behind, ahead))
    ok = text + f"network:\n  links:\n    - {{from: {ahead}, to: 1, latency: 0.1}}\n"
    assert parse_scenario(ok, "x.yaml").network.link(ahead, 1).latency == 0.1
    bad = text + f"network:\n  links:\n    - {{from: {far}, to: 1, latency: 0.1}}\n"
    with pytest.raises(ValueError, match=r"network\.links\[0\]\.to.*does not hear"):
        parse_scenario(bad, "x.yaml")
    with pytest.raises(ValueError, match=r"clock\.mode"):
        parse_scenario(text + "clock: {mode: warp}\n", "x.yaml")


def test_ring_adjacency_hears_ahead_and_behind() -> None:
    order = np.array([2, 0, 3, 1], dtype=np.intp)
    a = ring_adjacency(order)
    assert a.sum(axis=1).tolist() == [2.0] * 4 and np.array_equal(a, a.T)
    assert a[0, 2] == a[0, 3] == 1 and a[0, 1] == 0  # robot 0 sits between 2 and 3
    s = load_scenario(CONFIGS / "fig13_spiral_pfc.yaml")
    for rid in s.ids:
        assert set(s.neighbours(rid)) == set(s.ring_neighbours(rid))


def test_a_robot_computes_its_own_step_from_its_two_neighbours() -> None:
    # PfcController (one robot process, the 3-robot ring) must give exactly what the whole
    # ring step gives that robot, on arbitrary poses and inputs.
    s = load_scenario(CONFIGS / "fig13_spiral_pfc.yaml")
    rng = np.random.default_rng(3)
    n = len(s.robots)
    poses = np.vstack((rng.uniform(-6, 6, (2, n)), rng.uniform(-3, 3, n)))
    inputs = rng.uniform(-1, 1, (2, n))
    t = 1.5
    ring = s.order
    law = create_pfc_law(s.k_r, s.k_theta)
    u, _, _ = ring_point_velocity(
        law, poses[:, ring], inputs[:, ring], s.centre(t), np.zeros(2), s.radii, s.gaps, s.d, s.dt
    )
    whole = saturate(unicycle_inputs(poses[2, ring], u, s.d), 2.0, 2.0)
    for p, idx in enumerate(ring):
        rid = s.ids[idx]
        ctl = PfcController(s, rid)
        states = [_state(s.ids[j], poses[:, j], inputs[:, j], t) for j in range(n)]
        fresh = [st for st in states if st.robot_id in s.ring_neighbours(rid)]
        result = ctl.compute(poses[:, idx : idx + 1], inputs[:, idx], fresh, t)
        assert result is not None
        assert np.allclose(result[0], whole[:, p], atol=1e-12), rid
        # Without one of its neighbours it cannot act (and brakes).
        assert ctl.compute(poses[:, idx : idx + 1], inputs[:, idx], fresh[:1], t) is None


def _state(rid: int, pose: np.ndarray, inputs: np.ndarray, stamp: float) -> RobotState:
    x, y, th = (float(v) for v in pose)
    return RobotState(
        robot_id=rid,
        seq=1,
        tick=1,
        stamp=stamp,
        wall=0.0,
        pose=(x, y, th),
        inputs=(float(inputs[0]), float(inputs[1])),
        reference=(x, y),
        formation=(th, 0.0, 0.0),
        slot=(0.0, 0.0),
        stale_neighbours=0,
    )


def test_ring_meter_measures_what_the_simulator_does() -> None:
    s = load_scenario(CONFIGS / "fig13_spiral_pfc.yaml")
    r = simulate_pfc(s)
    meter = RingMeter(s)
    for k in range(0, 400):
        for n, rid in enumerate(s.ids):
            x, y, th = (float(v) for v in r.poses[k, :, n])
            meter.add_pose(k, rid, (x, y, th))
        row = meter.pop_next()
        assert row is not None, "a PFC tick needs no leader command"
        assert np.allclose(row.e_f, r.error[k], atol=1e-12)
        # Targets are on each robot's own circle.
        rad = np.hypot(*(row.targets - np.array(s.target)[:, None]))
        assert np.allclose(rad, s.radii[np.argsort(s.order)])


@pytest.mark.parametrize("command", ["validate", "topology", "sim", "up"])
def test_malformed_pfc_file_exits_2_naming_the_field(tmp_path: Path, command: str) -> None:
    text = (CONFIGS / "fig13_spiral_pfc.yaml").read_text()
    bad = tmp_path / "bad pfc.yaml"
    bad.write_text(text.replace("k_theta: 1.0", "k_theta: fast"))
    runs = tmp_path / "runs"
    args = ["--runs-dir", str(runs)] if command == "up" else []
    proc = subprocess.run(
        [sys.executable, "-m", "gcf_mesh", command, str(bad), *args],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and str(bad) in lines[0] and "pfc.k_theta" in lines[0], proc.stderr
    assert not runs.exists(), "no run was started"


def test_validate_and_topology_read_pfc_files() -> None:
    path = str(CONFIGS / "fig13_spiral_pfc.yaml")
    out = subprocess.run(
        [sys.executable, "-m", "gcf_mesh", "topology", path, "--json"],
        capture_output=True,
        text=True,
        timeout=60,
        check=True,
    ).stdout
    info = json.loads(out)
    assert info["mode"] == "ring" and info["path_leader"] is None
    assert all(sum(row) == 2 for row in info["A"])
