"""Path-leader failover (issue 13, item 1) without processes: the rule, the re-plan, the
path state on the wire and in the roster, the successor's path law, the supervisor's
events and figures. The drills with real processes are in
``tests/integration/test_failover.py``."""

from __future__ import annotations

import dataclasses
import math
import time
from pathlib import Path
from typing import Any

import msgpack
import pytest

from gcf_mesh import keys
from gcf_mesh.analysis.failover import Failovers
from gcf_mesh.core.paths import WaypointLaw, create_circle_path, path_index
from gcf_mesh.laws import formation, law_of, load_scenario, parse_scenario
from gcf_mesh.limits import MAX_TICK, MAX_WAYPOINTS
from gcf_mesh.membership import (
    MembershipError,
    decode_members,
    elect_successor,
    encode_members,
    out_degrees,
    plan_failover,
    plan_join,
    plan_leave,
)
from gcf_mesh.messages import RobotState, Roster, WireError, decode, encode
from gcf_mesh.nodes import members as members_mod
from gcf_mesh.nodes.runtime import StopFlag
from gcf_mesh.nodes.supervisor import Supervisor, _Liveliness
from gcf_mesh.scenario import ClockSpec, Scenario, switch_formation
from gcf_mesh.transport import MemoryBus, MemoryTransport

CONFIGS = Path(__file__).resolve().parents[2] / "configs"
RUN = "failover"


def _load(name: str) -> Scenario:
    s = load_scenario(CONFIGS / name)
    assert isinstance(s, Scenario)
    return s


FIG12 = _load("fig12_grouped.yaml")  # a: 1 (path leader), 4, 5; b: 2, 6, 7; c: 3, 8, 9
FIG09 = _load("fig09_triangle.yaml")  # one group: 1 leads 2..6

# --- The rule ------------------------------------------------------------------------------


def test_out_degrees_count_who_hears_whom_without_the_lost_robot() -> None:
    d = out_degrees(FIG12, 1)
    assert 1 not in d
    # Group leaders 2 and 3: heard by their two followers and by each other.
    assert d[2] == d[3] == 3
    # Followers hear the other members of their group.
    assert d[6] == d[7] == 2 and d[4] == d[5] == 1


def test_fig12_elects_the_nearest_group_leader_lowest_id_of_a_tie() -> None:
    e = elect_successor(FIG12, 1)
    assert e is not None and e.robot == 2 and e.out_degree == 3
    assert "equally near" in e.why and "lowest id of [2, 3]" in e.why


def test_the_successors_successor_is_the_group_leader_nearest_it() -> None:
    after, _ = plan_failover(FIG12, 1)
    # 4 took 1's place (0 m from 2's slot + 4 m), 3 is 8 m away: 4, though 3 is heard by more.
    e = elect_successor(after, 2)
    assert e is not None and e.robot == 4
    assert out_degrees(after, 2)[3] > out_degrees(after, 2)[4]


def test_equally_near_group_leaders_go_to_the_larger_out_degree() -> None:
    # Group c gets one more follower: 3 is heard by one more robot than 2, as near as 2.
    grown = plan_join(FIG12, group="c").scenario
    e = elect_successor(grown, 1)
    assert e is not None and e.robot == 3
    assert "largest out-degree (4)" in e.why and "lowest id" not in e.why


def test_one_group_elects_the_nearest_follower() -> None:
    e = elect_successor(FIG09, 1)
    assert e is not None
    near = min(math.dist(FIG09.slots[r], (0.0, 0.0)) for r in FIG09.ids if r != 1)
    assert math.dist(FIG09.slots[e.robot], (0.0, 0.0)) == pytest.approx(near)
    assert "no other group leader" in e.why


def test_nobody_to_elect() -> None:
    alone = plan_leave(plan_leave(plan_leave(FIG12, 4), 5), 2)
    alone = plan_leave(plan_leave(plan_leave(alone, 6), 7), 3)
    alone = plan_leave(plan_leave(alone, 8), 9)
    assert alone.ids == (1,)
    assert elect_successor(alone, 1) is None
    with pytest.raises(MembershipError, match="nobody to elect"):
        plan_failover(alone, 1)


