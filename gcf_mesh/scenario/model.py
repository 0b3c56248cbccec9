"""The frozen result of reading a scenario file: :class:`RunSpec` (what every law's
file has) and the formation task's :class:`Scenario`, their parts and the names they use."""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from functools import cached_property
from typing import TYPE_CHECKING, Any, ClassVar, Literal

from gcf_mesh.core.graph import (
    grouped_neighbours,
    nearest_graph,
    star_neighbours,
)
from gcf_mesh.fields import (
    Fields,
)
from gcf_mesh.netem import LinkConfig, ReceiverConfig

if TYPE_CHECKING:
    import numpy as np
    from numpy.typing import NDArray

    from gcf_mesh.core.topology import Topology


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
        return topology_blocks(self.topology_mode, self.groups, self._indices, self.path_leader)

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


def topology_blocks(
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
