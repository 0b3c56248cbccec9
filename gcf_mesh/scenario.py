"""Scenario files: YAML in, a frozen, validated :class:`RunSpec` out.

What every law's file has (robots, time, convergence, network, clock) is read here, and so
is the leader-follower formation task (groups, leader, slots, topology) that GCF, Kanayama
and l-psi share; each law reads its own section (:mod:`gcf_mesh.laws`), with the field reader
of :mod:`gcf_mesh.fields`.

Every problem raises :class:`~gcf_mesh.errors.ScenarioError` naming the file, the field (a
path such as ``robots[2].pose``) and what was expected. Unknown keys are errors, so a typo
never silently falls back to a default. The README's "Scenario files" section documents the
schema; ``configs/`` holds the paper's cases.
"""

from __future__ import annotations

import itertools
import math
from abc import ABC, abstractmethod
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from functools import cached_property, lru_cache
from typing import TYPE_CHECKING, Any, ClassVar, Literal

from gcf_mesh import limits as lim
from gcf_mesh.core.assignment import PURE_MAX, min_cost_assignment
from gcf_mesh.core.graph import (
    grouped_neighbours,
    nearest_graph,
    range_connecting_radius,
    range_graph,
    spanning_roots,
    star_neighbours,
)
from gcf_mesh.core.shapes import SHAPES, shape_points, world_points
from gcf_mesh.errors import ScenarioError
from gcf_mesh.fields import (
    Fields,
    beyond_bound,
    items_of,
    kind_of,
    parse_yaml,
    printable,
    read_number,
    read_vector,
    shown,
)
from gcf_mesh.netem import GilbertElliott, LinkConfig, ReceiverConfig
from gcf_mesh.netem.queue import MAX_CAPACITY, MAX_QUEUE

if TYPE_CHECKING:
    import numpy as np
    from numpy.typing import NDArray

    from gcf_mesh.core.topology import Topology

__all__ = [
    "LEADERS",
    "RELATIVE_SLACK",
    "TOPOLOGY_MODES",
    "CirclePath",
    "ClockSpec",
    "ControllerReader",
    "ControllerSpec",
    "GoalPath",
    "Group",
    "LinePath",
    "NetworkSpec",
    "PathSpec",
    "Robot",
    "RunSpec",
    "Scenario",
    "Shortfall",
    "StartRegion",
    "Switch",
    "WaypointPath",
    "check_feasible",
    "formation_from_data",
    "formations_in_force",
    "moved_by",
    "path_motions",
    "read_feasibility",
    "read_max_age",
    "read_robots",
    "read_starts",
    "shortfall_message",
    "slot_field",
    "slot_shortfalls",
    "switch_formation",
    "switch_moves",
]

PLANT = "plant"
"""Name of the plant emulator in link names and network overrides."""

LEADERS = "leaders"
"""What a ``schedule`` entry (or ``gcf-mesh formation --group``) names to switch the
leaders' formation (``leaders_formation``) rather than a group's."""

TOPOLOGY_MODES = ("grouped", "flat", "explicit", "star", "nearest", "range")
"""What ``topology.mode`` may be (README, *The model*): Eq. 15's groups, one flat group,
the file's matrix, or a graph without grouping: the star, each robot's ``k`` nearest at
the start, or whoever is within ``radius`` m (changing as robots move)."""

TopologyMode = Literal["grouped", "flat", "explicit", "star", "nearest", "range"]

Feasibility = Literal["error", "warn"]
"""What validation does with a robot whose slot needs more speed or turn rate than its
limits (``feasibility``): refuse the file, or let it run saturated with a warning."""

FEASIBILITY = ("error", "warn")

MAX_SWITCHES = 100
"""Entries a ``schedule`` may hold: every node of a lockstep run (and ``sim``) holds the
formation after each, a membership of up to :data:`~gcf_mesh.limits.MAX_ROBOTS` robots."""


# --- The frozen result ---------------------------------------------------------------------


@dataclass(frozen=True)
class Robot:
    """A robot: user-facing ``id`` (> 0), start ``pose`` (x [m], y [m], theta [rad]) and
    input limits ``v_max`` [m/s], ``omega_max`` [rad/s].

    ``external``: its body moves outside the plant (a ROS 2 base that joined with
    ``robot --ros2``): the plant does not integrate it but republishes the pose its robot
    process measures (:class:`~gcf_mesh.messages.BodyPose`). Only joins make one."""

    id: int
    pose: tuple[float, float, float]
    v_max: float
    omega_max: float
    external: bool = False


@dataclass(frozen=True)
class Group:
    """A group of robots (Eq. 15): its ``name``, its ``leader`` id and all ``members``;
    ``shape`` and ``spacing`` [m] when its formation is a named shape (robots that join or
    leave re-plan it), else None and 0."""

    name: str
    leader: int
    members: tuple[int, ...]
    shape: str | None = None
    spacing: float = 0.0


@dataclass(frozen=True)
class CirclePath:
    """Leader drives at constant ``v`` [m/s] and ``omega`` [rad/s]."""

    v: float
    omega: float
    type: Literal["circle"] = "circle"


