"""Feasibility: a scenario whose formation slots need more than their robots' limits is
refused before anything runs (or, with ``feasibility: warn``, runs with a warning); the
slot speed against the numpy virtual leader; ``generate`` makes feasible teams; a join
into a slot its robot cannot hold is refused."""

from __future__ import annotations

import copy
import dataclasses
import json
import math
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml

from gcf_mesh.core.control import virtual_leader
from gcf_mesh.core.feasibility import slot_demands, slot_speed, turn_rate_limit
from gcf_mesh.core.metrics import true_reference
from gcf_mesh.errors import ScenarioError
from gcf_mesh.generate import SLOT_SPEED_SHARE, TURN_RATE, generated_scenario, generated_yaml
from gcf_mesh.laws import load_scenario, parse_formation, parse_recorded, parse_scenario
from gcf_mesh.membership import MembershipError, plan_join
from gcf_mesh.scenario import CirclePath, path_motions, slot_shortfalls, switch_formation

CONFIGS = Path(__file__).resolve().parents[2] / "configs"


def run(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "gcf_mesh", *args], capture_output=True, text=True, timeout=120
    )


def old_fifty() -> dict[str, Any]:
    """The generated 50-robot team as ``generate`` made it before: its circle at 0.05 rad/s
    (the teams are the same but for the path)."""
    doc = yaml.safe_load(generated_yaml(50))
    doc["leader"]["path"] = {"type": "circle", "v": 1.0, "omega": 0.05}
    return doc


# Two robots: the path leader (limits 1 m/s, 1 rad/s) and one follower whose slot and
# limits each test sets.
PAIR: dict[str, Any] = {
    "name": "pair",
    "time": {"dt": 0.05, "duration": 5.0},
    "convergence": {"tolerance": 0.1},
    "d": 0.01,
    "robot_defaults": {"v_max": 2.0, "omega_max": 2.0},
    "robots": [
        {"id": 1, "pose": [0.0, 0.0, 0.0], "v_max": 1.0, "omega_max": 1.0},
        {"id": 2, "pose": [-1.0, 0.0, 0.0]},
    ],
    "groups": [
        {"name": "a", "leader": 1, "members": [1, 2], "formation": {"slots": {2: [-1.0, 0.0]}}}
    ],
    "leader": {"path": {"type": "line", "v": 1.0}},
    "controller": {"law": "gcf"},
}


def pair(slot: tuple[float, float], path: dict[str, Any], **follower: Any) -> str:
    doc = copy.deepcopy(PAIR)
    doc["groups"][0]["formation"] = {"slots": {2: list(slot)}}
    doc["leader"]["path"] = path
    doc["robots"][1].update(follower)
    return yaml.safe_dump(doc, sort_keys=False)


def refusal(text: str) -> ScenarioError:
    with pytest.raises(ScenarioError) as err:
        parse_scenario(text, "pair.yaml")
    return err.value


# --- The core -----------------------------------------------------------------------------


def test_slot_speed_is_the_virtual_leaders_speed() -> None:
    """The plain formula against the numpy virtual leader (Eq. 21) the tracking law and the
    meter use, over random slots, leader motions and axle offsets."""
    rng = np.random.default_rng(7)
    k = 500
    slots = rng.uniform(-60.0, 60.0, (k, 2))
    slots[:20] = rng.uniform(-0.02, 0.02, (20, 2))  # within 2 d of the origin too
    v = rng.uniform(-2.0, 2.0, k)
    w = rng.uniform(-0.5, 0.5, k)
    d = rng.uniform(0.0, 0.5, k)
    for i in range(k):
        ref = true_reference(
            np.array([[3.0], [-1.0], [0.7]]), np.array([[v[i]], [w[i]]]), slots[i : i + 1], d[i]
        )
        _, v_v, omega_v = virtual_leader(ref, d[i])
        assert slot_speed(tuple(slots[i]), v[i], w[i], d[i]) == pytest.approx(
            abs(v_v[0]), rel=1e-9, abs=1e-9
        )
        assert omega_v[0] == w[i]


