"""The readers of a scenario file's sections, each from its :class:`~gcf_mesh.fields.Fields`:
robots, groups and their formations (slots assigned), the leader's path, the network,
time, convergence, clock, random starts."""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from gcf_mesh import limits as lim
from gcf_mesh.core.assignment import PURE_MAX, min_cost_assignment
from gcf_mesh.core.shapes import SHAPES, shape_points, world_points
from gcf_mesh.errors import ScenarioError
from gcf_mesh.fields import (
    Fields,
    beyond_bound,
    items_of,
    kind_of,
    read_vector,
    shown,
)
from gcf_mesh.netem import GilbertElliott, LinkConfig, ReceiverConfig
from gcf_mesh.netem.queue import MAX_CAPACITY, MAX_QUEUE

if TYPE_CHECKING:
    pass
from gcf_mesh.scenario.model import (
    PLANT,
    CirclePath,
    ClockSpec,
    Feasibility,
    GoalPath,
    Group,
    LinePath,
    NetworkSpec,
    PathSpec,
    Robot,
    StartRegion,
    WaypointPath,
)

_POSE_LIMITS = (lim.MAX_COORDINATE, lim.MAX_COORDINATE, lim.MAX_ANGLE)


def read_robots(top: Fields) -> tuple[Robot, ...]:
    defaults = top.opt_node("robot_defaults")
    v_max = defaults.number("v_max", 1.0, gt=0, le=lim.MAX_SPEED)
    omega_max = defaults.number("omega_max", 1.0, gt=0, le=lim.MAX_TURN_RATE)
    defaults.done()
    if len(top.seq("robots")) > lim.MAX_ROBOTS:
        beyond_bound(
            top.error(
                "robots",
                f"expected at most {lim.MAX_ROBOTS} robots, got {len(top.seq('robots'))}",
            )
        )
    robots: list[Robot] = []
    seen: set[int] = set()
    for where, item in items_of(top, "robots"):
        node = Fields(top.source, where, item)
        rid = node.integer("id", ge=1, le=lim.MAX_ROBOT_ID)
        if rid in seen:
            raise node.error("id", f"duplicate robot id {rid}")
        seen.add(rid)
        x, y, th = node.vector("pose", 3, limit=_POSE_LIMITS)
        robots.append(
            Robot(
                rid,
                (x, y, th),
                node.number("v_max", v_max, gt=0, le=lim.MAX_SPEED),
                node.number("omega_max", omega_max, gt=0, le=lim.MAX_TURN_RATE),
            )
        )
        node.done()
    if not robots:
        raise top.error("robots", "expected at least one robot")
    return tuple(robots)


def check_run_size(
    source: str, robots: Sequence[Robot], d: float, dt: float, duration: float
) -> float:
    """Refuse a run the runtime could not carry or ``sim`` could not hold: more than
    :data:`~gcf_mesh.limits.MAX_ROBOT_TICKS` robot-ticks, or a robot that could drive (at
    its ``v_max``, its off-axis point at ``v_max + d omega_max``) or turn beyond the bounds
    the wire carries within ``duration`` [s]. Returns the farthest any robot could get from
    the origin [m]."""
    steps = round(duration / dt)
    ticks = len(robots) * (steps + 1)
    if ticks > lim.MAX_ROBOT_TICKS:
        beyond_bound(
            ScenarioError(
                source,
                "time.duration",
                f"{len(robots)} robots x {steps + 1} ticks = {ticks} robot-ticks; expected at "
                f"most {lim.MAX_ROBOT_TICKS} (sim keeps every tick): a shorter run or a "
                "longer dt",
            )
        )
    farthest = 0.0
    for r in robots:
        reach = max(abs(r.pose[0]), abs(r.pose[1])) + (r.v_max + d * r.omega_max) * duration
        farthest = max(farthest, reach)
        if reach > lim.MAX_COORDINATE:
            beyond_bound(
                ScenarioError(
                    source,
                    "time.duration",
                    f"robot {r.id} could drive {reach:.3g} m from the origin at its v_max "
                    f"within the run; expected at most {lim.MAX_COORDINATE:g} m: a shorter "
                    "run, a lower v_max or a start nearer the origin",
                )
            )
        turn = abs(r.pose[2]) + r.omega_max * duration
        if turn > lim.MAX_ANGLE:
            beyond_bound(
                ScenarioError(
                    source,
                    "time.duration",
                    f"robot {r.id} could turn {turn:.3g} rad at its omega_max within the run; "
                    f"expected at most {lim.MAX_ANGLE:g} rad: a shorter run or a lower "
                    "omega_max",
                )
            )
    return farthest