@dataclass(frozen=True)
class LinePath:
    """Leader drives straight at ``v`` [m/s]."""

    v: float
    type: Literal["line"] = "line"


@dataclass(frozen=True)
class GoalPath:
    """Eq. 14 to one goal point [m]."""

    point: tuple[float, float]
    m: float
    k: float
    k_heading: float
    tolerance: float
    type: Literal["goal"] = "goal"


@dataclass(frozen=True)
class WaypointPath:
    """Eq. 14 through waypoints [m] in turn."""

    points: tuple[tuple[float, float], ...]
    m: float
    k: float
    k_heading: float
    tolerance: float
    loop: bool
    type: Literal["waypoints"] = "waypoints"


PathSpec = CirclePath | LinePath | GoalPath | WaypointPath


@dataclass(frozen=True)
class ControllerSpec:
    """What every law's controller section gives: the law's name and how old [s] a pose or
    neighbour state may be before a robot stops using it. Each law extends it with its gains
    (:mod:`gcf_mesh.laws`)."""

    law: str
    max_age: float

    topologies: ClassVar[tuple[str, ...]] = TOPOLOGY_MODES
    """The ``topology.mode`` values the law can run (a law that follows one robot, not its
    neighbours' consensus, lists fewer)."""

    def metadata(self) -> dict[str, str]:
        """Law-specific ``key: value`` strings a recording's metadata carries."""
        return {}


ControllerReader = Callable[["Fields", float, float], ControllerSpec]
"""``read(section, dt, d)``: a formation law's ``controller`` section (its ``law`` key
already read) as its :class:`ControllerSpec`; ``dt`` [s] is the control period and ``d``
[m] the robots' off-axis distance (Eq. 19), for a law that needs one."""


@dataclass(frozen=True)
class ClockSpec:
    """How the distributed runtime keeps time: ``realtime`` (wall clock times
    ``time_scale``) or ``lockstep`` (the plant ticks when every command is in)."""

    mode: Literal["realtime", "lockstep"]
    time_scale: float


@dataclass(frozen=True)
class StartRegion:
    """Where ``gcf-mesh sweep --starts random`` draws start positions (the file's optional
    ``starts`` section): ``region`` ``(xmin, xmax, ymin, ymax)`` [m], every robot at least
    ``min_spacing`` [m] from every other. ``sim`` and ``up`` never read it: they run the
    file's poses."""

    region: tuple[float, float, float, float]
    min_spacing: float


@dataclass(frozen=True)
class NetworkSpec:
    """Link emulation: a ``default`` link and per-link overrides keyed by
    ``(from, to)``, where each end is a robot id or ``"plant"``."""

    default: LinkConfig
    overrides: Mapping[tuple[int | str, int | str], LinkConfig] = field(default_factory=dict)
    receiver: ReceiverConfig | None = None
    """Every robot's receive capacity over its incoming robot -> robot links (the
    ``network.receiver`` section, :mod:`gcf_mesh.netem.queue`); None: unlimited."""
    receivers: Mapping[int, ReceiverConfig] = field(default_factory=dict)
    """Per-robot receive capacities (``network.receivers``), by robot id, overriding
    :attr:`receiver`."""

    def receiver_of(self, robot_id: int) -> ReceiverConfig | None:
        """Robot ``robot_id``'s receive capacity; None: unlimited."""
        return self.receivers.get(robot_id, self.receiver)

    def link(self, source: int | str, target: int | str) -> LinkConfig:
        """The configuration of the directed link ``source -> target``."""
        return self.overrides.get((source, target), self.default)

    @property
    def ideal(self) -> bool:
        """True when no link delays or drops anything (the default and every override) and
        no receiver has a limited capacity."""
        return self.emulated_field() is None

    def emulated_field(self) -> str | None:
        """The scenario field of the first link setting that is not ideal (e.g.
        ``network.default.loss``, ``network.links[from 1 to 2].latency``), None if none is:
        what an error names when a command cannot emulate links."""
        named = [("network.default", self.default)] + [
            (f"network.links[from {src} to {dst}]", cfg)
            for (src, dst), cfg in self.overrides.items()
        ]
        for where, cfg in named:
            for key in ("latency", "jitter", "loss"):
                if getattr(cfg, key) != 0.0:
                    return f"{where}.{key}"
            if cfg.burst is not None:
                return f"{where}.burst"
        if self.receiver is not None:
            return "network.receiver.capacity"
        if self.receivers:
            return "network.receivers[0].capacity"
        return None


