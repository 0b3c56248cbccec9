"""The whole formation file: every section read and checked together into a
:class:`~gcf_mesh.scenario.model.Scenario` (the topology built, the schedule applied,
feasibility checked)."""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import replace
from typing import TYPE_CHECKING, Any

from gcf_mesh import limits as lim
from gcf_mesh.core.graph import (
    grouped_neighbours,
    spanning_roots,
)
from gcf_mesh.core.shapes import world_points
from gcf_mesh.errors import ScenarioError
from gcf_mesh.fields import (
    Fields,
    printable,
    read_number,
)

if TYPE_CHECKING:
    pass
from gcf_mesh.scenario.feasibility import check_feasible, read_feasibility
from gcf_mesh.scenario.model import TOPOLOGY_MODES, ControllerReader, Scenario, topology_blocks
from gcf_mesh.scenario.schedule import read_schedule
from gcf_mesh.scenario.sections import (
    check_slots,
    read_clock,
    read_formation,
    read_groups,
    read_network,
    read_path,
    read_run_head,
)
from gcf_mesh.scenario.topology import (
    check_range_start,
    most_heard,
    nearest_hears,
    read_topology_parameters,
)


def formation_from_data(
    data: Any, text: str, source: str, controllers: Mapping[str, ControllerReader]
) -> Scenario:
    """The formation scenario of ``data`` (the YAML ``text`` already parsed by
    :func:`~gcf_mesh.fields.parse_yaml`), its ``controller`` section read by the reader of
    the law it names (``controllers``: law name -> reader; :func:`gcf_mesh.laws.parse_scenario`
    passes every formation law's)."""
    top = Fields(source, "", data)
    try:
        return build_formation(top, text, controllers)
    except ValueError as exc:
        if isinstance(exc, ScenarioError):
            raise
        # A core-level check (e.g. LinkConfig) that the readers above did not pre-empt.
        raise ScenarioError(source, "", printable(str(exc))) from None


