"""Formation switching (issue 13, item 2): the scenario's ``schedule``, how a switch
re-assigns slots, the formation in force at each tick, the simulator's re-forming figures,
a switch and a join composing in the supervisor's membership, and a lockstep robot that
applies the schedule without numpy."""

from __future__ import annotations

import copy
import dataclasses
import itertools
import json
import math
import random
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from scipy.optimize import linear_sum_assignment

from gcf_mesh.cli import app
from gcf_mesh.core.metrics import convergence_time, reform_time
from gcf_mesh.errors import ScenarioError
from gcf_mesh.laws import law_of, load_scenario, parse_scenario, with_options
from gcf_mesh.membership import decode_members, encode_members, plan_join
from gcf_mesh.messages import JoinRequest
from gcf_mesh.nodes.runtime import StopFlag, roster_lead
from gcf_mesh.nodes.supervisor import Supervisor
from gcf_mesh.scenario import (
    LEADERS,
    ClockSpec,
    Scenario,
    formations_in_force,
    moved_by,
    switch_formation,
)
from gcf_mesh.transport import MemoryBus, MemoryTransport

CONFIGS = Path(__file__).resolve().parents[2] / "configs"
SHIPPED = CONFIGS / "switch_wedge_column.yaml"


def _data() -> dict[str, Any]:
    data = yaml.safe_load(SHIPPED.read_text())
    assert isinstance(data, dict)
    return data


def _with_schedule(schedule: Any) -> str:
    data = _data()
    data["schedule"] = schedule
    return yaml.safe_dump(data, sort_keys=False)


def _formation(s: Any) -> Scenario:
    assert isinstance(s, Scenario)
    return s


# --- Parsing and validation ----------------------------------------------------------------


def test_the_shipped_schedule_switches_at_15_and_30_s() -> None:
    s = _formation(load_scenario(SHIPPED))
    assert [(sw.tick, sw.group) for sw in s.schedule] == [
        (300, "a"),
        (300, "b"),
        (300, "c"),
        (300, LEADERS),
        (600, "a"),
        (600, "b"),
        (600, "c"),
        (600, LEADERS),
    ]
    phases = formations_in_force(s)
    assert [k for k, _ in phases] == [0, 300, 600]
    column = phases[1][1]
    # One file behind the path leader, 1.5 m apart.
    assert sorted(column.slots.values()) == sorted((-1.5 * n, 0.0) for n in range(9))
    assert [g.shape for g in column.groups] == ["column"] * 3
    # Back to the wedges and the leaders abreast: the file's own slots.
    for rid in s.ids:
        assert phases[2][1].slots[rid] == pytest.approx(s.slots[rid], abs=1e-12)


def test_t_is_rounded_to_the_tick_at_or_after_it() -> None:
    f = {"shape": "column", "spacing": 1.5}
    s = _formation(
        parse_scenario(
            _with_schedule(
                [
                    {"t": 1.0, "group": "a", "formation": f},
                    {"t": 1.01, "group": "b", "formation": f},
                    {"t": 45.0, "group": "c", "formation": f},
                ]
            )
        )
    )
    assert [sw.tick for sw in s.schedule] == [20, 21, 900]


def test_a_scenario_without_a_schedule_has_one_formation() -> None:
    s = _formation(load_scenario(CONFIGS / "fig12_grouped.yaml"))
    assert s.schedule == ()
    assert formations_in_force(s) == [(0, s)]


GOOD = {"shape": "column", "spacing": 1.5}

