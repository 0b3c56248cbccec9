"""Robots joining and leaving a running GCF formation: pure functions from one validated
:class:`~gcf_mesh.scenario.Scenario` to the next (no I/O, no clock).

The supervisor owns the membership and publishes it (:class:`~gcf_mesh.messages.Roster`);
every node rebuilds the same scenario from it with :func:`with_members`, so the topology
(Eq. 15, grouped or flat, or a graph without grouping) and every slot are computed once, the
same way everywhere.

Decisions:

* **Join.** The id asked for if it is free, else the next id never used. The group asked
  for, else the one with the fewest members. A slot asked for (formation frame, relative to
  the path leader) is honoured when no robot has a slot within half the group's spacing
  (0.5 m for groups without a shape); else a group with a named shape is re-planned for one
  more follower (the members keep the nearest slots of the new shape, the newcomer takes the
  one left), and a group without one puts the newcomer one spacing behind its last robot.
* **Join, feasibility.** A join whose plan leaves a slot that its robot cannot hold on the
  path (it would need more than its ``v_max`` or ``omega_max``,
  :func:`~gcf_mesh.scenario.slot_shortfalls`) is refused, saying which robot, what it needs
  and what to ask for instead; unless the run's file says ``feasibility: warn``.
* **Leave.** The slot is freed and a shaped group re-planned for one follower fewer; when a
  group leader leaves, its follower nearest to it takes its place (and its slot).
* **Path-leader failover** (:func:`plan_failover`). When the path leader leaves, a
  successor is elected by :func:`elect_successor`: among the remaining group leaders (only
  when no other group is left, among its followers), the one whose slot is nearest the
  lost leader's, ties to the largest out-degree in the current topology (how many robots
  hear it, the lost one not counted: the measure by which Eq. 16 picks the leader), then
  to the lowest id. The lost leader's
  group loses it as a group loses any leader (its nearest follower takes its slot and
  leads it; a follower elected path leader leads it from its own slot, the others
  re-planned around it); the formation frame's origin moves to the successor (every slot
  shifted by its slot), so the shape stays where it was; the successor continues the path
  from the lost leader's path state (``path_index``, the waypoint it drove to), within the
  lost leader's speed and turn-rate limits as well as its own.
  Nobody to elect (it was the last robot; an explicit topology): no re-plan, and it says so.
* **Losses together** (:func:`plan_losses`). Robots lost at once (the supervisor gathers
  the losses it sees within a short window) are one change, planned once: the followers
  go first, then the group leaders (each group's new leader its nearest follower *left*),
  then the path leader (its successor elected among the robots left), so a lost robot is
  never elected nor made a group's leader, and no re-plan is undone by the next.
* **External bodies.** A robot whose body moves outside the plant (a ROS 2 base,
  ``robot --ros2``) joins like any other, marked ``external`` in the roster (its
  :class:`Member` and :class:`~gcf_mesh.scenario.Robot`): the plant republishes the pose it
  measures instead of integrating one. Only a realtime run at ``time_scale`` 1 takes it
  (:func:`external_body_problem`): a body moves in wall time.
* Joins need a grouped, flat, star or range topology: an explicit matrix cannot say whom a
  newcomer hears, and a nearest graph is fixed by where robots stood at the start, which a
  newcomer did not share. The star follows the path leader in force (after a failover, the
  successor); a range robot hears whoever is within the radius, newcomers included.
* **Leave, nearest.** The graph is the nearest graph of the robots left, from their start
  poses (each hears its ``k`` nearest, at most all the others, plus the spanning-tree edges
  to the path leader in force): every node derives the same one from the roster.

Every node decodes rosters (:func:`decode_members`, :func:`with_members`) in plain Python: a
GCF robot process never imports numpy (the scenario builds its matrix only when asked).
Planning a join or a leave, which only the supervisor does, imports numpy and scipy.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace

from gcf_mesh.errors import GcfMeshError
from gcf_mesh.limits import (
    MAX_COORDINATE,
    MAX_ROBOT_ID,
    MAX_ROBOTS,
    MAX_SPEED,
    MAX_TURN_RATE,
    MAX_WAYPOINTS,
)
from gcf_mesh.scenario import Group, Robot, Scenario, shortfall_message, slot_shortfalls

__all__ = [
    "EXTERNAL_BODIES",
    "Election",
    "JoinPlan",
    "LossPlan",
    "Member",
    "MembershipError",
    "decode_members",
    "decode_suspended",
    "elect_successor",
    "encode_members",
    "external_body_problem",
    "members_of",
    "out_degrees",
    "parse_want",
    "plan_failover",
    "plan_join",
    "plan_leave",
    "plan_losses",
    "topology_join_problem",
    "with_members",
]

FREE_RADIUS = 0.5  # m, half the spacing used for groups without a shape
JOIN_MODES = (
    "robots can join only a grouped, flat, star or range topology (an explicit matrix "
    "cannot say whom a newcomer hears; a nearest graph is fixed at the start poses)"
)


EXTERNAL_BODIES = (
    "a ROS 2 robot (robot --ros2) joins realtime runs at clock.time_scale 1 only: its body "
    "moves in wall time, with no lockstep"
)


def external_body_problem(s: Scenario) -> str | None:
    """Why a robot whose body moves outside the plant (a ROS 2 base) cannot join a run of
    ``s`` (:data:`EXTERNAL_BODIES`: lockstep, or a clock not at wall speed), or None."""
    if s.clock.mode != "realtime" or s.clock.time_scale != 1.0:
        return EXTERNAL_BODIES
    return None


def topology_join_problem(s: Scenario) -> str | None:
    """Why no robot can join a formation of ``s``'s topology (:data:`JOIN_MODES`), or None."""
    return JOIN_MODES if s.topology_mode in ("explicit", "nearest") else None