def test_an_explicit_topology_has_nobody_to_elect() -> None:
    explicit = dataclasses.replace(FIG12, topology_mode="explicit")
    with pytest.raises(MembershipError, match="explicit topology"):
        plan_failover(explicit, 1)


def test_only_the_path_leader_fails_over_and_plan_leave_still_refuses_it() -> None:
    with pytest.raises(MembershipError, match="not the path leader"):
        plan_failover(FIG12, 2)
    with pytest.raises(MembershipError, match="successor"):
        plan_leave(FIG12, 1)


# --- The re-plan ---------------------------------------------------------------------------


def test_the_formation_keeps_its_shape_around_the_successor() -> None:
    after, e = plan_failover(FIG12, 1, path_index=0)
    assert after.path_leader == e.robot == 2 and 1 not in after.ids
    assert after.slots[2] == (0.0, 0.0)
    # Everything but group a is where it was, seen from 2.
    for rid in (3, 6, 7, 8, 9):
        was = (FIG12.slots[rid][0] - FIG12.slots[2][0], FIG12.slots[rid][1] - FIG12.slots[2][1])
        assert after.slots[rid] == pytest.approx(was)
    # Group a: its follower nearest 1 took 1's place and leads it.
    a = after.group_of(4)
    assert a.leader in (4, 5) and a.members == (4, 5)
    assert after.slots[a.leader] == pytest.approx((0.0, -4.0))
    # The topology follows: 2 hears nobody, every other group leader hears 2.
    assert after.neighbours(2) == ()
    assert 2 in after.neighbours(3) and 2 in after.neighbours(a.leader)


def test_a_follower_successor_keeps_its_place_and_leads_its_group() -> None:
    after, e = plan_failover(FIG09, 1)
    g = after.group_of(e.robot)
    assert g.leader == e.robot == after.path_leader
    assert after.slots[e.robot] == (0.0, 0.0)
    assert set(g.members) == set(FIG09.ids) - {1}


def test_the_successor_drives_within_the_lost_leaders_limits() -> None:
    after, _ = plan_failover(FIG12, 1)
    lost, heir = FIG12.robots[FIG12.index(1)], after.robots[after.index(2)]
    assert (heir.v_max, heir.omega_max) == (lost.v_max, lost.omega_max) == (1.0, 0.2)
    # The others keep theirs; through the roster too.
    assert after.robots[after.index(3)].v_max == 2.0
    back = decode_members(FIG12, encode_members(after))
    assert back.robots[back.index(2)].omega_max == 0.2


def test_the_path_state_is_carried_and_bounded() -> None:
    after, _ = plan_failover(FIG12, 1, path_index=7)
    assert after.path_index == 7
    clipped, _ = plan_failover(FIG12, 1, path_index=10**9)
    assert clipped.path_index == MAX_WAYPOINTS


def test_the_roster_carries_the_new_path_leader_and_its_path_state() -> None:
    after, _ = plan_failover(FIG12, 1, path_index=3)
    doc = encode_members(after)
    back = decode_members(FIG12, doc)
    assert back.path_leader == 2 and back.path_index == 3
    assert back.slots == after.slots and back.ids == after.ids
    # Through the wire, as a node gets it.
    roster = Roster(1, 10, time.time(), 1.0, FIG12.text, doc, {})
    got = decode(encode(roster), Roster)
    assert decode_members(FIG12, got.members).path_leader == 2


def test_rosters_without_a_path_leader_keep_the_scenarios() -> None:
    """Recordings made before failover existed hold members without these keys."""
    doc = encode_members(plan_leave(FIG12, 5))
    del doc["path_leader"], doc["path_index"]
    back = decode_members(FIG12, doc)
    assert back.path_leader == 1 and back.path_index == 0


@pytest.mark.parametrize(
    ("key", "value", "words"),
    [
        ("path_leader", 6, "not the leader of any group"),  # a follower
        ("path_leader", 1, "include the path leader"),  # the lost one
        ("path_leader", 0, "path leader"),
        ("path_leader", True, "path leader"),
        ("path_leader", 2.0, "path leader"),
        ("path_index", -1, "path index"),
        ("path_index", MAX_WAYPOINTS + 1, "path index"),
        ("path_index", 2**70, "path index"),
        ("path_index", 1.5, "path index"),
        ("path_index", False, "path index"),
    ],
)
def test_a_roster_with_an_absurd_path_leader_or_state_is_refused(
    key: str, value: object, words: str
) -> None:
    after, _ = plan_failover(FIG12, 1)
    doc = encode_members(after)
    doc[key] = value
    with pytest.raises(ValueError, match=words):
        decode_members(FIG12, doc)