def read_groups(top: Fields, ids: set[int]) -> tuple[list[Group], list[Fields]]:
    groups: list[Group] = []
    formations: list[Fields] = []
    owner: dict[int, str] = {}
    names: set[str] = set()
    for where, item in items_of(top, "groups"):
        node = Fields(top.source, where, item)
        name = node.name("name", f"group{len(groups) + 1}")
        if name in names:
            raise node.error("name", f"duplicate group name {name!r}")
        names.add(name)
        members_raw = node.seq("members")
        if not members_raw:
            raise node.error("members", "expected at least one robot id, got an empty list")
        members: list[int] = []
        for k, rid in enumerate(members_raw):
            at = f"{where}.members[{k}]"
            if isinstance(rid, bool) or not isinstance(rid, int):
                raise ScenarioError(top.source, at, f"expected a robot id, got {kind_of(rid)}")
            if rid not in ids:
                raise ScenarioError(top.source, at, f"robot {rid} is not in robots")
            if rid in owner:
                raise ScenarioError(
                    top.source, at, f"robot {rid} is already in group {owner[rid]!r}"
                )
            owner[rid] = name
            members.append(rid)
        leader = node.integer("leader", ge=1, le=lim.MAX_ROBOT_ID)
        if leader not in members:
            raise node.error("leader", f"robot {leader} is not a member of this group")
        groups.append(Group(name, leader, tuple(members)))
        formations.append(
            node.node("formation")
            if len(members) > 1 or node.has("formation")
            else Fields(top.source, f"{where}.formation", {"slots": {}})
        )
        node.done()
    if not groups:
        raise top.error("groups", "expected at least one group")
    missing = sorted(ids - set(owner))
    if missing:
        raise top.error("groups", f"robot {missing[0]} is in no group")
    return groups, formations


def read_formation(
    node: Fields,
    anchor: int,
    followers: Sequence[int],
    starts: Mapping[int, tuple[float, float]],
    anchor_pose: tuple[float, ...],
    assign: str = "fixed",
) -> dict[int, tuple[float, float]]:
    """Slots of ``followers`` relative to ``anchor`` from a formation section (``assign``:
    the default of its ``assign`` keys)."""
    slots: dict[int, tuple[float, float]] = {}
    if node.has("parts"):
        for where, item in items_of(node, "parts"):
            part = Fields(node.source, where, item)
            slots.update(read_shape(part, anchor, None, starts, anchor_pose, assign))
    elif node.has("slots"):
        raw = node.raw("slots")
        if not isinstance(raw, dict):
            raise node.error(
                "slots", f"expected a mapping of robot id to [x, y], got {kind_of(raw)}"
            )
        for rid, xy in raw.items():
            where = f"{node.field('slots')}.{rid}"
            if isinstance(rid, bool) or not isinstance(rid, int) or rid not in followers:
                raise ScenarioError(node.source, where, "expected a follower id of this group")
            x, y = read_vector(node.source, where, xy, 2, lim.MAX_COORDINATE)
            slots[rid] = (x, y)
    else:
        slots.update(read_shape(node, anchor, list(followers), starts, anchor_pose, assign))
    node.done()
    placed = set(slots)
    for rid in followers:
        if rid not in placed:
            raise node.error("members" if node.has("parts") else "", f"robot {rid} has no slot")
    for rid in placed - set(followers):
        raise node.error("members", f"robot {rid} is not a follower of this formation")
    if has_close_pair([(0.0, 0.0), *slots.values()], 1e-6):
        raise node.error("", "two robots were given the same slot")
    return slots