@dataclass(frozen=True, eq=False)
class RunSpec(ABC):
    """What every run needs whatever its formation law: robots, time, tolerance, the
    communication graph, link emulation, clock and the law's controller section. The plant,
    the launcher and the recorder need nothing more; :class:`Scenario` (the formation task
    of GCF, Kanayama and l-psi) and :class:`~gcf_mesh.laws.pfc.scenario.PfcScenario` add
    what their laws need, the graph among it (:attr:`adjacency`).

    Robot ``index`` is its position in :attr:`robots`; ``adjacency[i, j] > 0`` when robot
    ``i`` hears robot ``j``.

    Nothing here imports numpy until an array is asked for (:attr:`adjacency`,
    :meth:`start_poses`): a GCF robot process parses its scenario and finds whom it hears
    (:meth:`neighbours`) without it, and saves numpy's memory (README, *Benchmarks*).
    """

    name: str
    description: str
    source: str
    text: str
    seed: int
    dt: float
    physics_dt: float
    duration: float
    tolerance: float
    hold: float | None
    d: float
    robots: tuple[Robot, ...]
    network: NetworkSpec
    clock: ClockSpec
    controller: ControllerSpec
    starts: StartRegion | None = field(default=None, kw_only=True)
    """The file's ``starts`` section (random start poses for studies), if it has one."""
    feasibility: Feasibility = field(default="error", kw_only=True)
    """The file's ``feasibility``: ``error`` (default), a robot whose slot needs more than
    its limits is refused; ``warn``, it runs saturated and :attr:`warnings` says so."""
    warnings: tuple[str, ...] = field(default=(), kw_only=True)
    """What validation found and let run (``feasibility: warn``): one line each, printed on
    stderr by ``validate``, ``sim`` and ``up`` and carried in ``sim --json``."""

    @property
    def law(self) -> str:
        """The formation law's name (a key of :data:`gcf_mesh.laws.LAWS`)."""
        return self.controller.law

    @property
    def max_age(self) -> float:
        """How old [s] a pose or neighbour state may be and still be used."""
        return self.controller.max_age

    # Cached (the spec is frozen): the supervisor asks for every message it receives.
    @cached_property
    def ids(self) -> tuple[int, ...]:
        """Robot ids in index order."""
        return tuple(r.id for r in self.robots)

    @cached_property
    def _indices(self) -> dict[int, int]:
        return {rid: i for i, rid in enumerate(self.ids)}

    def index(self, robot_id: int) -> int:
        """Index of the robot with ``robot_id`` (``ValueError`` if there is none)."""
        try:
            return self._indices[robot_id]
        except KeyError:
            raise ValueError(f"{robot_id} is not a robot of {self.name}") from None

    @property
    @abstractmethod
    def adjacency(self) -> NDArray[np.float64]:
        """The communication graph ``(N, N)`` (read-only), ``adjacency[i, j] > 0`` when
        robot ``i`` hears robot ``j``."""

    @property
    def topology(self) -> Topology:
        """The communication graph over robot indices."""
        from gcf_mesh.core.topology import Topology

        return Topology(self.adjacency)

    def neighbours(self, robot_id: int) -> tuple[int, ...]:
        """Ids of the robots ``robot_id`` hears."""
        import numpy as np

        i = self.index(robot_id)
        return tuple(self.robots[j].id for j in np.flatnonzero(self.adjacency[i]))

    def start_poses(self) -> NDArray[np.float64]:
        """Start poses ``(3, N)``."""
        import numpy as np

        return np.array([r.pose for r in self.robots], dtype=float).T

    @property
    def steps(self) -> int:
        """Number of control steps in :attr:`duration`."""
        return round(self.duration / self.dt)

    @property
    def substeps(self) -> int:
        """Physics steps per control step."""
        return round(self.dt / self.physics_dt)


@dataclass(frozen=True)
class Switch:
    """A formation switch: from control tick ``tick`` on, group ``group`` (or, for
    :data:`LEADERS`, the leaders' formation) takes ``formation``, a formation section as
    ``groups[].formation`` has it (already validated; :func:`switch_formation` applies it to
    the membership in force). ``where`` names it in errors (``schedule[1].formation``)."""

    tick: int
    group: str
    formation: Mapping[str, Any]
    where: str = "formation"