def test_demands_straight_the_leaders_speed_and_turning_outer_slots_faster() -> None:
    slots = [(0.0, 0.0), (-3.0, 40.0), (-100.0, -500.0)]
    # Straight, every slot moves with the leader (2 m/s backwards too).
    assert slot_demands(slots, [(1.0, 0.0)], 0.01) == [(1.0, 0.0)] * 3
    assert slot_demands(slots, [(-2.0, 0.0)], 0.0) == [(2.0, 0.0)] * 3
    # Turning left, the slot on the right (y < 0) is the outer one; d = 0, x = 0: v + w |y|.
    (lead, _), (inner, _), (outer, turn) = slot_demands(
        [(0.0, 0.0), (0.0, 5.0), (0.0, -5.0)], [(1.0, 0.1)], 0.0
    )
    assert (lead, inner, outer, turn) == pytest.approx((1.0, 0.5, 1.5, 0.1))
    # The largest over several motions; no motion is a mistake.
    assert slot_demands([(0.0, -5.0)], [(1.0, 0.0), (1.0, 0.2)], 0.0) == [(2.0, 0.2)]
    with pytest.raises(ValueError):
        slot_demands(slots, [], 0.0)


def test_turn_rate_limit_is_where_the_slot_reaches_the_limit() -> None:
    rng = np.random.default_rng(3)
    for _ in range(300):
        slot = (float(rng.uniform(-50, 50)), float(rng.uniform(-50, 50)))
        v, d = float(rng.uniform(-1.5, 1.5)), float(rng.uniform(0, 0.3))
        v_max, sign = float(rng.uniform(abs(v), 3.0)), float(rng.choice([-1.0, 1.0]))
        w = turn_rate_limit(slot, v, v_max, d, sign)
        assert slot_speed(slot, v, sign * w * (1 - 1e-9), d) <= v_max * (1 + 1e-9)
        assert slot_speed(slot, v, sign * w * (1 + 1e-6), d) > v_max
    assert math.isnan(turn_rate_limit((0.0, -5.0), 2.0, 1.0, 0.0))  # too fast even straight
    assert turn_rate_limit((-0.005, 0.0), 1.0, 1.0, 0.01) == math.inf  # hardly off the origin


# --- The loader's policy ------------------------------------------------------------------


def test_the_generated_fifty_of_before_is_refused_up_front(tmp_path: Path) -> None:
    """The team `sweep --robots 50` ran before: refused by validate, naming the file, the
    robot, its slot's field, what it needs, the limit and what to change."""
    path = tmp_path / "fifty.yaml"
    path.write_text(yaml.safe_dump(old_fifty(), sort_keys=False))
    proc = run("validate", str(path))
    assert proc.returncode == 2 and proc.stdout == ""
    err = proc.stderr.strip()
    assert "\n" not in err and "Traceback" not in err, err
    assert err.startswith(f"gcf-mesh: error: {path}: groups[8].formation: robot 45's slot "), err
    assert "(-2.12, -22.1) m needs 2.11 m/s" in err, err
    assert "leader.path (circle, 1 m/s at 0.05 rad/s)" in err, err
    assert "its v_max is 2 m/s (robot_defaults.v_max)" in err, err
    assert "cannot converge" in err and "1 other robot too: 43 at 2.05 m/s" in err, err
    assert "leader.path.omega of at most 0.0451 rad/s" in err, err
    assert "`feasibility: warn`" in err, err
    # up refuses it before it creates or starts anything (shown on two robots, so that a
    # broken check costs a second's run, not a 50-robot mesh).
    slow = tmp_path / "slow.yaml"
    slow.write_text(pair((-1.0, 0.0), {"type": "line", "v": 1.0}, v_max=0.5))
    runs = tmp_path / "runs"
    proc = run("up", str(slow), "--headless", "--runs-dir", str(runs), "--clock", "lockstep")
    assert proc.returncode == 2, proc.stderr
    assert f"{slow}: groups[0].formation: robot 2's slot" in proc.stderr, proc.stderr
    assert not runs.exists()  # nothing was created, nothing started
    # The suggested turn rate is enough, and just above it is not.
    doc = old_fifty()
    doc["leader"]["path"]["omega"] = 0.0451
    parse_scenario(yaml.safe_dump(doc), "fifty.yaml")
    doc["leader"]["path"]["omega"] = 0.0452
    assert "robot 45" in str(refusal(yaml.safe_dump(doc)))