def has_close_pair(points: Sequence[tuple[float, float]], gap: float) -> bool:
    """True when two of ``points`` [m] lie less than ``gap`` apart: a sweep along ``x``
    (only points less than ``gap`` apart in ``x`` can be), near linear for a formation."""
    pts = sorted(points)
    for k, (x, y) in enumerate(pts):
        for x2, y2 in pts[k + 1 :]:
            if x2 - x >= gap:
                break
            if math.hypot(x2 - x, y2 - y) < gap:
                return True
    return False


def check_slots(node: Fields, slots: Mapping[int, tuple[float, float]], farthest: float) -> None:
    """Every slot, and every reference point a slot makes (the path leader's position, at
    most ``farthest`` m from the origin, plus the slot turned any way), within the
    coordinates the wire carries."""
    for rid, (x, y) in slots.items():
        if farthest + math.hypot(x, y) > lim.MAX_COORDINATE:
            beyond_bound(
                node.error(
                    "",
                    f"robot {rid}'s slot ({x:.3g}, {y:.3g}) m could put its reference point "
                    f"beyond {lim.MAX_COORDINATE:g} m from the origin: expected a smaller "
                    "formation (or a shorter run)",
                )
            )


def read_shape(
    node: Fields,
    anchor: int,
    default_members: list[int] | None,
    starts: Mapping[int, tuple[float, float]],
    anchor_pose: tuple[float, ...],
    assign_default: str = "fixed",
) -> dict[int, tuple[float, float]]:
    shape = node.string("shape", choices=SHAPES)
    spacing = node.number("spacing", gt=0, le=lim.MAX_COORDINATE)
    members_raw = node.seq("members", default_members if default_members is not None else ...)
    members: list[int] = []
    for k, rid in enumerate(members_raw):
        if isinstance(rid, bool) or not isinstance(rid, int) or rid == anchor:
            raise ScenarioError(
                node.source,
                f"{node.field('members')}[{k}]",
                "expected the id of a follower of this formation",
            )
        members.append(rid)
    if len(set(members)) != len(members):
        raise node.error("members", "a robot is listed twice")
    offset = node.vector("offset", 2, [0.0, 0.0], limit=lim.MAX_COORDINATE)
    assign = node.string("assign", assign_default, choices=("fixed", "optimal"))
    ox, oy = offset
    slots = [(x + ox, y + oy) for x, y in shape_points(shape, len(members), spacing)]
    if assign == "optimal" and members:
        positions = [starts.get(m, (0.0, 0.0)) for m in members]
        perm = assign_slots_plain(positions, world_points(anchor_pose, slots))
        slots = [slots[k] for k in perm]
    return {rid: (float(x), float(y)) for rid, (x, y) in zip(members, slots, strict=True)}


def assign_slots_plain(
    positions: Sequence[tuple[float, float]], targets: Sequence[tuple[float, float]]
) -> list[int]:
    """:func:`~gcf_mesh.core.formations.assign_slots`: robot ``k`` to target ``perm[k]``,
    in plain Python for the formations a robot process parses (the same assignment,
    :mod:`gcf_mesh.core.assignment`), with scipy for larger ones."""
    if len(positions) > PURE_MAX:
        from gcf_mesh.core.formations import assign_slots

        return [int(k) for k in assign_slots(positions, targets)]
    # The cost as assign_slots computes it: dx ** 2 + dy ** 2 (numpy squares by multiplying).
    cost = [
        [(px - tx) * (px - tx) + (py - ty) * (py - ty) for tx, ty in targets]
        for px, py in positions
    ]
    return min_cost_assignment(cost)