def test_a_returning_path_leader_joins_as_a_follower() -> None:
    after, _ = plan_failover(FIG12, 1)
    back = plan_join(after, robot_id=1, used_ids=[1])
    assert back.robot_id == 1
    s = back.scenario
    assert s.path_leader == 2 and all(g.leader != 1 for g in s.groups)
    # Without asking for its id, it gets a new one: ids that left are not given again.
    assert plan_join(after, used_ids=[1]).robot_id == 10


# --- The path law and the successor's controller --------------------------------------------


def test_a_waypoint_law_continues_from_its_index() -> None:
    points = [(10.0, 0.0), (10.0, 10.0), (0.0, 10.0)]
    law = WaypointLaw(points, 0.5, 0.1, 1.0, 0.5)
    law((9.9, 0.0, 0.0), 0.0)  # the first point passed
    assert path_index(law) == 1
    successor = WaypointLaw(points, 0.5, 0.1, 1.0, 0.5, index=path_index(law))
    # From elsewhere it heads for (10, 10), not for the first point.
    v, w = successor((0.0, 0.0, math.atan2(10.0, 10.0)), 0.0)
    assert v > 0 and w == pytest.approx(0.0, abs=1e-12)
    assert WaypointLaw(points, 0.5, 0.1, 1.0, 0.5, index=99).index == 3  # past the last: stop
    assert WaypointLaw(points, 0.5, 0.1, 1.0, 0.5, loop=True, index=3).index == 0
    assert path_index(create_circle_path(1.0, 0.1)) == 0


def test_the_successor_takes_the_path_over_and_publishes_its_state() -> None:
    text = (
        (CONFIGS / "fig12_grouped.yaml")
        .read_text()
        .replace(
            "path: {type: circle, v: 1.0, omega: 0.1}",
            "path: {type: waypoints, points: [[20, 0], [20, 20], [0, 20]], m: 0.5, k: 0.1, "
            "k_heading: 1.0, tolerance: 0.5}",
        )
    )
    s = parse_scenario(text, "waypoints.yaml")
    assert isinstance(s, Scenario)
    law = law_of(s)
    old = law.controller(s, 2, None)
    assert old.path_index == 0  # a follower publishes 0
    after, _ = plan_failover(s, 1, path_index=2)
    new = law.controller(after, 2, old)
    assert new.path_index == 2
    result = new.tick((0.0, 0.0, math.pi / 2), (0.0, 0.0), [], 0.0)  # heading for (0, 20)
    assert result is not None and result[0][0] > 0 and result[0][1] == pytest.approx(0.0)
    # A path leader that stays one keeps its running law across changes.
    lead = law.controller(after, 2, new)
    assert lead.path is new.path  # type: ignore[attr-defined]


# --- The wire ------------------------------------------------------------------------------


def _state(**kw: Any) -> RobotState:
    base: dict[str, Any] = dict(
        robot_id=1,
        seq=1,
        tick=5,
        stamp=0.25,
        wall=1.0,
        pose=(0.0, 0.0, 0.0),
        inputs=(0.0, 0.0),
        reference=(0.0, 0.0),
        formation=(0.0, 0.0, 0.0),
        slot=(0.0, 0.0),
        stale_neighbours=0,
    )
    return RobotState(**{**base, **kw})


def test_path_index_travels_only_when_not_zero() -> None:
    assert "path_index" not in msgpack.unpackb(encode(_state()))
    assert decode(encode(_state()), RobotState).path_index == 0
    assert decode(encode(_state(path_index=7)), RobotState).path_index == 7


@pytest.mark.parametrize(
    "value", [-1, MAX_WAYPOINTS + 1, 2**64 - 1, -(2**63), True, 1.0, "3", None]
)
def test_an_absurd_path_index_on_the_wire_is_refused(value: object) -> None:
    raw = msgpack.unpackb(encode(_state()))
    raw["path_index"] = value
    with pytest.raises(WireError, match="path_index"):
        decode(msgpack.packb(raw), RobotState)
    with pytest.raises(ValueError):
        _state(path_index=value)


