"""Formation switching: the ``schedule`` section, a switch applied to a scenario,
and the formations in force over a run."""

from __future__ import annotations

import math
from dataclasses import replace
from typing import TYPE_CHECKING, Any

from gcf_mesh import limits as lim
from gcf_mesh.errors import ScenarioError
from gcf_mesh.fields import (
    Fields,
    beyond_bound,
    items_of,
    kind_of,
    shown,
)

if TYPE_CHECKING:
    pass
from gcf_mesh.scenario.feasibility import check_feasible
from gcf_mesh.scenario.model import LEADERS, MAX_SWITCHES, Scenario, Switch
from gcf_mesh.scenario.sections import check_run_size, check_slots, read_formation


def read_schedule(top: Fields, raw: Any, s: Scenario) -> tuple[tuple[Switch, ...], Scenario]:
    """The ``schedule`` section: each entry ``{t, group, formation}`` checked, and applied in
    turn to the formation in force (so a formation that cannot be built, or held, is refused
    here); with the last formation (whose warnings are the run's)."""
    if not isinstance(raw, list):
        raise top.error(
            "schedule", f"expected a list of {{t, group, formation}} entries, got {kind_of(raw)}"
        )
    if len(raw) > MAX_SWITCHES:
        beyond_bound(
            top.error("schedule", f"expected at most {MAX_SWITCHES} entries, got {len(raw)}")
        )
    names = [g.name for g in s.groups]
    out: list[Switch] = []
    current = s
    seen: set[tuple[int, str]] = set()
    for where, item in items_of(top, "schedule"):
        node = Fields(s.source, where, item)
        t = node.number("t", gt=0, le=s.duration)
        # Rounded to the tick at or after t (the tolerance keeps t = k * dt on tick k).
        tick = min(math.ceil(t / s.dt - 1e-9), s.steps)
        if out and tick < out[-1].tick:
            raise node.error(
                "t", f"expected entries in time order: t = {t:g} s comes before the entry above"
            )
        group = node.string("group", max_length=lim.MAX_NAME_LENGTH)
        if group == LEADERS and LEADERS in names:
            raise node.error(
                "group",
                f"a group is named {LEADERS!r}, which schedule entries use for the leaders' "
                "formation: rename the group",
            )
        if group != LEADERS and group not in names:
            raise node.error(
                "group",
                f"expected a group ({', '.join(names)}) or {LEADERS!r} (the leaders' "
                f"formation), got {shown(group)}",
            )
        if (tick, group) in seen:
            raise node.error("t", f"group {group!r} already switches at tick {tick}")
        seen.add((tick, group))
        at = node.field("formation")
        data = node.raw("formation")
        current = switch_formation(current, group, data, at)
        node.done()
        out.append(Switch(tick, group, data, at))
    return tuple(out), current


def switch_formation(s: Scenario, group: str, data: Any, where: str = "formation") -> Scenario:
    """``s`` with group ``group``'s formation (or, for :data:`LEADERS`, the leaders') replaced
    by the formation section ``data`` (``groups[].formation``'s schema); raises
    :class:`ScenarioError` naming ``where`` if it cannot be built for ``s``'s members, or
    if a robot could not hold its new slot on the path (:func:`check_feasible`, unless
    ``s`` says ``feasibility: warn``: then the result's warnings say so).

    The new slots are assigned to the robots by travel: a named shape is ``assign: optimal``
    unless it says otherwise, the least total squared distance from each robot's slot in
    force to its new one (formation frame), so a robot in formation drives the shortest way
    to its new place. Explicit ``slots`` are taken as given. When the leaders' formation
    changes, each group's followers keep their places relative to their leader. The topology
    does not change (it follows from the groups, or is the file's matrix); plain Python (a
    robot process applies a schedule in lockstep, without numpy)."""
    node = Fields(s.source, where, data)
    if group == LEADERS:
        anchor = s.path_leader
        moving = [g.leader for g in s.groups if g.leader != anchor]
        if not moving:
            raise ScenarioError(s.source, where, "the leaders' formation needs at least two groups")
    else:
        try:
            g = next(x for x in s.groups if x.name == group)
        except StopIteration:
            names = ", ".join(x.name for x in s.groups)
            raise ScenarioError(
                s.source, where, f"no group {group!r}; groups are {names} (or {LEADERS!r})"
            ) from None
        anchor = g.leader
        moving = [m for m in g.members if m != anchor]
    ax, ay = s.slots[anchor]
    here = {m: (s.slots[m][0] - ax, s.slots[m][1] - ay) for m in moving}
    rel = read_formation(node, anchor, moving, here, (0.0, 0.0, 0.0), "optimal")
    slots = dict(s.slots)
    farthest = check_run_size(s.source, s.robots, s.d, s.dt, s.duration)
    groups = list(s.groups)
    if group == LEADERS:
        for x in groups:
            if x.leader == anchor:
                continue
            nx, ny = ax + rel[x.leader][0], ay + rel[x.leader][1]
            dx, dy = nx - s.slots[x.leader][0], ny - s.slots[x.leader][1]
            for m in x.members:
                slots[m] = (s.slots[m][0] + dx, s.slots[m][1] + dy)
            slots[x.leader] = (nx, ny)
    else:
        for m, (rx, ry) in rel.items():
            slots[m] = (ax + rx, ay + ry)
        shape = data.get("shape")
        gi = groups.index(g)
        if isinstance(shape, str) and "offset" not in data:  # validated above
            groups[gi] = replace(g, shape=shape, spacing=float(data["spacing"]))
        else:
            groups[gi] = replace(g, shape=None)
    check_slots(node, slots, farthest)
    return check_feasible(replace(s, slots=slots, groups=tuple(groups)), where)


def formations_in_force(s: Scenario) -> list[tuple[int, Scenario]]:
    """``(first tick, scenario)`` of each formation of the run in turn: ``s`` from tick 0,
    then after each tick at which its :attr:`~Scenario.schedule` switches (entries of one
    tick applied in file order). The one definition of "the formation in force at tick k"
    that ``sim``, every lockstep node and the supervisor's meter share."""
    out: list[tuple[int, Scenario]] = [(0, s)]
    current = s
    for sw in s.schedule:
        current = switch_formation(current, sw.group, sw.formation, sw.where)
        if out[-1][0] == sw.tick:
            out[-1] = (sw.tick, current)
        else:
            out.append((sw.tick, current))
    return out


def moved_by(before: Scenario, after: Scenario) -> tuple[int, ...]:
    """Ids of the robots of ``after`` whose slot differs from ``before``'s, in index order:
    the robots a switch sends to new places (whose re-forming is measured)."""
    return tuple(r for r in after.ids if before.slots.get(r) != after.slots[r])


def switch_moves(s: Scenario) -> list[tuple[Switch, tuple[int, ...]]]:
    """Each entry of ``s``'s schedule with the robots it moves (:func:`moved_by`), applied
    in turn as :func:`formations_in_force` applies them."""
    out: list[tuple[Switch, tuple[int, ...]]] = []
    current = s
    for sw in s.schedule:
        after = switch_formation(current, sw.group, sw.formation, sw.where)
        out.append((sw, moved_by(current, after)))
        current = after
    return out