def read_path(node: Fields) -> PathSpec:
    kind = node.string("type", choices=("circle", "line", "goal", "waypoints"))
    spec: PathSpec
    speed = {"ge": -lim.MAX_SPEED, "le": lim.MAX_SPEED}
    if kind == "circle":
        spec = CirclePath(
            node.number("v", **speed),
            node.number("omega", ge=-lim.MAX_TURN_RATE, le=lim.MAX_TURN_RATE),
        )
    elif kind == "line":
        spec = LinePath(node.number("v", **speed))
    else:
        m = node.number("m", 0.0, ge=0, le=lim.MAX_SPEED)
        k = node.number("k", 0.5, ge=0, le=lim.MAX_GAIN)
        k_heading = node.number("k_heading", 1.0, gt=0, le=lim.MAX_GAIN)
        tolerance = node.number("tolerance", 0.1, gt=0, le=lim.MAX_COORDINATE)
        if kind == "goal":
            x, y = node.vector("point", 2, limit=lim.MAX_COORDINATE)
            spec = GoalPath((x, y), m, k, k_heading, tolerance)
        else:
            if len(node.seq("points")) > lim.MAX_WAYPOINTS:
                beyond_bound(
                    node.error("points", f"expected at most {lim.MAX_WAYPOINTS} waypoints")
                )
            pts = []
            for where, item in items_of(node, "points"):
                x, y = read_vector(node.source, where, item, 2, lim.MAX_COORDINATE)
                pts.append((x, y))
            if not pts:
                raise node.error("points", "expected at least one waypoint")
            loop = node.boolean("loop", False)
            spec = WaypointPath(tuple(pts), m, k, k_heading, tolerance, loop)
    node.done()
    return spec


def read_link(node: Fields, base: LinkConfig) -> LinkConfig:
    burst: GilbertElliott | None = base.burst
    if node.has("burst"):
        b = node.node("burst")
        burst = GilbertElliott(
            p_good_to_bad=b.number("p_good_to_bad", ge=0, le=1),
            p_bad_to_good=b.number("p_bad_to_good", ge=0, le=1),
            loss_good=b.number("loss_good", 0.0, ge=0, le=1),
            loss_bad=b.number("loss_bad", 1.0, ge=0, le=1),
        )
        b.done()
    return LinkConfig(
        latency=node.number("latency", base.latency, ge=0, le=lim.MAX_LATENCY),
        jitter=node.number("jitter", base.jitter, ge=0, le=lim.MAX_LATENCY),
        jitter_dist=node.string("jitter_dist", base.jitter_dist, choices=("normal", "uniform")),  # type: ignore[arg-type]
        loss=node.number("loss", base.loss, ge=0, le=1),
        burst=burst,
    )


def read_network(
    top: Fields, ids: set[int], hears: Callable[[int, int], bool], index: Mapping[int, int]
) -> NetworkSpec:
    """The ``network`` section; ``hears(i, j)``: robot index ``i`` hears index ``j`` (a
    link between robots must be an edge of the topology)."""
    net = top.opt_node("network")
    default = read_link(net.opt_node("default"), LinkConfig())
    overrides: dict[tuple[int | str, int | str], LinkConfig] = {}
    for where, item in items_of(net, "links", []):
        node = Fields(top.source, where, item)
        ends: list[int | str] = []
        for key in ("from", "to"):
            value = node.raw(key)
            if value != PLANT and (type(value) is not int or value not in ids):
                raise node.error(key, f"expected a robot id or {PLANT!r}, got {shown(value)}")
            ends.append(value)
        src, dst = ends
        if PLANT in ends:
            if src == dst:
                raise node.error("to", "a link joins two different nodes")
        elif not hears(index[int(dst)], index[int(src)]):
            raise node.error("to", f"robot {dst} does not hear robot {src} in the topology")
        overrides[(src, dst)] = read_link(node, default)
        node.done()
    receiver = read_receiver(net.node("receiver"), None) if net.has("receiver") else None
    receivers: dict[int, ReceiverConfig] = {}
    for where, item in items_of(net, "receivers", []):
        node = Fields(top.source, where, item)
        rid = node.raw("robot")
        if type(rid) is not int or rid not in ids:
            raise node.error("robot", f"expected a robot id, got {shown(rid)}")
        if rid in receivers:
            raise node.error("robot", f"robot {rid} has a receiver already")
        receivers[rid] = read_receiver(node, receiver)
    net.done()
    return NetworkSpec(default, overrides, receiver, receivers)