class MembershipError(GcfMeshError, ValueError):
    """A join or leave that cannot be honoured; the message says why."""


@dataclass(frozen=True)
class Member:
    """One robot of the formation: ``slot`` [m] in the formation frame, ``pose`` its start
    pose for the plant (m, m, rad), its limits [m/s, rad/s]; ``external`` if its body moves
    outside the plant (:attr:`~gcf_mesh.scenario.Robot.external`)."""

    id: int
    group: str
    slot: tuple[float, float]
    pose: tuple[float, float, float]
    v_max: float
    omega_max: float
    external: bool = False


@dataclass(frozen=True)
class Election:
    """A path leader's successor: ``robot``, its ``out_degree`` (robots that hear it), and
    ``why`` it was chosen (one line, for the events)."""

    robot: int
    out_degree: int
    why: str


@dataclass(frozen=True)
class JoinPlan:
    """The scenario after a join, and the newcomer's id."""

    scenario: Scenario
    robot_id: int


@dataclass(frozen=True)
class LossPlan:
    """The scenario after robots were lost together (:func:`plan_losses`): ``lost`` in the
    order they were planned out; ``election`` the path leader's successor (None when the
    path leader was not among them, or nobody could be elected: ``problem`` says why, and
    ``scenario`` still holds the path leader, the others planned out)."""

    scenario: Scenario
    lost: tuple[int, ...]
    election: Election | None = None
    problem: str | None = None


def members_of(s: Scenario) -> tuple[Member, ...]:
    """The members of ``s``, in index order."""
    return tuple(
        Member(r.id, s.group_of(r.id).name, s.slots[r.id], r.pose, r.v_max, r.omega_max, r.external)
        for r in s.robots
    )