# --- The supervisor ------------------------------------------------------------------------


def _supervisor() -> tuple[Supervisor, list[dict[str, Any]], list[bytes]]:
    s = dataclasses.replace(FIG12, clock=ClockSpec(mode="realtime", time_scale=1.0))
    lines: list[dict[str, Any]] = []
    bus = MemoryBus()
    sup = Supervisor(s, MemoryTransport(bus), RUN, StopFlag(install=False), lines.append)
    rosters: list[bytes] = []
    MemoryTransport(bus).subscribe(keys.roster(RUN), lambda key, payload: rosters.append(payload))
    sup.start_wall = time.time() - 2.0
    sup.members.start(sup.start_wall)
    for name in sup.expected:
        sup._handle(f"gcf/{RUN}/alive/{name}", _Liveliness(True), time.time())
    return sup, lines, rosters


def _put_state(sup: Supervisor, rid: int, tick: int, index: int) -> None:
    sup._handle(keys.robot_state(RUN, rid), _state(robot_id=rid, tick=tick, path_index=index), 0)


def test_the_supervisor_elects_relays_the_path_state_and_says_so() -> None:
    sup, lines, rosters = _supervisor()
    _put_state(sup, 1, 10, 3)
    _put_state(sup, 1, 9, 2)  # older: the newer state stands
    _put_state(sup, 2, 11, 9)  # not the path leader's
    _put_state(sup, 1, MAX_TICK, 8)  # far in the future: dropped before it counts
    assert sup.rejected["out_of_window"] == 1
    seen = time.time()
    sup._handle(keys.alive_robot(RUN, 1), _Liveliness(False), seen)
    kinds = [e["event"] for e in lines if e.get("type") == "event"]
    assert kinds[-2:] == ["robot_lost", "leader_lost"]  # said at once, planned after the window
    assert sup.members.version == 0
    _window_passes(sup)
    kinds = [e["event"] for e in lines if e.get("type") == "event"]
    assert kinds[-5:] == ["robot_lost", "leader_lost", "replanned", "leader_elected", "robot_left"]
    elected = next(e for e in lines if e.get("event") == "leader_elected")
    assert elected["robot"] == 2 and elected["lost"] == 1 and elected["path_index"] == 3
    assert elected["decided_s"] < 1.0
    current = sup.members.current
    assert isinstance(current, Scenario) and current.path_leader == 2
    roster = decode(rosters[-1], Roster)
    assert roster.members["path_leader"] == 2 and roster.members["path_index"] == 3
    # Every node switches at the roster's tick; so does the meter's leader.
    assert sup.meter.leader_at(roster.effective_tick) == 2
    assert sup.meter.leader_at(roster.effective_tick - 1) == 1
    (f,) = sup.members.failovers.report(sup.start_wall)
    assert (f["lost"], f["elected"], f["elected_tick"]) == (1, 2, roster.effective_tick)
    assert f["loss_wall"] == seen and 0 < f["loss_to_leader_wall_s"] < 1.0
    assert 1 in sup.members.gone_ids
    # The successor's states before it leads (a follower's, 0) do not replace the path
    # state it inherits; from its elected tick on, its own do.
    _put_state(sup, 2, roster.effective_tick - 1, 0)
    assert sup.members.path_index == 3
    _put_state(sup, 2, roster.effective_tick, 4)
    assert sup.members.path_index == 4


def _window_passes(sup: Supervisor) -> None:
    """The losses' window has passed (LOSS_WINDOW_MAX, the longest); the loop runs."""
    sup.members.losses_since -= members_mod.LOSS_WINDOW_MAX
    sup.members.tick(sup.alive)


def test_a_successor_lost_before_it_leads_is_replaced_in_turn() -> None:
    sup, lines, rosters = _supervisor()
    sup._handle(keys.alive_robot(RUN, 1), _Liveliness(False), time.time())
    _window_passes(sup)
    sup._handle(keys.alive_robot(RUN, 2), _Liveliness(False), time.time())
    _window_passes(sup)
    elected = [e["robot"] for e in lines if e.get("event") == "leader_elected"]
    assert elected == [2, 4]
    assert decode(rosters[-1], Roster).members["path_leader"] == 4