def read_receiver(node: Fields, base: ReceiverConfig | None) -> ReceiverConfig:
    """A receive capacity (``network.receiver``, or one of ``network.receivers``, whose
    unset fields are ``base``'s)."""
    config = ReceiverConfig(
        capacity=node.number(
            "capacity", ... if base is None else base.capacity, gt=0, le=MAX_CAPACITY
        ),
        queue=node.integer("queue", ... if base is None else base.queue, ge=0, le=MAX_QUEUE),
    )
    node.done()
    return config


def read_time(top: Fields) -> tuple[float, float, float]:
    """The ``time`` section: ``dt``, ``physics_dt`` (a divisor of dt) and ``duration`` [s]."""
    time = top.node("time")
    dt = time.number("dt", ge=lim.MIN_DT, le=lim.MAX_DT)
    physics_dt = time.number("physics_dt", dt, ge=lim.MIN_DT)
    duration = time.number("duration", gt=0, le=lim.MAX_DURATION)
    ratio = dt / physics_dt
    if abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
        raise time.error("physics_dt", f"expected a divisor of dt = {dt:g}, got {physics_dt:g}")
    if round(ratio) > lim.MAX_SUBSTEPS:
        beyond_bound(
            time.error(
                "physics_dt",
                f"expected at most {lim.MAX_SUBSTEPS} physics steps per dt, got {round(ratio)}",
            )
        )
    if duration < dt:
        raise time.error("duration", f"expected at least one step of dt = {dt:g}")
    if round(duration / dt) > lim.MAX_TICKS:
        beyond_bound(
            time.error(
                "duration",
                f"expected at most {lim.MAX_TICKS} ticks of dt = {dt:g} s, got "
                f"{round(duration / dt)}",
            )
        )
    time.done()
    return dt, physics_dt, duration


def read_convergence(top: Fields) -> tuple[float, float | None]:
    """The ``convergence`` section: ``tolerance`` [m] and the optional ``hold`` [s]."""
    conv = top.node("convergence")
    tolerance = conv.number("tolerance", gt=0, le=lim.MAX_COORDINATE)
    hold_raw = conv.raw("hold", None)
    hold = None if hold_raw is None else conv.number("hold", ge=0, le=lim.MAX_DURATION)
    conv.done()
    return tolerance, hold


def read_clock(top: Fields, dt: float) -> ClockSpec:
    """The optional ``clock`` section; a realtime clock may not tick faster than
    :data:`~gcf_mesh.limits.MIN_WALL_TICK` of wall time (``dt / time_scale``)."""
    clk = top.opt_node("clock")
    clock = ClockSpec(
        mode=clk.string("mode", "realtime", choices=("realtime", "lockstep")),  # type: ignore[arg-type]
        time_scale=clk.number("time_scale", 1.0, ge=lim.MIN_TIME_SCALE, le=lim.MAX_TIME_SCALE),
    )
    if clock.mode == "realtime" and dt / clock.time_scale < lim.MIN_WALL_TICK * (1 - 1e-9):
        beyond_bound(
            clk.error(
                "time_scale",
                f"expected at most dt / {lim.MIN_WALL_TICK:g} s = "
                f"{dt / lim.MIN_WALL_TICK:g} (a wall-clock tick of at least "
                f"{lim.MIN_WALL_TICK * 1e3:g} ms), got {clock.time_scale:g}",
            )
        )
    clk.done()
    return clock