@dataclass(frozen=True, eq=False)
class Scenario(RunSpec):
    """A validated scenario of the leader-follower formation task: groups, the path leader
    and its path, every robot's slot (its law's gains are in ``controller``).

    The communication graph (``topology_mode``) follows from the groups (Eq. 15,
    ``grouped`` or ``flat``), is the ``explicit`` matrix of the file (rows in index order;
    None otherwise), or is a graph without grouping: the ``star`` on the path leader, each
    robot's ``topology_k`` nearest at its start position (``nearest``), or whoever is within
    ``topology_radius`` m (``range``, which changes as robots move). Whom a robot hears
    (:meth:`neighbours`, :meth:`weights`) is found without building the matrix; under
    ``range`` that is everyone it may hear (a robot subscribes to every robot and uses
    those in range, :func:`~gcf_mesh.core.graph.in_range`), and :attr:`adjacency` is the
    graph at the start poses.
    """

    groups: tuple[Group, ...]
    path_leader: int
    path: PathSpec
    slots: Mapping[int, tuple[float, float]]
    topology_mode: TopologyMode
    explicit: tuple[tuple[float, ...], ...] | None = None
    schedule: tuple[Switch, ...] = ()
    """Formation switches in tick order (the file's ``schedule``): see
    :func:`formations_in_force`."""
    path_index: int = 0
    """Where a path law with state starts (a waypoint path: the target's index): 0 but in
    the membership a path-leader failover made, where the successor takes the path over
    from its lost leader (:func:`gcf_mesh.membership.plan_failover`)."""
    topology_k: int | None = None
    """``nearest``: how many nearest robots each robot hears (at most one fewer than there
    are robots: after robots left, all of them); None under every other mode."""
    topology_radius: float | None = None
    """``range``: how far [m] a robot hears; None under every other mode."""

    def group_of(self, robot_id: int) -> Group:
        """The group ``robot_id`` belongs to."""
        return next(g for g in self.groups if robot_id in g.members)

    def _block_args(self) -> tuple[list[list[int]], list[int], int]:
        return _blocks(self.topology_mode, self.groups, self._indices, self.path_leader)

    def _start_points(self) -> list[tuple[float, float]]:
        return [(r.pose[0], r.pose[1]) for r in self.robots]

    @cached_property
    def _nearest(self) -> tuple[list[list[int]], list[tuple[int, int]]]:
        """The ``nearest`` graph's rows and added edges (indices), computed once."""
        k = min(self.topology_k or 1, len(self.robots) - 1)
        return nearest_graph(self._start_points(), k, self.index(self.path_leader), list(self.ids))

    @property
    def added_edges(self) -> tuple[tuple[int, int], ...]:
        """``nearest``: the edges ``(i, j)`` by id (robot ``i`` hears robot ``j``) added to
        the k-nearest graph so that the path leader reaches everyone; () otherwise."""
        if self.topology_mode != "nearest":
            return ()
        ids = self.ids
        return tuple((ids[i], ids[j]) for i, j in self._nearest[1])

    @property
    def topology_changes(self) -> bool:
        """True when the graph changes during the run (``range``): :attr:`adjacency` is then
        the graph at the start poses."""
        return self.topology_mode == "range"

    @property
    def topology_label(self) -> str:
        """The mode with its parameter, for people: ``nearest (k = 3)``, ``range (r = 6 m)``."""
        if self.topology_mode == "nearest":
            return f"nearest (k = {self.topology_k})"
        if self.topology_mode == "range":
            return f"range (r = {self.topology_radius:g} m)"
        return self.topology_mode

    @cached_property
    def adjacency(self) -> NDArray[np.float64]:
        import numpy as np

        from gcf_mesh.core import topology as tp

        mode, n, lead = self.topology_mode, len(self.robots), self.index(self.path_leader)
        if self.explicit is not None:
            a = np.array(self.explicit, dtype=float)
        elif mode == "star":
            a = tp.star_adjacency(lead, n)
        elif mode == "nearest":
            a = np.zeros((n, n))
            for i, heard in enumerate(self._nearest[0]):
                a[i, heard] = 1.0
        elif mode == "range":
            assert self.topology_radius is not None
            a = tp.range_adjacency(self._start_points(), self.topology_radius, lead)
        else:
            a = tp.grouped_adjacency(*self._block_args(), n)
        a.setflags(write=False)
        return a

    def neighbours(self, robot_id: int) -> tuple[int, ...]:
        """Ids of the robots ``robot_id`` hears, in index order (the nonzero entries of its
        row of :attr:`adjacency`; under ``range``, every robot it may hear)."""
        return tuple(self.weights(robot_id))

    def weights(self, robot_id: int) -> dict[int, float]:
        """``a_ij`` of every robot ``j`` that ``robot_id`` hears, by id in index order: its
        row of :attr:`adjacency` without the zeros (1 in every graph but ``explicit``);
        under ``range``, every other robot (the path leader: none), whose states it then
        uses when they are in range."""
        i = self.index(robot_id)
        ids = self.ids
        mode = self.topology_mode
        if self.explicit is not None:
            return {ids[j]: w for j, w in enumerate(self.explicit[i]) if w != 0}
        lead = self.index(self.path_leader)
        heard: Sequence[int]
        if mode == "star":
            heard = star_neighbours(lead, i)
        elif mode == "nearest":
            heard = self._nearest[0][i]
        elif mode == "range":
            heard = [] if i == lead else [j for j in range(len(ids)) if j != i]
        else:
            heard = grouped_neighbours(*self._block_args(), i)
        return dict.fromkeys((ids[j] for j in heard), 1.0)

    def slot_array(self) -> NDArray[np.float64]:
        """Slots ``(N, 2)`` [m] in index order, formation frame, path leader at the origin."""
        import numpy as np

        return np.array([self.slots[i] for i in self.ids], dtype=float)


# --- Sections ------------------------------------------------------------------------------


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


def _groups(top: Fields, ids: set[int]) -> tuple[list[Group], list[Fields]]:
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