@pytest.mark.parametrize("order", [(1, 2), (2, 1)])
def test_two_leaders_lost_together_are_one_change_and_the_dead_are_not_elected(
    order: tuple[int, int],
) -> None:
    """Issue 27, item 2: the path leader 1 and group leader 2 lost at once (in either
    order): before, 2 (already dead) was elected and replaced 2 ms later, or b re-planned
    then the path leader's loss re-planned again. One plan now, whatever the order: 3 (the
    group leader left nearest 1, out-degree over b's new leader 6) leads, b is led by 6."""
    sup, lines, rosters = _supervisor()
    for rid in order:
        sup._handle(keys.alive_robot(RUN, rid), _Liveliness(False), time.time())
    _window_passes(sup)
    kinds = [e["event"] for e in lines if e.get("type") == "event"]
    assert kinds.count("replanned") == 1 and kinds.count("leader_elected") == 1
    (replanned,) = [e for e in lines if e.get("event") == "replanned"]
    assert replanned["lost"] == [2, 1] and replanned["elected"] == 3
    assert sup.members.version == 1
    current = sup.members.current
    assert isinstance(current, Scenario)
    assert current.path_leader == 3 and current.group_of(6).leader == 6
    assert {1, 2}.isdisjoint(current.ids)
    left = [e for e in lines if e.get("event") == "robot_left"]
    assert sorted(e["robot"] for e in left) == [1, 2]
    assert {e["tick"] for e in left} == {replanned["tick"]}
    assert decode(rosters[-1], Roster).members["path_leader"] == 3
    (f,) = sup.members.failovers.report(sup.start_wall)
    assert (f["lost"], f["elected"]) == (1, 3)


def test_the_window_stays_open_while_another_member_went_quiet_with_the_loss() -> None:
    # On a loaded machine 3's token loss came 0.66 s after 1's, both SIGKILLed at once; 3
    # had gone quiet with 1. The window waits for it (up to LOSS_WINDOW_MAX), not longer.
    sup, lines, _ = _supervisor()
    sup._handle(keys.alive_robot(RUN, 1), _Liveliness(False), time.time())
    seen = sup.members.losses_since = time.time() - members_mod.LOSS_WINDOW  # it is over
    sup.heard = {rid: time.time() for rid in sup.ids}
    sup.heard[3] = seen - 0.1  # its last state, just before 1's loss was seen; none since
    sup.members.tick(sup.alive)
    assert sup.members.version == 0, "held open: 3 went quiet with 1"
    sup._handle(keys.alive_robot(RUN, 3), _Liveliness(False), time.time())
    sup.members.tick(sup.alive)  # its loss came: nothing holds the window any more
    assert sup.members.version == 1
    (replanned,) = [e for e in lines if e.get("event") == "replanned"]
    assert sorted(replanned["lost"]) == [1, 3] and replanned["elected"] == 2
    # Never beyond LOSS_WINDOW_MAX: a member quiet for good does not hold a loss for ever.
    sup.heard[6] = time.time() - 0.1
    sup._handle(keys.alive_robot(RUN, 5), _Liveliness(False), time.time())
    sup.members.tick(sup.alive)
    assert sup.members.version == 1
    sup.members.losses_since -= members_mod.LOSS_WINDOW_MAX
    sup.members.tick(sup.alive)
    assert sup.members.version == 2


def test_losses_apart_are_planned_apart_and_a_loss_seen_is_never_elected() -> None:
    # Beyond the window each loss is its own change; within it, none of those lost leads.
    sup, lines, _ = _supervisor()
    sup._handle(keys.alive_robot(RUN, 5), _Liveliness(False), time.time())
    _window_passes(sup)
    assert sup.members.version == 1
    for rid in (1, 2, 3):
        sup._handle(keys.alive_robot(RUN, rid), _Liveliness(False), time.time())
    _window_passes(sup)
    assert sup.members.version == 2
    (elected,) = [e["robot"] for e in lines if e.get("event") == "leader_elected"]
    assert elected not in (1, 2, 3, 5)