def with_members(base: Scenario, members: Sequence[Member], groups: Sequence[Group]) -> Scenario:
    """``base`` with its robots, groups and slots replaced; its topology (Eq. 15, or a
    graph without grouping) follows from the new groups, robots and path leader (the
    scenario derives it from them). An explicit topology keeps its matrix, so only its own
    robots, in its order, with new slots (a formation switch); a nearest one takes no new
    robot (:data:`JOIN_MODES`)."""
    ids = tuple(m.id for m in members)
    if base.topology_mode == "explicit" and ids != base.ids:
        raise MembershipError(JOIN_MODES)
    if base.topology_mode == "nearest" and not set(ids) <= set(base.ids):
        raise MembershipError(JOIN_MODES)
    robots = tuple(Robot(m.id, m.pose, m.v_max, m.omega_max, m.external) for m in members)
    return replace(
        base,
        robots=robots,
        groups=tuple(g for g in groups if g.members),
        slots={m.id: m.slot for m in members},
    )


def _radius(g: Group) -> float:
    return g.spacing / 2 if g.shape is not None else FREE_RADIUS


def _replan(
    s: Scenario, g: Group, followers: Sequence[int], new: int | None
) -> dict[int, tuple[float, float]]:
    """Slots of a shaped group's followers (and the newcomer ``new``) after a change."""
    if g.shape is None:
        return {}
    import numpy as np
    from scipy.optimize import linear_sum_assignment

    from gcf_mesh.core.formations import shape_slots

    base = np.array(s.slots[g.leader])
    count = len(followers) + (new is not None)
    target = shape_slots(g.shape, count, g.spacing) + base
    old = np.array([s.slots[f] for f in followers], dtype=float).reshape(-1, 2)
    cost = ((old[:, None, :] - target[None, :, :]) ** 2).sum(axis=2)
    rows, cols = linear_sum_assignment(cost)
    out = {
        followers[r]: (float(target[c, 0]), float(target[c, 1]))
        for r, c in zip(rows, cols, strict=True)
    }
    if new is not None:
        left = sorted(set(range(count)) - set(cols.tolist()))[0]
        out[new] = (float(target[left, 0]), float(target[left, 1]))
    return out


def plan_join(
    s: Scenario,
    *,
    robot_id: int | None = None,
    group: str | None = None,
    slot: tuple[float, float] | None = None,
    pose: tuple[float, float, float] | None = None,
    v_max: float | None = None,
    omega_max: float | None = None,
    external: bool = False,
    used_ids: Sequence[int] = (),
    leader_pose: tuple[float, float, float] | None = None,
) -> JoinPlan:
    """Admit one robot into ``s``; raises :class:`MembershipError` if it cannot be.

    ``pose`` is where it starts (default: 3 m behind its slot's place around the path
    leader's pose ``leader_pose``, its start pose if not given); ``used_ids`` are ids that
    left and are not given again; ``external``: its body moves outside the plant (a ROS 2
    base), which only a realtime run at ``time_scale`` 1 can take (a body moves in wall
    time).
    """
    if (problem := topology_join_problem(s)) is not None:
        raise MembershipError(problem)
    if external and (problem := external_body_problem(s)) is not None:
        raise MembershipError(problem)
    import numpy as np

    taken = set(s.ids) | set(used_ids)
    if robot_id is not None and robot_id in s.ids:
        raise MembershipError(f"robot id {robot_id} is in use")
    rid = robot_id if robot_id is not None else max(taken) + 1
    if rid > MAX_ROBOT_ID:
        raise MembershipError(f"no robot id left below {MAX_ROBOT_ID + 1}")
    names = [g.name for g in s.groups]
    if group is not None and group not in names:
        raise MembershipError(f"no group {group!r}; groups are {', '.join(names)}")
    g = (
        next(x for x in s.groups if x.name == group)
        if group is not None
        else min(s.groups, key=lambda x: len(x.members))
    )
    followers = [m for m in g.members if m != g.leader]
    slots = dict(s.slots)
    points = np.array(list(s.slots.values()), dtype=float)
    if slot is not None and np.hypot(*(points - np.array(slot)).T).min() >= _radius(g):
        slots[rid] = (float(slot[0]), float(slot[1]))
    elif g.shape is not None:
        slots.update(_replan(s, g, followers, rid))
    else:
        rear = min((s.slots[m] for m in g.members), key=lambda p: p[0])
        slots[rid] = (rear[0] - 2 * FREE_RADIUS, rear[1])
    lead = s.robots[s.index(s.path_leader)]
    if pose is None:
        x0, y0, th0 = leader_pose if leader_pose is not None else lead.pose
        sx, sy = slots[rid][0] - 3.0, slots[rid][1]
        c, si = np.cos(th0), np.sin(th0)
        pose = (float(x0 + c * sx - si * sy), float(y0 + si * sx + c * sy), float(th0))
    defaults = next((r for r in s.robots if r.id in followers), lead)
    members = [replace(m, slot=slots[m.id]) for m in members_of(s)]
    members.append(
        Member(
            rid,
            g.name,
            slots[rid],
            pose,
            v_max if v_max is not None else defaults.v_max,
            omega_max if omega_max is not None else defaults.omega_max,
            external,
        )
    )
    groups = [replace(x, members=(*x.members, rid)) if x.name == g.name else x for x in s.groups]
    after = with_members(s, members, groups)
    # A robot that could not keep its slot would hold the formation back for good: refused
    # (a run validated with `feasibility: warn` admits it, as it runs its own file). Only
    # what this join causes counts: the newcomer, or a member re-planned out of reach (a
    # failover may have left others short already, which no join can mend).
    found = []
    if s.feasibility == "error":
        short = {f.robot for f in slot_shortfalls(s)}
        found = [f for f in slot_shortfalls(after) if f.robot not in short]
    if found:
        raise MembershipError(
            f"robot {rid} cannot join group {g.name}: "
            + shortfall_message(after, found, joined=True)
        )
    return JoinPlan(after, rid)