BAD_SCHEDULES: list[tuple[str, Any, str, str]] = [
    ("not a list", {"t": 1.0, "group": "a", "formation": GOOD}, "schedule", "expected a list"),
    ("too many", [{"t": 1.0 + n, "group": "a", "formation": GOOD} for n in range(101)],
     "schedule", "at most 100 entries"),
    ("entry not a mapping", [3], "schedule[0]", "expected a mapping"),
    ("unknown group", [{"t": 1.0, "group": "z", "formation": GOOD}], "schedule[0].group",
     "expected a group (a, b, c) or 'leaders'"),
    ("group not a string", [{"t": 1.0, "group": 1, "formation": GOOD}], "schedule[0].group",
     "expected a string"),
    ("t beyond the duration", [{"t": 45.5, "group": "a", "formation": GOOD}], "schedule[0].t",
     "<= 45"),
    ("negative t", [{"t": -1.0, "group": "a", "formation": GOOD}], "schedule[0].t", "> 0"),
    ("t zero", [{"t": 0, "group": "a", "formation": GOOD}], "schedule[0].t", "> 0"),
    ("t not a number", [{"t": "soon", "group": "a", "formation": GOOD}], "schedule[0].t",
     "number"),
    ("t missing", [{"group": "a", "formation": GOOD}], "schedule[0].t", "is required"),
    ("formation missing", [{"t": 1.0, "group": "a"}], "schedule[0].formation", "is required"),
    ("unknown shape", [{"t": 1.0, "group": "a", "formation": {"shape": "blob", "spacing": 1}}],
     "schedule[0].formation.shape", "expected one of"),
    ("no spacing", [{"t": 1.0, "group": "a", "formation": {"shape": "wedge"}}],
     "schedule[0].formation.spacing", "is required"),
    ("negative spacing",
     [{"t": 1.0, "group": "a", "formation": {"shape": "wedge", "spacing": -1}}],
     "schedule[0].formation.spacing", "> 0"),
    ("formation not a mapping", [{"t": 1.0, "group": "a", "formation": "wedge"}],
     "schedule[0].formation", "expected a mapping"),
    ("slot of a robot not in the group",
     [{"t": 1.0, "group": "a", "formation": {"slots": {4: [-1, 0], 5: [-2, 0], 6: [-3, 0]}}}],
     "schedule[0].formation.slots.6", "expected a follower id of this group"),
    ("a follower left without a slot",
     [{"t": 1.0, "group": "a", "formation": {"slots": {4: [-1, 0]}}}],
     "schedule[0].formation", "robot 5 has no slot"),
    ("unknown key in an entry", [{"t": 1.0, "group": "a", "formation": GOOD, "x": 1}],
     "schedule[0].x", "unknown key"),
    ("unknown key in a formation",
     [{"t": 1.0, "group": "a", "formation": {**GOOD, "spaceing": 2}}],
     "schedule[0].formation.spaceing", "unknown key"),
    ("out of time order",
     [{"t": 5.0, "group": "a", "formation": GOOD}, {"t": 2.0, "group": "b", "formation": GOOD}],
     "schedule[1].t", "time order"),
    ("a group twice at one tick",
     [{"t": 5.0, "group": "a", "formation": GOOD}, {"t": 5.0, "group": "a", "formation": GOOD}],
     "schedule[1].t", "already switches at tick 100"),
    ("a second entry is checked on the first's formation",
     [{"t": 5.0, "group": "a", "formation": GOOD},
      {"t": 6.0, "group": "a", "formation": {"shape": "wedge", "spacing": 1e9}}],
     "schedule[1].formation.spacing", "<="),
]  # fmt: skip


@pytest.mark.parametrize(
    ("schedule", "field", "words"),
    [c[1:] for c in BAD_SCHEDULES],
    ids=[c[0] for c in BAD_SCHEDULES],
)
def test_a_malformed_schedule_names_file_field_and_expectation(
    schedule: Any, field: str, words: str
) -> None:
    with pytest.raises(ScenarioError) as info:
        parse_scenario(_with_schedule(schedule), "bad.yaml")
    err = info.value
    assert err.source == "bad.yaml"
    assert err.field == field, err
    assert words in err.message, err


def test_leaders_needs_two_groups_and_is_not_a_group_name() -> None:
    data = _data()
    data["groups"] = [{"name": "a", "leader": 1, "members": list(range(1, 10)),
                       "formation": {"shape": "wedge", "spacing": 1.5}}]  # fmt: skip
    del data["leaders_formation"]
    data["schedule"] = [{"t": 1.0, "group": LEADERS, "formation": GOOD}]
    with pytest.raises(ScenarioError, match="needs at least two groups") as info:
        parse_scenario(yaml.safe_dump(data), "bad.yaml")
    assert info.value.field == "schedule[0].formation"
    data = _data()
    data["groups"][1]["name"] = LEADERS
    data["schedule"] = [{"t": 1.0, "group": LEADERS, "formation": GOOD}]
    with pytest.raises(ScenarioError, match="rename the group") as info:
        parse_scenario(yaml.safe_dump(data), "bad.yaml")
    assert info.value.field == "schedule[0].group"