def read_starts(top: Fields) -> StartRegion | None:
    """The optional ``starts`` section, ``{region: [xmin, xmax, ymin, ymax], min_spacing}``
    (``min_spacing`` [m] defaults to 1): where a study's random start poses are drawn."""
    if not top.has("starts"):
        return None
    node = top.node("starts")
    region = node.vector("region", 4, limit=lim.MAX_COORDINATE)
    if not (region[0] < region[1] and region[2] < region[3]):
        raise node.error(
            "region",
            f"expected [xmin, xmax, ymin, ymax] with xmin < xmax and ymin < ymax, "
            f"got {list(region)}",
        )
    spacing = node.number("min_spacing", 1.0, ge=0, le=lim.MAX_COORDINATE)
    node.done()
    return StartRegion((region[0], region[1], region[2], region[3]), spacing)


def read_max_age(node: Fields, dt: float) -> float:
    """``max_age`` [s], how old a pose or neighbour state may be and still be used: at least
    a control period, since a state is a tick old when it is used, so a shorter max_age would
    have every robot (and the plant) find everything stale under ``up``."""
    return node.number("max_age", 0.5, ge=dt, le=lim.MAX_AGE)


def read_name(top: Fields) -> tuple[str, str, int]:
    """``name`` (checked), ``description`` and ``seed``."""
    return (
        top.name("name"),
        top.string("description", ""),
        top.integer("seed", 0, ge=0, le=lim.MAX_SEED),
    )


# --- What every law's file has ---------------------------------------------------------------


@dataclass(frozen=True)
class RunHead:
    """The fields every law's file opens with, read once for every law
    (:func:`read_run_head`): the :class:`~gcf_mesh.scenario.model.RunSpec` fields a law's
    builder passes on as they are (:meth:`spec_fields`), and ``farthest``, how far [m] any
    robot could get from the origin within the run."""

    name: str
    description: str
    seed: int
    dt: float
    physics_dt: float
    duration: float
    tolerance: float
    hold: float | None
    starts: StartRegion | None
    d: float
    robots: tuple[Robot, ...]
    farthest: float

    def spec_fields(
        self,
        source: str,
        text: str,
        network: NetworkSpec,
        clock: ClockSpec,
        feasibility: Feasibility,
    ) -> dict[str, Any]:
        """The keyword arguments of every :class:`~gcf_mesh.scenario.model.RunSpec`, with
        the sections read after the law's own (the network depends on whom robots hear)."""
        return {
            "name": self.name,
            "description": self.description,
            "source": source,
            "text": text,
            "seed": self.seed,
            "dt": self.dt,
            "physics_dt": self.physics_dt,
            "duration": self.duration,
            "tolerance": self.tolerance,
            "hold": self.hold,
            "d": self.d,
            "robots": self.robots,
            "network": network,
            "clock": clock,
            "starts": self.starts,
            "feasibility": feasibility,
        }


def read_run_head(top: Fields, min_d: float = 0.0) -> RunHead:
    """Name, time, convergence, random starts, ``d`` (at least ``min_d`` [m]) and the robots,
    checked for a run the runtime can carry (:func:`check_run_size`)."""
    name, description, seed = read_name(top)
    dt, physics_dt, duration = read_time(top)
    tolerance, hold = read_convergence(top)
    starts = read_starts(top)
    d = top.number("d", 0.01, ge=min_d, le=lim.MAX_AXLE_OFFSET)
    robots = read_robots(top)
    farthest = check_run_size(top.source, robots, d, dt, duration)
    return RunHead(
        name, description, seed, dt, physics_dt, duration, tolerance, hold, starts, d, robots,
        farthest,
    )  # fmt: skip