def plan_leave(s: Scenario, robot_id: int) -> Scenario:
    """``s`` without robot ``robot_id``, re-planned; raises :class:`MembershipError` for
    the path leader (see :func:`plan_failover`) or an unknown robot."""
    if robot_id not in s.ids:
        raise MembershipError(f"robot {robot_id} is not a member")
    if robot_id == s.path_leader:
        raise MembershipError("the path leader left: a successor must be elected")
    return _without(s, robot_id, None)


def _without(s: Scenario, robot_id: int, heir: int | None) -> Scenario:
    """``s`` without robot ``robot_id``, its group re-planned: when it led its group, the
    group's new leader is ``heir`` (a member, who keeps its slot) or else the follower
    nearest to it (who takes its slot)."""
    g = s.group_of(robot_id)
    rest = [m for m in g.members if m != robot_id]
    slots = dict(s.slots)
    leader = g.leader
    if robot_id == g.leader and rest:
        if heir is not None and heir in rest:
            leader = heir
        else:
            x0, y0 = s.slots[robot_id]
            leader = min(
                rest, key=lambda m: (math.hypot(s.slots[m][0] - x0, s.slots[m][1] - y0), m)
            )
            slots[leader] = s.slots[robot_id]
    new_group = replace(g, leader=leader, members=tuple(rest))
    followers = [m for m in rest if m != leader]
    if rest:
        shifted = replace(s, slots=slots)
        slots.update(_replan(shifted, new_group, followers, None))
    members = [replace(m, slot=slots[m.id]) for m in members_of(s) if m.id != robot_id]
    groups = [new_group if x.name == g.name else x for x in s.groups]
    return with_members(s, members, groups)


def out_degrees(s: Scenario, lost_id: int | None = None) -> dict[int, int]:
    """How many robots hear each robot of ``s`` (its out-degree, the column sums of the
    adjacency: Eq. 16's measure of a leader), robot ``lost_id`` neither counted nor
    counting; in plain Python (:meth:`~gcf_mesh.scenario.Scenario.weights`)."""
    degree = {i: 0 for i in s.ids if i != lost_id}
    for i in degree:
        for j in s.weights(i):
            if j in degree:
                degree[j] += 1
    return degree