def test_a_bad_schedule_exits_2_with_one_line_and_starts_nothing(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text(_with_schedule([{"t": 99.0, "group": "a", "formation": GOOD}]))
    runs = tmp_path / "runs"
    for argv in (["validate", str(bad)], ["up", str(bad), "--headless", "--runs-dir", str(runs)]):
        with pytest.raises(SystemExit) as info:
            app(argv, prog_name="gcf-mesh")
        out = capsys.readouterr()
        assert info.value.code == 2
        lines = out.err.strip().splitlines()
        assert len(lines) == 1, out.err
        assert str(bad) in lines[0] and "schedule[0].t" in lines[0]
    assert not runs.exists()  # up created nothing, so started nothing


# --- The switch itself ----------------------------------------------------------------------


def _travel(before: Scenario, after: Scenario, robots: list[int], anchor: int) -> float:
    ax, ay = before.slots[anchor]
    bx, by = after.slots[anchor]
    return sum(
        (after.slots[r][0] - bx - before.slots[r][0] + ax) ** 2
        + (after.slots[r][1] - by - before.slots[r][1] + ay) ** 2
        for r in robots
    )


@pytest.mark.parametrize("shape", ["wedge", "column", "line", "triangle", "double_row"])
def test_a_switch_assigns_the_least_travel_scipy_and_brute_force_agree(shape: str) -> None:
    rng = random.Random(hash(shape) % 1000)
    base = _formation(load_scenario(CONFIGS / "grouped20.yaml"))
    g = base.groups[1]
    followers = [m for m in g.members if m != g.leader]
    for _ in range(20):
        # Followers somewhere near their group (as a join or an earlier switch leaves them).
        lx, ly = base.slots[g.leader]
        slots = dict(base.slots)
        for r in followers:
            slots[r] = (lx + rng.uniform(-4, 4), ly + rng.uniform(-4, 4))
        s = dataclasses.replace(base, slots=slots)
        after = switch_formation(s, g.name, {"shape": shape, "spacing": 1.2})
        got = _travel(s, after, followers, g.leader)
        # The numpy/scipy reference on the same cost, and every permutation.
        from gcf_mesh.core.formations import shape_slots

        target = shape_slots(shape, len(followers), 1.2)
        old = np.array([(slots[r][0] - lx, slots[r][1] - ly) for r in followers])
        cost = ((old[:, None, :] - target[None, :, :]) ** 2).sum(axis=2)
        rows, cols = linear_sum_assignment(cost)
        assert got == pytest.approx(float(cost[rows, cols].sum()), abs=1e-12)
        brute = min(
            sum(cost[i, p[i]] for i in range(len(followers)))
            for p in itertools.permutations(range(len(followers)))
        )
        assert got == pytest.approx(brute, abs=1e-12)
        assert sorted(
            (round(after.slots[r][0] - lx, 9), round(after.slots[r][1] - ly, 9)) for r in followers
        ) == sorted((round(x, 9), round(y, 9)) for x, y in target.tolist())
        assert after.slots[g.leader] == s.slots[g.leader]


def test_assign_fixed_keeps_the_listed_order_and_explicit_slots_are_taken_as_given() -> None:
    s = _formation(load_scenario(SHIPPED))
    fixed = switch_formation(s, "b", {"shape": "column", "spacing": 2.0, "members": [7, 6],
                                      "assign": "fixed"})  # fmt: skip
    lx, ly = s.slots[2]
    assert fixed.slots[7] == pytest.approx((lx - 2.0, ly))
    assert fixed.slots[6] == pytest.approx((lx - 4.0, ly))
    given = switch_formation(s, "b", {"slots": {6: [-1.0, 2.0], 7: [-1.0, -2.0]}})
    assert given.slots[6] == pytest.approx((lx - 1.0, ly + 2.0))
    assert given.group_of(6).shape is None and given.group_of(6).spacing == 1.5
    assert moved_by(s, given) == (6, 7)


def test_the_leaders_switch_moves_each_group_with_its_leader() -> None:
    s = _formation(load_scenario(SHIPPED))
    after = switch_formation(s, LEADERS, {"shape": "column", "spacing": 4.5})
    for g in s.groups:
        dx = after.slots[g.leader][0] - s.slots[g.leader][0]
        dy = after.slots[g.leader][1] - s.slots[g.leader][1]
        for m in g.members:
            assert after.slots[m] == pytest.approx((s.slots[m][0] + dx, s.slots[m][1] + dy))
    assert after.slots[1] == (0.0, 0.0)
    assert set(moved_by(s, after)) == {2, 3, 6, 7, 8, 9}
    # The topology (Eq. 15) follows from the groups, which a switch keeps.
    assert np.array_equal(after.adjacency, s.adjacency)


def test_a_switched_membership_survives_the_roster_explicit_topology_too() -> None:
    s = _formation(load_scenario(SHIPPED))
    column = formations_in_force(s)[1][1]
    back = decode_members(s, encode_members(column))
    assert back.slots == column.slots and back.groups == column.groups
    fig8 = _formation(load_scenario(CONFIGS / "fig08_triangle_column.yaml"))
    moved = switch_formation(fig8, "all", {"shape": "wedge", "spacing": 1.5})
    back8 = decode_members(fig8, encode_members(moved))
    assert back8.slots == moved.slots
    assert np.array_equal(back8.adjacency, fig8.adjacency)


def test_a_join_after_a_switch_is_planned_into_the_switched_formation() -> None:
    column = formations_in_force(_formation(load_scenario(SHIPPED)))[1][1]
    plan = plan_join(column, group="c")
    new = plan.scenario
    assert new.group_of(plan.robot_id).shape == "column"
    lx, ly = new.slots[3]
    # Group c is a column of three followers now, the newcomer among them.
    assert sorted(
        (round(new.slots[m][0] - lx, 9), round(new.slots[m][1] - ly, 9))
        for m in new.group_of(3).members
        if m != 3
    ) == [(-4.5, 0.0), (-3.0, 0.0), (-1.5, 0.0)]


# --- Measuring the re-forming ----------------------------------------------------------------


def test_reform_time_is_convergence_within_the_window() -> None:
    times = np.arange(10) * 0.5
    e = np.array([[0.0, 0.5, 0.5, 0.05, 0.5, 0.05, 0.05, 0.5, 0.5, 0.5]]).T
    assert reform_time(times, e, 0.1, 1, 7) == pytest.approx(2.0)  # inside from sample 5
    assert reform_time(times, e, 0.1, 1, 10) is None  # out again by the end
    assert reform_time(times, e[:, :0], 0.1, 1, 7) == 0.0  # nothing moved
    assert reform_time(times, e, 0.1, 3, 5) is None
    assert reform_time(times, e, 0.1, 0, None) == convergence_time(times, e, 0.1)


def test_a_switch_whose_own_tick_was_not_measured_re_forms_from_its_tick() -> None:
    """The supervisor's live measure skips a tick whose last pose came too late, and the
    replay of its recording (analyze) skips it too: when that is the switch's own tick, the
    re-forming still counts from the switch (as live does), not from the next sample."""
    from gcf_mesh.laws.slots import switch_report

    dt = 0.05
    ticks = [k for k in range(20) if k != 10]  # tick 10, the switch's, skipped
    e_f = np.array([[0.5 if k < 14 else 0.01] for k in ticks])
    switch = {"tick": 10, "group": "b", "formation": {}, "robots": [6], "source": "request"}
    [report] = switch_report([switch], ticks, e_f, [6], 0.1, dt)
    assert report["reform_time"] == pytest.approx(4 * dt)  # ticks 10 -> 14, as live counts


def test_sim_of_the_shipped_config_forms_again_after_each_switch() -> None:
    s = load_scenario(SHIPPED)
    run = law_of(s).simulate(s)
    summary = run.summary()
    switches = summary["switches"]
    assert [(sw["t"], sw["group"]) for sw in switches][::4] == [(15.0, "a"), (30.0, "a")]
    for sw in switches:
        assert sw["reformed"], sw
        assert 0.0 < sw["reform_time"] < 15.0  # before the next switch, or the end
        # It was a real switch: the robots it moved were out of the tolerance at its tick.
        cols = [run.measured.index(r) for r in sw["robots"]]
        assert np.abs(run.error[sw["tick"], cols]).max() > s.tolerance
    # The README's figures: the slowest re-forming after each switch.
    assert max(sw["reform_time"] for sw in switches[:4]) == pytest.approx(8.5)
    assert max(sw["reform_time"] for sw in switches[4:]) == pytest.approx(12.2)
    assert summary["converged"] and summary["convergence_time"] == pytest.approx(42.2)


@pytest.mark.parametrize("law", ["kanayama", "lpsi"])
def test_every_formation_law_simulates_the_schedule(law: str) -> None:
    s = with_options(load_scenario(SHIPPED), law=law)
    run = law_of(s).simulate(s)
    assert [sw["tick"] for sw in run.summary()["switches"]] == [300] * 4 + [600] * 4
    # The slots in force change at 300: the error jumps there (a tick moves a robot
    # centimetres).
    assert np.abs(run.error[300] - run.error[299]).max() > 1.0
    assert np.abs(run.error[299] - run.error[298]).max() < 0.2


def test_without_a_schedule_sim_is_as_before() -> None:
    s = load_scenario(CONFIGS / "fig12_grouped.yaml")
    summary = law_of(s).simulate(s).summary()
    assert "switches" not in summary


# --- The supervisor: a scheduled switch and a join compose -----------------------------------


def test_the_supervisor_puts_the_switch_in_the_roster_at_its_tick_and_a_join_keeps_it() -> None:
    s = load_scenario(SHIPPED)
    s = dataclasses.replace(s, clock=ClockSpec(mode="realtime", time_scale=1.0))
    lines: list[dict[str, Any]] = []
    sup = Supervisor(s, MemoryTransport(MemoryBus()), "sw", StopFlag(install=False), lines.append)
    now = {"tick": 0}
    sup.members.tick_now = lambda: now["tick"]
    sup.members.start(time.time())
    sup.members.tick(set())
    assert sup.members.version == 0  # 15 s away: not decided yet
    now["tick"] = 300 - 2 * roster_lead(s)
    sup.members.tick(set())
    assert sup.members.version == 4 and sup.members.effective_tick == 300
    column = formations_in_force(_formation(s))[1][1]
    assert _formation(sup.members.current).slots == column.slots
    switched = [e for e in lines if e.get("event") == "formation_switched"]
    assert [(e["group"], e["tick"]) for e in switched] == [
        ("a", 300), ("b", 300), ("c", 300), ("leaders", 300)
    ]  # fmt: skip
    # A join decided now is planned from the switched membership: the column stays.
    msg = JoinRequest(nonce="n1", wall=time.time(), started=time.time(), want={"group": "c"})
    sup.members.join(msg, time.time())
    sup.members.tick({f"robot/{sup.members.replies['n1']}"})  # it shows up: planned in
    joined = _formation(sup.members.current)
    assert len(joined.ids) == 10
    rid = joined.ids[-1]
    assert joined.group_of(rid).shape == "column"
    for r in column.ids:
        if r not in joined.group_of(3).members:
            assert joined.slots[r] == column.slots[r]
    assert sup.members.effective_tick == 300  # the join waits for nothing later
    # The meter measures the column from tick 300 on.
    assert [t for t, _ in sup.meter._changes][:4] == [300, 300, 300, 300]


def test_a_lockstep_supervisor_measures_the_schedule_from_its_ticks() -> None:
    s = load_scenario(SHIPPED)
    s = dataclasses.replace(s, clock=ClockSpec(mode="lockstep", time_scale=1.0))
    sup = Supervisor(s, MemoryTransport(MemoryBus()), "sw", StopFlag(install=False), print)
    assert [t for t, _ in sup.meter._changes] == [300] * 4 + [600] * 4
    assert sup.members.version == 0
    assert sup.members.switch("a", GOOD, "request") == (
        "formations switch on demand in realtime runs only (lockstep: schedule:)"
    )


# --- A lockstep robot applies the schedule without numpy -------------------------------------

LOCKSTEP_SCRIPT = """
import json, sys, time
import gcf_mesh.nodes.robot
from gcf_mesh.messages import PlantPose
from gcf_mesh.nodes.cli_args import scenario_or_exit
from gcf_mesh.nodes.robot import RobotNode
from gcf_mesh.nodes.runtime import StopFlag
from gcf_mesh.transport import MemoryBus, MemoryTransport

job = json.load(sys.stdin)
s = scenario_or_exit(job["config"])
bus = MemoryBus()
slots = {}
for rid in s.ids:
    node = RobotNode(s, rid, MemoryTransport(bus), "nonumpy", StopFlag())
    before = node.slot
    for k in (299, 300):
        node.tick = k
        node.pose = PlantPose(rid, k + 1, k, k * s.dt, time.time(), s.robots[s.index(rid)].pose)
        node._lockstep_tick()
    slots[rid] = [list(before), list(node.slot)]
print(json.dumps({"slots": slots, "heavy": [m for m in job["heavy"] if m in sys.modules]}))
"""


def test_a_lockstep_robot_switches_at_the_tick_without_numpy(tmp_path: Path) -> None:
    path = tmp_path / "switch.yaml"
    s = with_options(load_scenario(SHIPPED), clock="lockstep")
    path.write_text(s.text)
    job = {"config": str(path), "heavy": ["numpy", "scipy", "networkx", "matplotlib"]}
    out = subprocess.run(
        [sys.executable, "-c", LOCKSTEP_SCRIPT],
        input=json.dumps(job),
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert out.returncode == 0, out.stderr
    result = json.loads(out.stdout.splitlines()[-1])
    assert result["heavy"] == []
    column = formations_in_force(_formation(load_scenario(path)))[1][1]
    base = _formation(load_scenario(path))
    for rid, (before, after) in result["slots"].items():
        assert tuple(before) == pytest.approx(base.slots[int(rid)])
        assert tuple(after) == pytest.approx(column.slots[int(rid)])


def test_copy_of_base_data_is_untouched() -> None:
    # _with_schedule works on a fresh copy of the shipped file each time.
    a = _data()
    b = copy.deepcopy(a)
    _with_schedule([])
    assert a == b and math.isfinite(a["time"]["duration"])


# --- On demand: gcf-mesh formation's requests at the supervisor -----------------------------


def _live_supervisor() -> tuple[Supervisor, list[dict[str, Any]]]:
    s = load_scenario(CONFIGS / "fig12_grouped.yaml")
    s = dataclasses.replace(s, clock=ClockSpec(mode="realtime", time_scale=1.0))
    lines: list[dict[str, Any]] = []
    sup = Supervisor(s, MemoryTransport(MemoryBus()), "od", StopFlag(install=False), lines.append)
    sup.members.tick_now = lambda: 100
    sup.members.start(time.time())
    return sup, lines


def _ask_switch(sup: Supervisor, nonce: str, group: str, formation: dict[str, object]) -> None:
    from gcf_mesh import keys
    from gcf_mesh.messages import FormationRequest

    msg = FormationRequest(nonce=nonce, wall=time.time(), group=group, formation=formation)
    sup._handle(keys.formation("od", nonce), msg, time.time())


def test_a_formation_request_is_checked_applied_and_answered_once(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    from gcf_mesh.nodes import members as members_mod

    monkeypatch.setattr(members_mod, "FORMATION_BURST", 100.0)  # not the rate limit's test
    sup, lines = _live_supervisor()
    answers: list[Any] = []
    from gcf_mesh import keys
    from gcf_mesh.messages import FormationAnswer, decode

    sup.t.subscribe(
        "gcf/od/formation-answer/*", lambda k, p: answers.append(decode(p, FormationAnswer))
    )
    _ask_switch(sup, "ok1", "b", {"shape": "column"})  # spacing: the group's own
    assert answers[-1].accepted and answers[-1].tick == 100 + roster_lead(sup.s)
    assert _formation(sup.members.current).group_of(6).shape == "column"
    version = sup.members.version
    _ask_switch(sup, "ok1", "b", {"shape": "column"})  # a repeat at once: not answered again
    assert len(answers) == 1
    sup.members.answered_at["ok1"] -= 1.0
    _ask_switch(sup, "ok1", "b", {"shape": "column"})  # a repeat: the same answer, no change
    assert answers[-1] == dataclasses.replace(answers[-2], wall=answers[-1].wall)
    assert answers[-1].tick == answers[-2].tick and sup.members.version == version
    bad: list[tuple[str, str, dict[str, object], str]] = [
        ("bad1", "zz", {"shape": "wedge", "spacing": 1.0}, "no group 'zz'"),
        ("bad2", "a", {"shape": "blob", "spacing": 1.0}, "expected one of"),
        ("bad3", LEADERS, {"shape": "line"}, "request.spacing: is required"),
    ]
    for nonce, group, formation, words in bad:
        _ask_switch(sup, nonce, group, formation)
        assert not answers[-1].accepted and words in answers[-1].reason, answers[-1]
        assert "fig12" not in answers[-1].reason  # the supervisor's file is not the asker's
    assert sup.members.formations_refused == 3 and sup.members.version == version
    # A request whose key is not its nonce's is malformed, not answered.
    from gcf_mesh.messages import FormationRequest

    forged = FormationRequest(nonce="x1", wall=time.time(), group="a", formation={})
    before = len(answers)
    sup._handle(keys.formation("od", "x2"), forged, time.time())
    assert len(answers) == before and sup.counters.malformed == 1
    assert [e["event"] for e in lines if "switch" in e.get("event", "")] == [
        "formation_switched",
        "switch_refused",
        "switch_refused",
        "switch_refused",
    ]


def test_formation_requests_are_rate_limited(monkeypatch: pytest.MonkeyPatch) -> None:
    from gcf_mesh.nodes import members as members_mod

    monkeypatch.setattr(members_mod, "FORMATION_RATE", 0.0)
    sup, _ = _live_supervisor()
    for n in range(10):
        _ask_switch(sup, f"n{n}", "a", {"shape": "line", "spacing": 1.0 + n / 10})
    assert len(sup.members.answers) == int(members_mod.FORMATION_BURST)
    assert sup.members.formations_rate_limited == 10 - int(members_mod.FORMATION_BURST)


def test_only_operators_may_put_formation_requests() -> None:
    from gcf_mesh.security import access_control

    acl = access_control("r", ["robot-3", "operator-ann"], ["gcf-mesh"])["access_control"]
    rules = {r["id"]: r for r in acl["rules"]}
    policies = {p["id"]: p["rules"] for p in acl["policies"]}
    assert policies["operator-ann"] == ["operator-ann-formation", "robots-read", "robots-receive"]
    assert rules["operator-ann-formation"]["key_exprs"] == ["gcf/r/formation/*"]
    assert rules["operator-ann-formation"]["messages"] == ["put"]
    robot_keys = [k for rid in policies["robot-3"] for k in rules[rid].get("key_exprs", [])]
    assert not any("formation" in k for k in robot_keys)
    with pytest.raises(ValueError, match="robot-N or operator-NAME"):
        access_control("r", ["ann"], [])


def test_a_users_file_may_name_operators(tmp_path: Path) -> None:
    from gcf_mesh.security import read_users

    users = tmp_path / "users.txt"
    users.write_text("robot-2:a\noperator-ann:b\n")
    assert read_users(users) == {"robot-2": "a", "operator-ann": "b"}
    users.write_text("admin:c\n")
    with pytest.raises(ValueError, match="line 1: user 'admin' is not named"):
        read_users(users)


# --- What a user sees ------------------------------------------------------------------------


def test_validate_lists_the_schedule(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as info:
        app(["validate", str(SHIPPED)], prog_name="gcf-mesh")
    assert info.value.code == 0
    out = capsys.readouterr().out.splitlines()
    assert out[-1] == "schedule: 8 formation switch(es) at t = 15.00, 30.00 s"


def test_sim_prints_the_switch_table_and_marks_the_plot(tmp_path: Path) -> None:
    png = tmp_path / "switch.png"
    proc = subprocess.run(
        [sys.executable, "-m", "gcf_mesh", "sim", str(SHIPPED), "--plot", str(png)],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert proc.returncode == 0, proc.stderr
    lines = proc.stdout.splitlines()
    head = next(n for n, line in enumerate(lines) if "re-formed in" in line)
    table = [line.split() for line in lines[head + 1 : head + 9]]
    assert table[0] == ["15.00", "s", "a", "column", "1.5", "m", "schedule", "3.15", "s"]
    assert table[7] == ["30.00", "s", "leaders", "line", "4", "m", "schedule", "12.20", "s"]
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    as_json = subprocess.run(
        [sys.executable, "-m", "gcf_mesh", "sim", str(SHIPPED), "--json"],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    switches = json.loads(as_json.stdout)["switches"]
    assert [(s["t"], s["group"], s["reform_time"]) for s in switches][3::4] == [
        (15.0, "leaders", 8.5),
        (30.0, "leaders", 12.2),
    ]