def test_a_malformed_path_index_is_counted_not_a_crash() -> None:
    sup, _, _ = _supervisor()
    raw = msgpack.unpackb(encode(_state()))
    raw["path_index"] = -5
    before = sup.counters.malformed
    sup.inbox.callback(RobotState)(keys.robot_state(RUN, 1), msgpack.packb(raw))
    assert sup.counters.malformed == before + 1


# --- The figures ---------------------------------------------------------------------------


def test_failover_figures_from_loss_to_leader_and_to_converged() -> None:
    f = Failovers(dt=0.05, time_scale=2.0)
    f.measured(3, 0.1)  # before any loss: nothing
    assert f.report(100.0) == []
    f.lost(1, 280, 107.0)  # t = 14 s, seen at wall 107 (start 100, time scale 2)
    f.elected(1, 2, 300, "rule", 0)
    f.measured(299, 14.0)  # before the elected tick: not counted
    f.measured(300, None)
    f.measured(400, 19.5)
    f.measured(401, 19.5)
    (r,) = f.report(100.0)
    assert r["loss_to_leader_run_s"] == pytest.approx(1.0)
    assert r["loss_to_leader_wall_s"] == pytest.approx(0.5)
    assert r["converged_t"] == 19.5 and r["loss_to_converged_run_s"] == pytest.approx(5.5)
    assert r["loss_to_converged_wall_s"] == pytest.approx(2.75)
    assert r["interrupted"] is False


def test_a_failover_not_converged_before_the_next_loss_is_interrupted() -> None:
    f = Failovers(dt=0.05, time_scale=1.0)
    f.lost(1, 100, 5.0)
    f.elected(1, 2, 110, "rule", 0)
    f.lost(2, 150, 7.5)
    f.elected(2, 4, 160, "rule", 0)
    f.measured(200, 9.0)  # after the second loss: the second one's
    first, second = f.report(0.0)
    assert first["converged_t"] is None and first["interrupted"] is True
    assert second["converged_t"] == 9.0 and second["interrupted"] is False


def test_nobody_elected_has_no_figures() -> None:
    f = Failovers(dt=0.05, time_scale=1.0)
    f.lost(1, 100, 5.0)
    f.none(1, "the path leader was the last robot: nobody to elect")
    f.measured(200, 9.0)
    (r,) = f.report(0.0)
    assert r["elected"] is None and r["loss_to_leader_wall_s"] is None
    assert r["converged_t"] is None and "nobody" in r["why"]


def test_the_figures_replay_from_recorded_events() -> None:
    events = [
        {"event": "started", "detail": {"start_wall": 0.0}},
        {"event": "leader_lost", "robot_id": 1, "detail": {"loss_tick": 100, "loss_wall": 5.0}},
        {
            "event": "leader_elected",
            "robot_id": 2,
            "detail": {"lost": 1, "tick": 110, "why": "rule", "path_index": 4},
        },
    ]
    f = Failovers(dt=0.05, time_scale=1.0)
    f.replay(events)
    f.measured(120, 5.9)
    (r,) = f.report(0.0)
    assert (r["lost"], r["elected"], r["path_index"], r["converged_t"]) == (1, 2, 4, 5.9)


def test_a_formation_switch_after_a_failover_is_planned_around_the_successor() -> None:
    s = formation(load_scenario(CONFIGS / "switch_wedge_column.yaml"))
    assert s is not None
    after, elected = plan_failover(s, s.path_leader)
    group = after.group_of(elected.robot)
    column = switch_formation(after, group.name, {"shape": "column", "spacing": 1.5})
    # The successor stays the formation's origin and its group lines up behind it.
    assert column.path_leader == elected.robot and column.slots[elected.robot] == (0.0, 0.0)
    behind = sorted(column.slots[m] for m in group.members if m != elected.robot)
    assert behind == [(-3.0, 0.0), (-1.5, 0.0)]
    # And the leaders' formation too: every group leader moves, the path leader does not.
    leaders = switch_formation(column, "leaders", {"shape": "column", "spacing": 4.5})
    assert leaders.slots[elected.robot] == (0.0, 0.0)
    assert {leaders.slots[g.leader][1] for g in leaders.groups} == {0.0}