def elect_successor(s: Scenario, lost_id: int) -> Election | None:
    """The path leader's successor when robot ``lost_id`` (the path leader) is lost, None
    if no robot is left. The rule, in order:

    1. the remaining group leaders (only if no other group is left, the remaining robots:
       the lost leader's followers);
    2. the one whose slot is nearest the lost leader's (the formation frame moves least,
       as a group's nearest follower takes a lost group leader's place);
    3. ties (slots equally far, to 1 um) to the largest out-degree in the current topology
       (:func:`out_degrees`, the lost robot not counted: how Eq. 16 picks the leader);
    4. then to the lowest id.

    Plain Python: any node could run it, though only the supervisor does (the roster
    carries the outcome)."""
    degree = out_degrees(s, lost_id)
    if not degree:
        return None
    leaders = [g.leader for g in s.groups if g.leader != lost_id and g.leader in degree]
    pool = leaders or list(degree)
    x0, y0 = s.slots[lost_id]

    def distance(j: int) -> float:
        return round(math.hypot(s.slots[j][0] - x0, s.slots[j][1] - y0), 6)

    best = min(pool, key=lambda j: (distance(j), -degree[j], j))
    near = sorted(j for j in pool if distance(j) == distance(best))
    kind = "group leader" if leaders else "follower (no other group leader left)"
    why = f"{kind} nearest the lost leader ({distance(best):g} m) among {len(pool)}"
    if len(near) > 1:
        top = sorted(j for j in near if degree[j] == degree[best])
        why += f"; of {near} equally near, largest out-degree ({degree[best]})"
        if len(top) > 1:
            why += f", lowest id of {top}"
    return Election(best, degree[best], why)


def plan_failover(s: Scenario, lost_id: int, path_index: int = 0) -> tuple[Scenario, Election]:
    """``s`` after its path leader ``lost_id`` was lost: the successor
    (:func:`elect_successor`) leads the path from ``path_index`` (the lost leader's path
    state) and the slots are re-planned around it (see the module docstring); raises
    :class:`MembershipError` when ``lost_id`` is not the path leader or nobody can be
    elected."""
    if lost_id != s.path_leader:
        raise MembershipError(f"robot {lost_id} is not the path leader")
    if s.topology_mode == "explicit":
        raise MembershipError("no failover in an explicit topology (nobody to elect)")
    election = elect_successor(s, lost_id)
    if election is None:
        raise MembershipError("the path leader was the last robot: nobody to elect")
    heir = election.robot
    after = _without(s, lost_id, heir)
    ox, oy = after.slots[heir]
    slots = {rid: (x - ox, y - oy) for rid, (x, y) in after.slots.items()}
    index = min(max(path_index, 0), MAX_WAYPOINTS)
    # The successor drives the path within the lost leader's limits too: followers need the
    # margin the scenario gave them over the path leader to keep up (Sec. 4.1 limits only
    # the leader).
    lost = s.robots[s.index(lost_id)]
    robots = tuple(
        replace(r, v_max=min(r.v_max, lost.v_max), omega_max=min(r.omega_max, lost.omega_max))
        if r.id == heir
        else r
        for r in after.robots
    )
    out = replace(after, robots=robots, slots=slots, path_leader=heir, path_index=index)
    return out, election