def _formation(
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
            slots.update(_shape(part, anchor, None, starts, anchor_pose, assign))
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
        slots.update(_shape(node, anchor, list(followers), starts, anchor_pose, assign))
    node.done()
    placed = set(slots)
    for rid in followers:
        if rid not in placed:
            raise node.error("members" if node.has("parts") else "", f"robot {rid} has no slot")
    for rid in placed - set(followers):
        raise node.error("members", f"robot {rid} is not a follower of this formation")
    if _has_close_pair([(0.0, 0.0), *slots.values()], 1e-6):
        raise node.error("", "two robots were given the same slot")
    return slots


def _has_close_pair(points: Sequence[tuple[float, float]], gap: float) -> bool:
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


def _check_slots(node: Fields, slots: Mapping[int, tuple[float, float]], farthest: float) -> None:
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


def _shape(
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
        perm = _assign(positions, world_points(anchor_pose, slots))
        slots = [slots[k] for k in perm]
    return {rid: (float(x), float(y)) for rid, (x, y) in zip(members, slots, strict=True)}


def _assign(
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


def _path(node: Fields) -> PathSpec:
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


def _link(node: Fields, base: LinkConfig) -> LinkConfig:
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
    default = _link(net.opt_node("default"), LinkConfig())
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
        overrides[(src, dst)] = _link(node, default)
        node.done()
    receiver = _receiver(net.node("receiver"), None) if net.has("receiver") else None
    receivers: dict[int, ReceiverConfig] = {}
    for where, item in items_of(net, "receivers", []):
        node = Fields(top.source, where, item)
        rid = node.raw("robot")
        if type(rid) is not int or rid not in ids:
            raise node.error("robot", f"expected a robot id, got {shown(rid)}")
        if rid in receivers:
            raise node.error("robot", f"robot {rid} has a receiver already")
        receivers[rid] = _receiver(node, receiver)
    net.done()
    return NetworkSpec(default, overrides, receiver, receivers)


def _receiver(node: Fields, base: ReceiverConfig | None) -> ReceiverConfig:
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


# --- The whole file ------------------------------------------------------------------------


def formation_from_data(
    data: Any, text: str, source: str, controllers: Mapping[str, ControllerReader]
) -> Scenario:
    """The formation scenario of ``data`` (the YAML ``text`` already parsed by
    :func:`~gcf_mesh.fields.parse_yaml`), its ``controller`` section read by the reader of
    the law it names (``controllers``: law name -> reader; :func:`gcf_mesh.laws.parse_scenario`
    passes every formation law's)."""
    top = Fields(source, "", data)
    try:
        return _build(top, text, controllers)
    except ValueError as exc:
        if isinstance(exc, ScenarioError):
            raise
        # A core-level check (e.g. LinkConfig) that the readers above did not pre-empt.
        raise ScenarioError(source, "", printable(str(exc))) from None


def _build(top: Fields, text: str, controllers: Mapping[str, ControllerReader]) -> Scenario:
    src = top.source
    name, description, seed = read_name(top)
    dt, physics_dt, duration = read_time(top)
    tolerance, hold = read_convergence(top)
    start_region = read_starts(top)

    d = top.number("d", 0.01, ge=0, le=lim.MAX_AXLE_OFFSET)
    robots = read_robots(top)
    farthest = check_run_size(src, robots, d, dt, duration)
    ids = {r.id for r in robots}
    index = {r.id: i for i, r in enumerate(robots)}
    starts = {r.id: (r.pose[0], r.pose[1]) for r in robots}
    groups, formation_nodes = _groups(top, ids)

    leader_node = top.node("leader")
    topo = top.opt_node("topology")
    mode = topo.string("mode", "grouped", choices=TOPOLOGY_MODES)
    n = len(robots)
    k, radius = _topology_parameters(topo, mode, n)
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
        path_leader = robots[_most_heard(explicit)].id
    else:
        path_leader = groups[0].leader
    if path_leader not in group_leaders:
        raise leader_node.error("id", f"robot {path_leader} is not the leader of any group")
    path = _path(leader_node.node("path"))
    leader_node.done()

    # Slots: group leaders relative to the path leader, then followers relative to theirs.
    leader_pose = robots[index[path_leader]].pose
    others = [g for g in group_leaders if g != path_leader]
    slots: dict[int, tuple[float, float]] = {path_leader: (0.0, 0.0)}
    if others:
        lf = top.node("leaders_formation")
        slots.update(_formation(lf, path_leader, others, starts, leader_pose))
        _check_slots(lf, slots, farthest)
    elif top.has("leaders_formation"):
        raise top.error("leaders_formation", "needs at least two groups")
    for gi, (group, fnode) in enumerate(zip(groups, formation_nodes, strict=True)):
        base = slots[group.leader]
        followers = [m for m in group.members if m != group.leader]
        anchor_pose = (*world_points(leader_pose, [base])[0], leader_pose[2])
        rel = _formation(fnode, group.leader, followers, starts, anchor_pose)
        shape = fnode.data.get("shape")
        if isinstance(shape, str) and "offset" not in fnode.data:  # validated just above
            groups[gi] = replace(group, shape=shape, spacing=float(fnode.data["spacing"]))
        for rid, (x, y) in rel.items():
            slots[rid] = (base[0] + x, base[1] + y)
        _check_slots(fnode, {rid: slots[rid] for rid in rel}, farthest)

    hears: Callable[[int, int], bool]
    lead = index[path_leader]
    points = [(r.pose[0], r.pose[1]) for r in robots]
    if mode == "star":
        hears = lambda i, j: i != lead and j == lead  # noqa: E731
    elif mode == "nearest":
        assert k is not None
        hears = _nearest_hears(points, k, lead, [r.id for r in robots])
    elif mode == "range":
        assert radius is not None
        # A link override may name any pair a follower could hear as robots move.
        hears = lambda i, j: i != lead and i != j  # noqa: E731
        _check_range_start(src, points, radius, lead, robots)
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
        blocks, leaders, lead = _blocks(mode, groups, index, path_leader)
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
        name=name,
        description=description,
        source=src,
        text=text,
        seed=seed,
        dt=dt,
        physics_dt=physics_dt,
        duration=duration,
        tolerance=tolerance,
        hold=hold,
        d=d,
        robots=robots,
        groups=tuple(groups),
        path_leader=path_leader,
        path=path,
        slots=slots,
        topology_mode=mode,  # type: ignore[arg-type]
        explicit=explicit,
        topology_k=k,
        topology_radius=radius,
        controller=controller,
        network=network,
        clock=clock,
        starts=start_region,
        feasibility=feasibility,
    )
    # Every formation of the run, the file's and each one its schedule switches to, must
    # be one its robots can hold (README, *Scenario files*: feasibility).
    spec = check_feasible(spec)
    if schedule_given:
        switches, current = _schedule(top, schedule_raw, spec)
        spec = replace(spec, schedule=switches, warnings=current.warnings)
    return spec


# --- Feasibility: can every robot hold its slot? --------------------------------------------


RELATIVE_SLACK = 1e-9
"""A slot needs more than a limit only beyond this share of it: a slot at exactly the
limit (up to rounding) passes."""


@dataclass(frozen=True)
class Shortfall:
    """A robot whose slot needs more than its limits on the leader's path
    (:func:`slot_shortfalls`): ``speed`` [m/s] and ``turn`` [rad/s] needed, against its
    ``v_max`` and ``omega_max``."""

    robot: int
    slot: tuple[float, float]
    speed: float
    v_max: float
    turn: float
    omega_max: float

    @property
    def ratio(self) -> float:
        """How far beyond its limits the worse of the two needs is (``> 1``)."""
        return max(self.speed / self.v_max, self.turn / self.omega_max)


def path_motions(s: Scenario) -> list[tuple[float, float]]:
    """The path leader's steady inputs ``(v [m/s], omega [rad/s])`` on ``s``'s path, within
    its limits (it drives saturated, and the slots move with what it drives): a circle's
    ``(v, omega)``, a line's ``(v, 0)``; a goal or waypoint path drives straight between
    its turns at up to ``m + k D`` (``D`` the longest leg, from the leader's start on), its
    turns at the points being transients of the reference (README, *Scenario files*)."""
    lead = s.robots[s.index(s.path_leader)]
    p = s.path
    if isinstance(p, CirclePath):
        return [(_clip(p.v, lead.v_max), _clip(p.omega, lead.omega_max))]
    if isinstance(p, LinePath):
        return [(_clip(p.v, lead.v_max), 0.0)]
    points = [p.point] if isinstance(p, GoalPath) else list(p.points)
    here = [(lead.pose[0], lead.pose[1]), *points]
    if isinstance(p, WaypointPath) and p.loop:
        here.append(points[0])
    leg = max(math.hypot(bx - ax, by - ay) for (ax, ay), (bx, by) in itertools.pairwise(here))
    return [(min(p.m + p.k * leg, lead.v_max), 0.0)]


def _clip(value: float, bound: float) -> float:
    return max(-bound, min(bound, value))


def slot_shortfalls(s: Scenario) -> list[Shortfall]:
    """The robots of ``s`` whose slot needs more forward speed or turn rate than their
    limits to be held while the formation follows the path (:func:`path_motions`,
    :func:`~gcf_mesh.core.feasibility.slot_demands`), worst first (ties by id). Plain
    Python: every robot process validates its scenario."""
    from gcf_mesh.core.feasibility import slot_demands

    motions = path_motions(s)
    demands = slot_demands([s.slots[r.id] for r in s.robots], motions, s.d)
    out = []
    for r, (speed, turn) in zip(s.robots, demands, strict=True):
        over_v = speed > r.v_max * (1.0 + RELATIVE_SLACK)
        over_w = turn > r.omega_max * (1.0 + RELATIVE_SLACK)
        if over_v or over_w:
            out.append(Shortfall(r.id, s.slots[r.id], speed, r.v_max, turn, r.omega_max))
    out.sort(key=lambda f: (-f.ratio, f.robot))
    return out


def slot_field(s: Scenario, robot_id: int) -> str:
    """The field that places ``robot_id``'s slot: ``leaders_formation`` for a group leader,
    its group's ``groups[i].formation`` for a follower (relative to its group leader's
    slot)."""
    g = s.group_of(robot_id)
    if g.leader == robot_id:
        return "leaders_formation" if robot_id != s.path_leader else "leader"
    return f"groups[{s.groups.index(g)}].formation"


def _limit_field(s: Scenario, robot_id: int, key: str) -> str | None:
    """Where ``robot_id``'s ``key`` (``v_max``, ``omega_max``) comes from in the file's
    text (None for a robot the file does not have: one that joined)."""
    found = _robot_keys(s.text, s.source).get(robot_id)
    if found is None:
        return None
    k, keys = found
    return f"robots[{k}].{key}" if key in keys else f"robot_defaults.{key}"


@lru_cache(maxsize=4)
def _robot_keys(text: str, source: str) -> dict[int, tuple[int, frozenset[str]]]:
    """Each robot of the file ``text`` by id: its index in ``robots`` and the keys it sets
    (parsed once: every formation a schedule switches to may ask)."""
    try:
        items = parse_yaml(text, source)["robots"]
        return {item["id"]: (k, frozenset(item)) for k, item in enumerate(items) if "id" in item}
    except (ScenarioError, KeyError, TypeError, AttributeError):
        return {}


def _down(x: float) -> float:
    """``x > 0`` rounded down to three significant digits (a bound a user may copy)."""
    scale = 10.0 ** (math.floor(math.log10(x)) - 2)
    return math.floor(x / scale * (1 + 1e-12)) * scale


def _up(x: float) -> float:
    """``x > 0`` rounded up to three significant digits."""
    scale = 10.0 ** (math.floor(math.log10(x)) - 2)
    return math.ceil(x / scale * (1 - 1e-12)) * scale


def path_words(s: Scenario) -> str:
    """``s``'s path for people: ``leader.path (circle, 1 m/s at 0.05 rad/s)``."""
    p = s.path
    v, w = path_motions(s)[0]
    if isinstance(p, CirclePath | LinePath):
        given = (p.v, p.omega if isinstance(p, CirclePath) else 0.0)
        clipped = ", within the path leader's limits" if (v, w) != given else ""
        turn = f" at {w:g} rad/s" if isinstance(p, CirclePath) else ""
        return f"leader.path ({p.type}, {v:g} m/s{turn}{clipped})"
    return f"leader.path ({p.type}, driving straight at up to {v:.3g} m/s)"


def shortfall_message(s: Scenario, found: Sequence[Shortfall], joined: bool = False) -> str:
    """What :func:`slot_shortfalls` found, for people: the worst robot, its slot, what it
    needs against its limit (and the field the limit comes from), how many others, and
    what to change."""
    from gcf_mesh.core.feasibility import turn_rate_limit

    f = found[0]
    needs, over = [], []
    if f.speed > f.v_max * (1.0 + RELATIVE_SLACK):
        where = _limit_field(s, f.robot, "v_max")
        needs.append(f"{f.speed:.3g} m/s")
        over.append(f"its v_max is {f.v_max:g} m/s" + (f" ({where})" if where else ""))
    if f.turn > f.omega_max * (1.0 + RELATIVE_SLACK):
        where = _limit_field(s, f.robot, "omega_max")
        needs.append(f"a turn rate of {f.turn:.3g} rad/s")
        over.append(f"its omega_max is {f.omega_max:g} rad/s" + (f" ({where})" if where else ""))
    x, y = f.slot
    text = (
        f"robot {f.robot}'s slot ({x:.3g}, {y:.3g}) m needs {' and '.join(needs)} to be held "
        f"on {path_words(s)}, but {' and '.join(over)}: it cannot keep its place, so the "
        "formation cannot converge"
    )
    if len(found) > 1:
        rest = ", ".join(f"{g.robot} at {g.speed:.3g} m/s" for g in found[1:4])
        more = ", ..." if len(found) > 4 else ""
        count = "1 other robot" if len(found) == 2 else f"{len(found) - 1} other robots"
        text += f" ({count} too: {rest}{more})"
    least = [f"v_max {_up(f.speed):g} m/s"] if f.speed > f.v_max else []
    least += [f"omega_max {_up(f.turn):g} rad/s"] if f.turn > f.omega_max else []
    if joined:  # the newcomer can change what it asks for, not the run's path
        return (
            f"{text}; expected a slot nearer the path leader (--slot) or another group "
            f"(--group), or a robot of at least {' and '.join(least)}"
        )
    hints = []
    v, w = path_motions(s)[0]
    if isinstance(s.path, CirclePath) and any(g.speed > g.v_max for g in found):
        caps = [
            turn_rate_limit(g.slot, v, g.v_max, s.d, 1.0 if w >= 0 else -1.0)
            for g in found
            if g.speed > g.v_max
        ]
        # nan (too fast even straight) compares False; a short slot's cap is finite.
        if all(0.0 < c < math.inf for c in caps):
            hints.append(f"leader.path.omega of at most {_down(min(caps)):g} rad/s")
    if any(g.speed > g.v_max for g in found) and abs(v) > min(g.v_max for g in found):
        hints.append(f"a leader speed of at most {min(g.v_max for g in found):g} m/s")
    if any(g.turn > g.omega_max for g in found) and isinstance(s.path, CirclePath):
        hints.append(f"leader.path.omega of at most {min(g.omega_max for g in found):g} rad/s")
    hints.append("a smaller formation (slots nearer the path leader)")
    hints.append(f"limits of at least {' and '.join(least)}")
    hints.append("`feasibility: warn` to run it anyway, saturated")
    return text + "; expected " + ", or ".join(hints)


def check_feasible(s: Scenario, where: str | None = None) -> Scenario:
    """Apply ``s``'s ``feasibility`` policy to :func:`slot_shortfalls`: ``error``, raise a
    :class:`ScenarioError` naming ``where`` (default: the worst robot's
    :func:`slot_field`); ``warn``, return ``s`` with the finding in its
    :attr:`~RunSpec.warnings`. ``s`` as it is when every slot can be held."""
    found = slot_shortfalls(s)
    if not found:
        return s
    at = where if where is not None else slot_field(s, found[0].robot)
    message = shortfall_message(s, found)
    if s.feasibility == "error":
        raise ScenarioError(s.source, at, message)
    line = f"{at}: {message.split('; expected ')[0]}; feasibility: warn, so it runs saturated"
    return s if line in s.warnings else replace(s, warnings=(*s.warnings, line))


def read_feasibility(top: Fields) -> Feasibility:
    """The optional top-level ``feasibility``: ``error`` (default) or ``warn``."""
    return top.string("feasibility", "error", choices=FEASIBILITY)  # type: ignore[return-value]


# --- Formation switching ---------------------------------------------------------------------


def _schedule(top: Fields, raw: Any, s: Scenario) -> tuple[tuple[Switch, ...], Scenario]:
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
    rel = _formation(node, anchor, moving, here, (0.0, 0.0, 0.0), "optimal")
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
    _check_slots(node, slots, farthest)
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


def _most_heard(rows: Sequence[Sequence[float]]) -> int:
    """The index of largest out-degree (column sum), ties to the lowest:
    :meth:`~gcf_mesh.core.topology.Topology.leader` of the matrix ``rows``."""
    n = len(rows)
    degrees = [sum(row[j] for row in rows) for j in range(n)]
    return max(range(n), key=degrees.__getitem__)


def _topology_parameters(topo: Fields, mode: str, n: int) -> tuple[int | None, float | None]:
    """``topology.k`` (``nearest``: an integer, ``1 <= k < robots``) and
    ``topology.radius`` (``range``: (0, 10^6] m); each is required by its mode and refused
    by the others."""
    k: int | None = None
    radius: float | None = None
    if mode == "nearest":
        k = topo.integer("k", ge=1)
        if k >= n:
            raise topo.error(
                "k",
                f"expected an integer < the number of robots ({n}): each robot hears its k "
                f"nearest others, got {k}",
            )
    elif topo.has("k"):
        raise topo.error("k", f"is only allowed with mode: nearest (mode is {mode})")
    if mode == "range":
        radius = topo.number("radius", gt=0, le=lim.MAX_COORDINATE)
    elif topo.has("radius"):
        raise topo.error("radius", f"is only allowed with mode: range (mode is {mode})")
    return k, radius


def _nearest_hears(
    points: Sequence[tuple[float, float]], k: int, lead: int, ids: Sequence[int]
) -> Callable[[int, int], bool]:
    """``hears(i, j)`` of the ``nearest`` graph, built when first asked (only a link
    override asks)."""
    rows: list[list[int]] = []

    def hears(i: int, j: int) -> bool:
        if not rows:
            rows.extend(nearest_graph(points, k, lead, ids)[0])
        return j in rows[i]

    return hears


def _check_range_start(
    src: str,
    points: Sequence[tuple[float, float]],
    radius: float,
    lead: int,
    robots: Sequence[Robot],
) -> None:
    """Refuse a ``range`` graph without a spanning tree rooted at the path leader at the
    start poses: a robot the leader's information cannot reach at the start would be
    driven by nothing the leader says (README, *The model*)."""
    rows = range_graph(points, radius, lead)
    succ: list[list[int]] = [[] for _ in rows]
    for i, heard in enumerate(rows):
        for j in heard:
            succ[j].append(i)
    if lead in spanning_roots(succ):
        return
    seen = {lead}
    frontier = [lead]
    while frontier:
        frontier = [i for j in frontier for i in succ[j] if i not in seen]
        seen.update(frontier)
    lost = next(r.id for i, r in enumerate(robots) if i not in seen)
    need = range_connecting_radius(points, lead)
    raise ScenarioError(
        src,
        "topology.radius",
        f"at the start poses robot {lost} is not reached by the path leader "
        f"{robots[lead].id} within {radius:g} m (no directed spanning tree rooted at it); "
        f"expected a radius of at least {need:.6g} m, the smallest that connects the start",
    )


def _blocks(
    mode: str, groups: Sequence[Group], index: Mapping[int, int], path_leader: int
) -> tuple[list[list[int]], list[int], int]:
    """A grouped or flat topology's graph as :func:`~gcf_mesh.core.topology.
    grouped_adjacency` takes it: the groups' member indices, their leaders' indices and the
    path leader's index (flat: one group of every robot, led by the path leader)."""
    lead = index[path_leader]
    if mode == "flat":
        return [list(range(len(index)))], [lead], lead
    return (
        [[index[m] for m in g.members] for g in groups],
        [index[g.leader] for g in groups],
        lead,
    )