def test_feasibility_warn_runs_it_and_says_so(tmp_path: Path) -> None:
    """A researcher who means to saturate says so; validate and sim warn on stderr, and
    sim --json carries the warning (a feasible file's summary has no such key)."""
    doc = old_fifty()
    doc["feasibility"] = "warn"
    doc["time"]["duration"] = 1.0
    path = tmp_path / "warn.yaml"
    path.write_text(yaml.safe_dump(doc, sort_keys=False))
    proc = run("validate", str(path))
    assert proc.returncode == 0 and "ok" in proc.stdout, proc.stderr
    assert proc.stderr.startswith(f"gcf-mesh: warning: {path}: groups[8].formation: robot 45")
    assert "; feasibility: warn, so it runs saturated" in proc.stderr
    proc = run("sim", str(path), "--json")
    assert proc.returncode == 1  # it did not converge in 1 s (nor would it ever)
    summary = json.loads(proc.stdout)
    assert len(summary["warnings"]) == 1 and "robot 45" in summary["warnings"][0]
    assert "warnings" not in json.loads(
        run("sim", str(CONFIGS / "fig09_triangle.yaml"), "--json").stdout
    )
    doc["feasibility"] = "maybe"
    assert refusal(yaml.safe_dump(doc)).field == "feasibility"


def test_exactly_at_the_limit_passes_and_a_hair_above_does_not() -> None:
    slot, path = (-2.0, -6.0), {"type": "circle", "v": 1.0, "omega": 0.1}
    need = slot_speed(slot, 1.0, 0.1, 0.01)
    parse_scenario(pair(slot, path, v_max=need), "pair.yaml")
    # The limit as the virtual leader's own arithmetic gives it (an ulp apart, maybe).
    ref = true_reference(np.zeros((3, 1)), np.array([[1.0], [0.1]]), np.array([slot]), 0.01)
    for v_max in (abs(float(virtual_leader(ref, 0.01)[1][0])), math.nextafter(need, 0.0)):
        parse_scenario(pair(slot, path, v_max=v_max), "pair.yaml")
    err = refusal(pair(slot, path, v_max=need * (1 - 1e-6)))
    assert err.field == "groups[0].formation" and "robot 2's slot (-2, -6) m" in err.message
    assert "its v_max is" in err.message and "(robots[1].v_max)" in err.message
    # The same on a straight path: the leader's own speed, exactly.
    parse_scenario(pair(slot, {"type": "line", "v": 1.0}, v_max=1.0), "pair.yaml")


def test_straight_any_slot_needs_the_leaders_speed() -> None:
    far = (-100.0, 500.0)
    s = parse_formation(pair(far, {"type": "line", "v": 1.0}, v_max=1.0), "pair.yaml")
    assert slot_shortfalls(s) == []
    err = refusal(pair(far, {"type": "line", "v": 1.0}, v_max=0.99))
    assert "needs 1 m/s to be held on leader.path (line, 1 m/s)" in err.message, err.message