def plan_losses(s: Scenario, lost: Sequence[int], path_index: int = 0) -> LossPlan:
    """``s`` after every robot of ``lost`` (members of ``s``; others are ignored) was lost
    at once, as one plan: followers first, then group leaders (a group's new leader is its
    nearest follower left), then the path leader (:func:`plan_failover` among the robots
    left, from ``path_index``). Raises :class:`MembershipError` when no robot of ``lost``
    is a member."""
    gone = [r for r in dict.fromkeys(lost) if r in s.ids]
    if not gone:
        raise MembershipError(f"robots {sorted(set(lost))} are not members")
    leaders = {g.leader for g in s.groups}
    # The order of the module docstring; ids break ties, so any arrival order plans alike.
    order = sorted(gone, key=lambda r: (r == s.path_leader, r in leaders, r))
    after = s
    for rid in order:
        if rid == s.path_leader:
            break
        after = _without(after, rid, None)
    if s.path_leader not in gone:
        return LossPlan(after, tuple(order))
    try:
        after, election = plan_failover(after, s.path_leader, path_index)
    except MembershipError as exc:
        return LossPlan(after, tuple(r for r in order if r != s.path_leader), None, str(exc))
    return LossPlan(after, tuple(order), election)


# --- On the wire (Roster.members, JoinRequest.want) ---------------------------------------


def encode_members(s: Scenario) -> dict[str, object]:
    """``s``'s membership as :attr:`~gcf_mesh.messages.Roster.members`."""
    out: dict[str, object] = {
        "robots": [
            [m.id, m.group, list(m.slot), list(m.pose), m.v_max, m.omega_max] for m in members_of(s)
        ],
        "groups": [[g.name, g.leader, g.shape or "", g.spacing] for g in s.groups],
        # Since path-leader failover (absent in older recordings: the scenario's).
        "path_leader": s.path_leader,
        "path_index": s.path_index,
    }
    # Since robot --ros2; absent when there is none, so older readers never see it.
    external = sorted(r.id for r in s.robots if r.external)  # a set of ids, in one order
    if external:
        out["external"] = external
    return out


def _floats(value: object, n: int, what: str) -> tuple[float, ...]:
    if not isinstance(value, (list, tuple)) or len(value) != n:
        raise ValueError(f"{what} must be {n} numbers, got {value!r}")
    out = []
    for v in value:
        if (
            isinstance(v, bool)
            or not isinstance(v, (int, float))
            or not abs(v) <= MAX_COORDINATE  # also False for NaN
        ):
            raise ValueError(
                f"{what} must be {n} numbers within +-{MAX_COORDINATE:g}, got {value!r}"
            )
        out.append(float(v))
    return tuple(out)


