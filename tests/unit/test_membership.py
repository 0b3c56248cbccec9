"""Joining and leaving a formation: the pure re-planning of gcf_mesh.membership."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from gcf_mesh.core.formations import shape_slots
from gcf_mesh.laws import load_scenario
from gcf_mesh.membership import (
    MembershipError,
    decode_members,
    encode_members,
    parse_want,
    plan_join,
    plan_leave,
)
from gcf_mesh.messages import Roster, decode, encode
from gcf_mesh.scenario import Scenario

CONFIGS = Path(__file__).resolve().parents[2] / "configs"


def _fig12() -> Scenario:
    return load_scenario(CONFIGS / "fig12_grouped.yaml")


def test_join_takes_the_smallest_group_and_replans_its_wedge() -> None:
    s = _fig12()
    plan = plan_join(s)
    t, rid = plan.scenario, plan.robot_id
    assert rid == 10 and rid in t.ids
    g = t.group_of(rid)
    assert len(g.members) == 4 and g.shape == "wedge"
    followers = [m for m in g.members if m != g.leader]
    got = {tuple(np.round(t.slots[m], 9)) for m in followers}
    want = shape_slots("wedge", 3, 1.5) + np.array(s.slots[g.leader])
    assert got == {tuple(np.round(p, 9)) for p in want}
    # It hears its group, and its group hears it (Eq. 15; the path leader hears nobody).
    assert set(t.neighbours(rid)) == set(g.members) - {rid}
    for m in g.members:
        if m not in (rid, t.path_leader):
            assert rid in t.neighbours(m)
    # Everybody else is unchanged.
    for other in s.ids:
        if other not in g.members:
            assert t.slots[other] == s.slots[other]


def test_join_honours_a_free_slot_id_and_group_and_refuses_a_taken_id() -> None:
    s = _fig12()
    plan = plan_join(s, robot_id=42, group="b", slot=(-9.0, 0.0), pose=(1.0, 2.0, 0.5))
    t = plan.scenario
    assert plan.robot_id == 42 and t.group_of(42).name == "b"
    assert t.slots[42] == (-9.0, 0.0)
    assert t.robots[t.index(42)].pose == (1.0, 2.0, 0.5)
    with pytest.raises(MembershipError, match="in use"):
        plan_join(t, robot_id=42)
    with pytest.raises(MembershipError, match="no group 'zz'"):
        plan_join(s, group="zz")
    # A slot already taken is not honoured: the group is re-planned instead.
    taken = s.slots[4]
    t2 = plan_join(s, group="a", slot=taken).scenario
    assert t2.slots[10] != taken


def test_leave_replans_and_a_group_leader_is_replaced() -> None:
    s = _fig12()
    t = plan_leave(s, 5)
    assert 5 not in t.ids and set(t.group_of(4).members) == {1, 4}
    assert t.slots[4] == pytest.approx(tuple(shape_slots("wedge", 1, 1.5)[0] + s.slots[1]))
    u = plan_leave(s, 2)  # leader of group b
    b = u.group_of(6)
    assert b.leader in (6, 7) and u.slots[b.leader] == s.slots[2]
    assert set(u.neighbours(b.leader)) >= {1, 3}  # it now hears the other group leaders
    with pytest.raises(MembershipError, match="path leader"):
        plan_leave(s, 1)


def test_members_survive_the_wire() -> None:
    s = plan_join(_fig12(), group="c").scenario
    msg = Roster(
        version=2,
        effective_tick=7,
        start_wall=1.0,
        time_scale=1.0,
        scenario=s.text,
        members=encode_members(s),
        replies={"n1": 10},
    )
    back = decode(encode(msg), Roster)
    t = decode_members(_fig12(), back.members)
    assert t.ids == s.ids and dict(t.slots) == dict(s.slots)
    assert np.array_equal(t.adjacency, s.adjacency)
    assert [g.members for g in t.groups] == [g.members for g in s.groups]


@pytest.mark.parametrize(
    "doc",
    [
        {"robots": "x", "groups": []},
        {"robots": [[1, "a", [0, 0], [0, 0], 1.0, 1.0]], "groups": []},
        {"robots": [[0, "a", [0, 0], [0, 0, 0], 1.0, 1.0]], "groups": [["a", 0, "", 0.0]]},
        {"robots": [[1, "a", [0, 0], [0, 0, 0], 1.0, 1.0]], "groups": [["a", 2, "", 0.0]]},
    ],
)
def test_malformed_members_are_refused(doc: dict[str, object]) -> None:
    with pytest.raises(ValueError):
        decode_members(_fig12(), doc)


def test_parse_want() -> None:
    assert parse_want({"id": 3, "slot": [1, 2]}) == {"robot_id": 3, "slot": (1.0, 2.0)}
    bad_wants: list[dict[str, object]] = [
        {"id": 0},
        {"colour": 1},
        {"slot": [1]},
        {"v_max": -1.0},
        {"group": 3},
    ]
    for bad in bad_wants:
        with pytest.raises(ValueError):
            parse_want(bad)


def _roster(s: Scenario, version: int, tick: int) -> Roster:
    return Roster(
        version=version,
        effective_tick=tick,
        start_wall=0.0,
        time_scale=1.0,
        scenario=s.text,
        members=encode_members(s),
        replies={},
    )


def test_roster_follower_applies_changes_in_order_and_once() -> None:
    from gcf_mesh.nodes.runtime import Counters, RosterFollower

    base = _fig12()
    one = plan_join(base).scenario
    two = plan_join(one).scenario
    counters = Counters()
    follower = RosterFollower(base, counters)
    follower.offer(_roster(one, 1, 10))
    follower.offer(_roster(two, 2, 15))
    follower.offer(_roster(one, 1, 10))  # a re-send of an older version: ignored
    assert follower.due(9) is None
    first = follower.due(12)
    assert first is not None and first.ids == one.ids
    assert follower.due(13) is None
    second = follower.due(40)
    assert second is not None and second.ids == two.ids
    follower.offer(_roster(base, 3, 50))
    assert counters.malformed == 0
    follower.offer(
        Roster(
            version=4,
            effective_tick=60,
            start_wall=0.0,
            time_scale=1.0,
            scenario=base.text,
            members={"robots": [[1, "a", [0, 0], [0, 0, 0], 1.0, 1.0]], "groups": []},
            replies={},
        )
    )
    assert counters.malformed == 1, "a roster that does not decode is counted"


def test_secrets_are_owner_only_even_over_an_old_file(tmp_path: Path) -> None:
    import stat

    from gcf_mesh.security import write_secret

    old = tmp_path / "auth" / "users.txt"
    old.parent.mkdir()
    old.write_text("x")
    old.chmod(0o644)
    write_secret(old, "robot-1:pw\n")
    assert stat.S_IMODE(old.stat().st_mode) == 0o600
    fresh = write_secret(tmp_path / "new" / "a.json", "{}")
    assert stat.S_IMODE(fresh.stat().st_mode) == 0o600
    assert stat.S_IMODE(fresh.parent.stat().st_mode) == 0o700


@pytest.mark.parametrize(
    "want", [{"v_max": 1e6}, {"omega_max": 101.0}, {"v_max": 0.0}, {"v_max": float("nan")}]
)
def test_a_joiner_cannot_ask_for_limits_beyond_the_wire(want: dict[str, object]) -> None:
    with pytest.raises(ValueError, match="must be"):
        parse_want(want)


@pytest.mark.parametrize(("col", "value"), [(4, -5.0), (4, 0.0), (5, 1e3), (4, 1e6)])
def test_a_roster_cannot_give_a_robot_limits_that_drive_it(col: int, value: float) -> None:
    # A negative v_max once had the plant clip every command to -5 m/s: driven backwards.
    s = load_scenario(CONFIGS / "fig12_grouped.yaml")
    doc = encode_members(s)
    robots = [list(r) for r in doc["robots"]]  # type: ignore[union-attr]
    robots[1][col] = value
    with pytest.raises(ValueError, match="limits must be in"):
        decode_members(s, {**doc, "robots": robots})


def test_a_roster_group_needs_a_positive_spacing() -> None:
    s = load_scenario(CONFIGS / "fig12_grouped.yaml")
    doc = encode_members(s)
    groups = [list(g) for g in doc["groups"]]  # type: ignore[union-attr]
    groups[0][3] = -1.0
    with pytest.raises(ValueError, match="spacing must be > 0"):
        decode_members(s, {**doc, "groups": groups})