def test_a_follower_slower_than_the_leader_is_refused() -> None:
    err = refusal(pair((-1.0, 0.0), {"type": "line", "v": 1.0}, v_max=0.5))
    assert "needs 1 m/s" in err.message and "its v_max is 0.5 m/s" in err.message
    assert "a leader speed of at most 0.5 m/s" in err.message
    # A path faster than the leader itself: it drives within its limits, so do the slots.
    s = parse_formation(pair((-1.0, 0.0), {"type": "line", "v": 3.0}, v_max=1.0), "pair.yaml")
    assert path_motions(s) == [(1.0, 0.0)] and slot_shortfalls(s) == []


def test_a_turn_rate_beyond_omega_max_is_refused() -> None:
    err = refusal(pair((-1.0, 0.0), {"type": "circle", "v": 0.5, "omega": 0.2}, omega_max=0.1))
    assert "a turn rate of 0.2 rad/s" in err.message, err.message
    assert "its omega_max is 0.1 rad/s (robots[1].omega_max)" in err.message


def test_absurd_values() -> None:
    # No limit of 0: the bounds refuse it first.
    assert refusal(pair((-1.0, 0.0), {"type": "line", "v": 1.0}, v_max=0.0)).field == (
        "robots[1].v_max"
    )
    # A huge formation on a circle: thousands of m/s, refused; on a huge circle, fine.
    err = refusal(pair((0.0, -1e5), {"type": "circle", "v": 1.0, "omega": 0.1}))
    assert "needs 1e+04 m/s" in err.message, err.message
    parse_scenario(pair((0.0, -1e5), {"type": "circle", "v": 1.0, "omega": 1e-9}), "pair.yaml")
    # Everything at the bounds at once is a number, not an overflow.
    err = refusal(pair((5e5, -4e5), {"type": "circle", "v": -100.0, "omega": 100.0}))
    assert "robot 2" in err.message and "nan" not in err.message


def test_goal_and_waypoint_paths_are_judged_on_their_straight_legs() -> None:
    """Between its turns the leader drives straight at up to m + k D (within its v_max):
    that is the steady demand; the turns at the points are transients of the reference."""
    goal = {"type": "goal", "point": [30.0, 0.0], "m": 0.2, "k": 0.5}
    s = parse_formation(pair((-1.0, -10.0), goal, v_max=1.0), "pair.yaml")
    assert path_motions(s) == [(1.0, 0.0)]  # 0.2 + 0.5 x 30 = 15.2 m/s, within the leader's 1
    err = refusal(pair((-1.0, -10.0), goal, v_max=0.8))
    assert "(goal, driving straight at up to 1 m/s)" in err.message, err.message
    loop = {
        "type": "waypoints",
        "points": [[1.0, 0.0], [1.0, 1.0]],
        "m": 0.1,
        "k": 0.2,
        "loop": True,
    }
    s = parse_formation(pair((-1.0, 0.0), loop, v_max=2.0), "pair.yaml")
    assert path_motions(s) == [(pytest.approx(0.3), 0.0)]  # the longest leg is 1 m


def test_a_scheduled_switch_into_a_formation_it_cannot_hold_is_refused() -> None:
    doc = yaml.safe_load((CONFIGS / "switch_wedge_column.yaml").read_text())
    doc["leader"]["path"] = {"type": "circle", "v": 1.0, "omega": 0.1}
    doc["schedule"] = [
        {"t": 5.0, "group": "leaders", "formation": {"shape": "line", "spacing": 9.0}}
    ]
    err = refusal(yaml.safe_dump(doc))
    assert err.field == "schedule[0].formation" and "m/s" in err.message, err
    # Asked for live (`gcf-mesh formation`): the same check, the request named.
    base = parse_formation(yaml.safe_dump({**doc, "schedule": []}), "x.yaml")
    with pytest.raises(ScenarioError) as live:
        switch_formation(base, "leaders", {"shape": "line", "spacing": 9.0}, "request")
    assert live.value.field == "request" and "cannot converge" in live.value.message
    doc["feasibility"] = "warn"
    s = parse_scenario(yaml.safe_dump(doc), "x.yaml")
    assert len(s.warnings) == 1 and s.warnings[0].startswith("schedule[0].formation: robot")