def _positive_id(value: object, what: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or not 1 <= value <= MAX_ROBOT_ID:
        raise ValueError(f"{what} must be an integer in [1, {MAX_ROBOT_ID}], got {value!r}")
    return value


def decode_members(base: Scenario, doc: dict[str, object]) -> Scenario:
    """The scenario a roster's ``members`` describe, on top of ``base``; raises
    ``ValueError`` for anything malformed or inconsistent."""
    robots, groups = doc.get("robots"), doc.get("groups")
    if not isinstance(robots, (list, tuple)) or not isinstance(groups, (list, tuple)):
        raise ValueError("members must hold lists 'robots' and 'groups'")
    members: list[Member] = []
    for row in robots:
        if not isinstance(row, (list, tuple)) or len(row) != 6 or not isinstance(row[1], str):
            raise ValueError(f"malformed member {row!r}")
        rid = _positive_id(row[0], "member id")
        x, y = _floats(row[2], 2, "slot")
        px, py, pth = _floats(row[3], 3, "pose")
        v_max, w_max = _floats(row[4:6], 2, "limits")
        if not (0 < v_max <= MAX_SPEED and 0 < w_max <= MAX_TURN_RATE):
            # A limit of 0 or below would have the plant clip every command to it.
            raise ValueError(
                f"member {rid}: limits must be in (0, {MAX_SPEED:g}] m/s and "
                f"(0, {MAX_TURN_RATE:g}] rad/s, got {v_max}, {w_max}"
            )
        members.append(Member(rid, row[1], (x, y), (px, py, pth), v_max, w_max))
    ids = [m.id for m in members]
    external = doc.get("external", ())
    if not isinstance(external, (list, tuple)) or len(external) > len(members):
        raise ValueError(f"external must be a list of member ids, got {external!r}")
    bodies = {_positive_id(e, "external member") for e in external}
    if not bodies <= set(ids):
        raise ValueError(f"external members {sorted(bodies - set(ids))} are not members")
    members = [replace(m, external=True) if m.id in bodies else m for m in members]
    lead = _positive_id(doc.get("path_leader", base.path_leader), "path leader")
    index = doc.get("path_index", 0)
    if isinstance(index, bool) or not isinstance(index, int) or not 0 <= index <= MAX_WAYPOINTS:
        raise ValueError(f"path index must be an integer in [0, {MAX_WAYPOINTS}], got {index!r}")
    if len(set(ids)) != len(ids) or lead not in ids:
        raise ValueError("member ids must be unique and include the path leader")
    out: list[Group] = []
    for row in groups:
        if not isinstance(row, (list, tuple)) or len(row) != 4:
            raise ValueError(f"malformed group {row!r}")
        name, leader, shape, spacing = row
        if not isinstance(name, str) or not isinstance(shape, str):
            raise ValueError(f"malformed group {row!r}")
        (spacing_f,) = _floats([spacing], 1, "spacing")
        # A group without a shape (explicit slots) has no spacing: 0.
        if not (spacing_f > 0 or (not shape and spacing_f == 0)):
            raise ValueError(f"group {name!r}: spacing must be > 0, got {spacing_f}")
        inside = tuple(m.id for m in members if m.group == name)
        if _positive_id(leader, "group leader") not in inside:
            raise ValueError(f"group {name!r}: leader {leader} is not a member")
        out.append(Group(name, leader, inside, shape or None, spacing_f))
    if {m.group for m in members} - {g.name for g in out}:
        raise ValueError("a member is in no group")
    if lead not in {g.leader for g in out}:
        raise ValueError(f"path leader {lead} is not the leader of any group")
    return replace(with_members(base, members, out), path_leader=lead, path_index=index)


def decode_suspended(doc: dict[str, object]) -> frozenset[int]:
    """The ids a roster's ``members`` lists as ``suspended`` (robots planned around because
    they went silent, whose tokens live: each comes back when it is heard again); empty for
    rosters without the key (it is absent when there is none). Raises ``ValueError`` for a
    malformed list."""
    value = doc.get("suspended", ())
    if not isinstance(value, (list, tuple)) or len(value) > MAX_ROBOTS:
        raise ValueError(f"suspended must be a list of robot ids, got {value!r}")
    return frozenset(_positive_id(v, "suspended robot") for v in value)


def parse_want(doc: dict[str, object]) -> dict[str, object]:
    """A join request's ``want`` as keyword arguments of :func:`plan_join`; raises
    ``ValueError`` for unknown keys or bad values."""
    unknown = set(doc) - {"id", "group", "slot", "pose", "v_max", "omega_max", "external"}
    if unknown:
        raise ValueError(f"unknown join request keys {sorted(unknown)}")
    out: dict[str, object] = {}
    if "id" in doc:
        out["robot_id"] = _positive_id(doc["id"], "id")
    if "group" in doc:
        if not isinstance(doc["group"], str) or not doc["group"]:
            raise ValueError(f"group must be a name, got {doc['group']!r}")
        out["group"] = doc["group"]
    if "slot" in doc:
        out["slot"] = _floats(doc["slot"], 2, "slot")
    if "pose" in doc:
        out["pose"] = _floats(doc["pose"], 3, "pose")
    if "external" in doc:
        if not isinstance(doc["external"], bool):
            raise ValueError(f"external must be true or false, got {doc['external']!r}")
        out["external"] = doc["external"]
    for key, most in (("v_max", MAX_SPEED), ("omega_max", MAX_TURN_RATE)):
        if key in doc:
            (value,) = _floats([doc[key]], 1, key)
            if not 0 < value <= most:
                raise ValueError(f"{key} must be in (0, {most:g}], got {value}")
            out[key] = value
    return out