def build_formation(
    top: Fields, text: str, controllers: Mapping[str, ControllerReader]
) -> Scenario:
    src = top.source
    head = read_run_head(top)
    dt, d, robots, farthest = head.dt, head.d, head.robots, head.farthest
    ids = {r.id for r in robots}
    index = {r.id: i for i, r in enumerate(robots)}
    starts = {r.id: (r.pose[0], r.pose[1]) for r in robots}
    groups, formation_nodes = read_groups(top, ids)

    leader_node = top.node("leader")
    topo = top.opt_node("topology")
    mode = topo.string("mode", "grouped", choices=TOPOLOGY_MODES)
    n = len(robots)
    k, radius = read_topology_parameters(topo, mode, n)
    explicit: tuple[tuple[float, ...], ...] | None = None
    if mode == "explicit":
        raw = topo.raw("adjacency")
        where = f"{topo.field('adjacency')}"
        if (
            not isinstance(raw, list)
            or len(raw) != n
            or any(not isinstance(row, list) or len(row) != n for row in raw)
        ):
            raise ScenarioError(
                src, where, f"expected a square {n} x {n} matrix (one row per robot)"
            )
        explicit = tuple(
            tuple(
                read_number(src, f"{where}[{i}][{j}]", v, ge=0, le=lim.MAX_WEIGHT)
                for j, v in enumerate(row)
            )
            for i, row in enumerate(raw)
        )
        if any(explicit[i][i] != 0 for i in range(n)):
            raise ScenarioError(src, where, "expected a zero diagonal (no self loops)")
    elif topo.has("adjacency"):
        raise topo.error("adjacency", "is only allowed with mode: explicit")
    topo.done()

    group_leaders = [g.leader for g in groups]
    if leader_node.has("id"):
        path_leader = leader_node.integer("id", ge=1, le=lim.MAX_ROBOT_ID)
    elif explicit is not None:
        path_leader = robots[most_heard(explicit)].id
    else:
        path_leader = groups[0].leader
    if path_leader not in group_leaders:
        raise leader_node.error("id", f"robot {path_leader} is not the leader of any group")
    path = read_path(leader_node.node("path"))
    leader_node.done()

    # Slots: group leaders relative to the path leader, then followers relative to theirs.
    leader_pose = robots[index[path_leader]].pose
    others = [g for g in group_leaders if g != path_leader]
    slots: dict[int, tuple[float, float]] = {path_leader: (0.0, 0.0)}
    if others:
        lf = top.node("leaders_formation")
        slots.update(read_formation(lf, path_leader, others, starts, leader_pose))
        check_slots(lf, slots, farthest)
    elif top.has("leaders_formation"):
        raise top.error("leaders_formation", "needs at least two groups")
    for gi, (group, fnode) in enumerate(zip(groups, formation_nodes, strict=True)):
        base = slots[group.leader]
        followers = [m for m in group.members if m != group.leader]
        anchor_pose = (*world_points(leader_pose, [base])[0], leader_pose[2])
        rel = read_formation(fnode, group.leader, followers, starts, anchor_pose)
        shape = fnode.data.get("shape")
        if isinstance(shape, str) and "offset" not in fnode.data:  # validated just above
            groups[gi] = replace(group, shape=shape, spacing=float(fnode.data["spacing"]))
        for rid, (x, y) in rel.items():
            slots[rid] = (base[0] + x, base[1] + y)
        check_slots(fnode, {rid: slots[rid] for rid in rel}, farthest)

    hears: Callable[[int, int], bool]
    lead = index[path_leader]
    points = [(r.pose[0], r.pose[1]) for r in robots]
    if mode == "star":
        hears = lambda i, j: i != lead and j == lead  # noqa: E731
    elif mode == "nearest":
        assert k is not None
        hears = nearest_hears(points, k, lead, [r.id for r in robots])
    elif mode == "range":
        assert radius is not None
        # A link override may name any pair a follower could hear as robots move.
        hears = lambda i, j: i != lead and i != j  # noqa: E731
        check_range_start(src, points, radius, lead, robots)
    elif explicit is not None:
        rows = explicit
        hears = lambda i, j: rows[i][j] != 0  # noqa: E731
        # Eq. 15's graphs (grouped, flat) always have the tree: the path leader leads a
        # group, every other group leader hears it and every follower its group's leader.
        successors = [[i for i in range(n) if rows[i][j] != 0] for j in range(n)]
        if index[path_leader] not in spanning_roots(successors):
            raise ScenarioError(
                src,
                "topology.adjacency",
                f"the topology has no directed spanning tree rooted "
                f"at the path leader {path_leader}: some robot never hears it",
            )
    else:
        blocks, leaders, lead = topology_blocks(mode, groups, index, path_leader)
        hears = lambda i, j: j in grouped_neighbours(blocks, leaders, lead, i)  # noqa: E731

    ctl = top.node("controller")
    law = ctl.string("law", choices=tuple(controllers))
    controller = controllers[law](ctl, dt, d)
    ctl.done()
    if mode not in controller.topologies:
        raise ScenarioError(
            src,
            "topology.mode",
            f"expected one of {', '.join(controller.topologies)} under law {law} (each robot "
            f"follows its own leader, which a {mode} graph need not let it hear), got {mode}",
        )

    network = read_network(top, ids, hears, index)
    clock = read_clock(top, dt)
    schedule_given = top.has("schedule")
    schedule_raw = top.raw("schedule", None)
    feasibility = read_feasibility(top)
    top.done()

    spec = Scenario(
        **head.spec_fields(src, text, network, clock, feasibility),
        groups=tuple(groups),
        path_leader=path_leader,
        path=path,
        slots=slots,
        topology_mode=mode,  # type: ignore[arg-type]
        explicit=explicit,
        topology_k=k,
        topology_radius=radius,
        controller=controller,
    )
    # Every formation of the run, the file's and each one its schedule switches to, must
    # be one its robots can hold (README, *Scenario files*: feasibility).
    spec = check_feasible(spec)
    if schedule_given:
        switches, current = read_schedule(top, schedule_raw, spec)
        spec = replace(spec, schedule=switches, warnings=current.warnings)
    return spec