def test_a_recording_of_an_infeasible_team_still_analyzes() -> None:
    """A run recorded before the check (or under warn) is read with feasibility: warn, its
    text as it was."""
    text = yaml.safe_dump(old_fifty(), sort_keys=False)
    s = parse_recorded(text, "old.mcap:scenario.yaml")
    assert s.text == text and len(s.warnings) == 1 and "robot 45" in s.warnings[0]


def test_a_ring_whose_target_outruns_its_robots_is_refused() -> None:
    doc = yaml.safe_load((CONFIGS / "fig13_spiral_pfc.yaml").read_text())
    doc["pfc"]["target_velocity"] = [2.0, 1.0]
    err = refusal(yaml.safe_dump(doc))
    assert err.field == "pfc.target_velocity" and "2.24 m/s" in err.message, err.message
    doc["feasibility"] = "warn"
    assert len(parse_scenario(yaml.safe_dump(doc), "x.yaml").warnings) == 1


# --- What ships, and what generate makes --------------------------------------------------


@pytest.mark.parametrize("path", sorted(CONFIGS.glob("*.yaml")), ids=lambda p: p.name)
def test_every_shipped_config_is_feasible(path: Path) -> None:
    spec = load_scenario(path)
    assert spec.feasibility == "error" and spec.warnings == ()


@pytest.mark.parametrize("n", [1, 2, 10, 20, 22, 23, 50, 100, 333, 1000])
def test_generated_teams_are_feasible_at_every_size(n: int) -> None:
    s = generated_scenario(n)  # error mode: it would raise otherwise
    assert isinstance(s.path, CirclePath) and s.path.v == 1.0
    lead = s.path_leader
    demands = slot_demands([s.slots[r.id] for r in s.robots], path_motions(s), s.d)
    for r, (speed, _) in zip(s.robots, demands, strict=True):
        if r.id != lead:
            assert speed <= SLOT_SPEED_SHARE * r.v_max * (1 + 1e-12), (n, r.id, speed)
    # The sizes the benchmarks and the README's studies use keep their path where they could.
    assert (s.path.omega == TURN_RATE) is (n <= 22)


# --- Joining a running mesh ---------------------------------------------------------------


def test_a_join_into_a_slot_its_robot_cannot_hold_is_refused() -> None:
    s = parse_formation((CONFIGS / "fig12_grouped.yaml").read_text(), "fig12")  # 0.1 rad/s
    with pytest.raises(MembershipError) as err:
        plan_join(s, group="b", slot=(0.0, -30.0))
    text = str(err.value)
    assert text.startswith("robot 10 cannot join group b: robot 10's slot (0, -30) m"), text
    assert "needs 4 m/s" in text and "its v_max is 2 m/s" in text, text
    assert "(--slot)" in text and "a robot of at least v_max 4 m/s" in text, text
    # A robot asking for a low limit is refused too; a near slot, or a warn run, admits it.
    with pytest.raises(MembershipError, match=r"its v_max is 0\.5 m/s"):
        plan_join(s, v_max=0.5)
    assert plan_join(s, group="b", slot=(-2.0, -5.0)).robot_id == 10
    warn = parse_formation(
        (CONFIGS / "fig12_grouped.yaml").read_text() + "\nfeasibility: warn\n", "fig12"
    )
    assert plan_join(warn, group="b", slot=(0.0, -30.0)).robot_id == 10
    # A member already short (as a failover may leave one) does not lock joins out.
    slow = dataclasses.replace(
        s, robots=tuple(dataclasses.replace(r, v_max=0.5) if r.id == 9 else r for r in s.robots)
    )
    assert [f.robot for f in slot_shortfalls(slow)] == [9]
    assert plan_join(slow, group="b", slot=(-2.0, -5.0)).robot_id == 10
