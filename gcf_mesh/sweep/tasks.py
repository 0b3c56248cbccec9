"""A study's grid: its points, runs and their keys, the columns of its tables, and
its errors.
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import yaml

from gcf_mesh.errors import GcfMeshError, ScenarioError
from gcf_mesh.fields import parse_yaml
from gcf_mesh.generate import generated_yaml
from gcf_mesh.laws import formation, formation_laws, parse_scenario, set_law
from gcf_mesh.scenario import RunSpec, StartRegion

if TYPE_CHECKING:
    pass


KEY_FIELDS = ("law", "topology", "robots", "latency_s", "loss", "seed", "starts", "runtime")
"""What identifies a run: a run of the same key is never run twice in one output folder."""

POINT_FIELDS = tuple(f for f in KEY_FIELDS if f != "seed")
"""What identifies a point: its runs differ only by seed."""

RUN_FIELDS = (
    *KEY_FIELDS,
    "converged",
    "convergence_time_s",
    "final_error_m",
    "peak_error_m",
    "ticks",
    "wall_time_s",
    "error",
)
"""``runs.csv``'s columns: the key, then the result (``final_error_m`` and ``peak_error_m``:
the largest over the measured robots; ``ticks``: the samples measured, t = 0 included, as
``up``'s supervisor counts them), the run's wall time on its worker, and what went wrong if
the run failed (then the result columns are empty)."""

SUMMARY_FIELDS = (
    *POINT_FIELDS,
    "runs",
    "failed",
    "converged",
    "share_converged",
    "mean_s",
    "median_s",
    "ci95_low_s",
    "ci95_high_s",
)
"""``summary.csv``'s columns (see :func:`summarise`)."""

TOPOLOGY_PARAMETER = {"nearest": "k", "range": "radius"}
"""The key a ``--topology MODE:VALUE`` sets in the scenario's ``topology`` section (the
variants' one parameter); any mode also takes ``MODE:KEY=VALUE``."""

UP_TIMEOUT = 3600.0
"""Longest an ``up`` run may take [s] before it is stopped and recorded as failed (a
lockstep run always ends, at its duration or its hold; this catches a hung machine)."""

CONNECT_TIMEOUT = 30.0
"""How long to wait for an existing scheduler, and for its first worker [s]."""

RUNS_CSV, SUMMARY_CSV, STUDY_JSON = "runs.csv", "summary.csv", "study.json"


class StudyError(GcfMeshError):
    """A study that cannot start: its output folder holds another study, or its runs file
    is not one (bad input; the message is one line, for the command's stderr)."""


class ClusterError(StudyError):
    """The ``--scheduler`` cluster cannot be reached, has no worker, or a worker runs
    another gcf-mesh version: the study could not run (not bad input)."""


# --- Points, runs and their keys -------------------------------------------------------------


@dataclass(frozen=True)
class Topology:
    """A ``--topology`` item: its ``label`` (as given, the key's ``topology``) and the
    scenario's ``topology`` section it sets (None: the file's own)."""

    label: str
    section: Mapping[str, Any] | None


def _number(text: str) -> int | float:
    value = float(text)
    if not math.isfinite(value):
        raise ValueError(text)
    return int(value) if re.fullmatch(r"[+-]?\d+", text.strip()) else value


def parse_topologies(text: str) -> list[Topology]:
    """``grouped,flat,nearest:3,range:6,nearest:k=3`` as :class:`Topology` items. Whether
    a mode exists is the scenario validator's to say (at the first point); this checks the
    form only. Raises :class:`ValueError` naming the item."""
    out = []
    for raw in text.split(","):
        item = raw.strip()
        if not item:
            continue
        name, _, param = item.partition(":")
        if not re.fullmatch(r"[a-z][a-z_]*", name):
            raise ValueError(f"expected a topology mode such as grouped, got {item!r}")
        section: dict[str, Any] = {"mode": name}
        if param:
            key, eq, value = param.rpartition("=")
            if not eq:
                if name not in TOPOLOGY_PARAMETER:
                    raise ValueError(f"{item!r}: mode {name} takes no MODE:VALUE parameter")
                key = TOPOLOGY_PARAMETER[name]
            elif not re.fullmatch(r"[a-z][a-z_]*", key):
                raise ValueError(f"{item!r}: expected MODE:KEY=VALUE")
            try:
                section[key] = _number(value)
            except ValueError:
                raise ValueError(f"{item!r}: expected a number after ':'") from None
        out.append(Topology(item, section))
    if not out:
        raise ValueError(f"expected one or more topology modes, got {text!r}")
    if len({t.label for t in out}) != len(out):
        raise ValueError(f"a topology is listed twice in {text!r}")
    return out


def _canon(value: float) -> str:
    return repr(float(value))


@dataclass(frozen=True)
class RunKey:
    """One run's identity (:data:`KEY_FIELDS`); ``robots`` None: the file's robots."""

    law: str
    topology: str
    robots: int | None
    latency: float
    loss: float
    seed: int
    starts: str
    runtime: str

    def fields(self) -> dict[str, str]:
        """The key as ``runs.csv`` writes it (numbers in one canonical form)."""
        return {
            "law": self.law,
            "topology": self.topology,
            "robots": "" if self.robots is None else str(self.robots),
            "latency_s": _canon(self.latency),
            "loss": _canon(self.loss),
            "seed": str(self.seed),
            "starts": self.starts,
            "runtime": self.runtime,
        }

    @classmethod
    def of_row(cls, row: Mapping[str, str]) -> RunKey:
        """The key of a ``runs.csv`` row (:class:`ValueError` if it is not one)."""
        return cls(
            row["law"],
            row["topology"],
            int(row["robots"]) if row["robots"] else None,
            float(row["latency_s"]),
            float(row["loss"]),
            int(row["seed"]),
            row["starts"],
            row["runtime"],
        )


@dataclass(frozen=True)
class Task:
    """One run for a worker: its key, the point's scenario ``text`` (YAML, validated at the
    point's first seed) and, with random starts, the start poses ``(x, y, theta)`` per robot
    id that replace the file's."""

    key: RunKey
    text: str
    poses: Mapping[int, tuple[float, float, float]] | None = None


def run_text(task: Task) -> str:
    """The scenario text the run executes: the point's, with the run's seed and poses."""
    data = parse_yaml(task.text, "<study>")
    data["seed"] = task.key.seed
    if task.poses is not None:
        for robot in data["robots"]:
            if robot["id"] in task.poses:
                robot["pose"] = [float(v) for v in task.poses[robot["id"]]]
    return yaml.safe_dump(data, sort_keys=False)


def where_of(key: RunKey) -> str:
    return (
        f"<study point law {key.law}, topology {key.topology}, robots {key.robots}, "
        f"latency {key.latency:g}, loss {key.loss:g}, seed {key.seed}>"
    )


def _point_text(
    base_text: str, law: str, robots: int | None, latency: float, loss: float,
    topology: Topology, runtime: str,
) -> str:  # fmt: skip
    data = parse_yaml(generated_yaml(robots) if robots is not None else base_text, "<sweep>")
    if robots is not None:  # keep the file's time and tolerance on generated scenarios
        base = parse_yaml(base_text, "<sweep>")
        for key in ("time", "convergence"):
            if key in base:
                data[key] = base[key]
    if runtime == "up":
        data["clock"] = {"mode": "lockstep"}
    if law in formation_laws():  # a file of another task runs its own law only
        set_law(data, law)
    if topology.section is not None:
        data["topology"] = dict(topology.section)
    jitter = latency / 5.0
    # The grid sets every link; the file's receivers (their capacity) stay as they are.
    kept = {k: v for k, v in (data.get("network") or {}).items() if k in ("receiver", "receivers")}
    data["network"] = {"default": {"latency": latency, "jitter": jitter, "loss": loss}, **kept}
    return yaml.safe_dump(data, sort_keys=False)


def topology_problem(
    base: RunSpec, law: str, robots: int | None, topologies: Sequence[Topology], runtime: str
) -> str | None:
    """What the scenario's validator says of the first ``--topology`` mode it refuses
    (each mode goes to it as given, so modes added to the scenario's ``topology`` section
    work here unchanged), or None. Errors of other fields are left to the points."""
    for t in topologies:
        text = _point_text(base.text, law, robots, 0.0, 0.0, t, runtime)
        try:
            parse_scenario(text, f"--topology {t.label}")
        except ScenarioError as err:
            if err.field.startswith("topology"):
                return f"{t.label}: {err.field}: {err.message}"
    return None


def file_topology(spec: RunSpec) -> str:
    """The label of a file's own topology (no ``--topology``): its mode, as ``validate``
    prints it (a PFC file: ``ring``), with the variant's parameter if it has one."""
    gcf = formation(spec)
    if gcf is None:
        return "ring"
    data = parse_yaml(spec.text, spec.source)
    section = data.get("topology") if isinstance(data, dict) else None
    params = (
        {k: v for k, v in section.items() if k not in ("mode", "adjacency")}
        if isinstance(section, dict)
        else {}
    )
    mode = gcf.topology_mode
    if len(params) == 1 and TOPOLOGY_PARAMETER.get(mode) in params:
        return f"{mode}:{params[TOPOLOGY_PARAMETER[mode]]}"
    return ":".join([mode, *(f"{k}={v}" for k, v in sorted(params.items()))])


def default_topology(base: RunSpec, generated: bool) -> Topology:
    """The topology of a study without ``--topology``: the file's own; on generated
    scenarios (``--robots``) the file's ``topology`` section, but ``grouped`` for an
    ``explicit`` file (its matrix has the file's robot count)."""
    label = file_topology(base)
    if not generated:
        return Topology(label, None)
    data = parse_yaml(base.text, base.source)
    section = data.get("topology") if isinstance(data, dict) else None
    if label == "explicit" or not isinstance(section, dict):
        return Topology("grouped", {"mode": "grouped"})
    return Topology(label, dict(section))


def study_tasks(
    base: RunSpec,
    *,
    laws: Sequence[str],
    topologies: Sequence[Topology],
    robots: Sequence[int | None],
    latencies: Sequence[float],
    losses: Sequence[float],
    seeds: Sequence[int],
    starts: StartRegion | None,
    runtime: str,
    check: Callable[[RunSpec], None] = lambda spec: None,
) -> list[Task]:
    """Every run of the study, points in grid order and seeds within each point.

    Each point's scenario is built and validated (at its first seed, and ``check``-ed, e.g.
    against the machine's capacity) before anything runs: a
    :class:`~gcf_mesh.errors.ScenarioError` names the first point that is not valid. With
    ``starts`` (random starts), every seed's start set is drawn here
    (:func:`~gcf_mesh.core.starts.draw_starts`: the path leader keeps the file's pose, every
    other robot is drawn); a spacing that cannot be met is a :class:`ValueError`.
    """
    from gcf_mesh.core.starts import draw_starts

    tasks: list[Task] = []
    drawn: dict[tuple[Any, ...], Mapping[int, tuple[float, float, float]]] = {}
    mode = "file" if starts is None else "random"
    for law in laws:
        for topo in topologies:
            for n in robots:
                for latency in latencies:
                    for loss in losses:
                        text = _point_text(base.text, law, n, latency, loss, topo, runtime)
                        first = RunKey(law, topo.label, n, latency, loss, seeds[0], mode, runtime)
                        spec = parse_scenario(run_text(Task(first, text)), where_of(first))
                        check(spec)
                        gcf = formation(spec)
                        fixed = [gcf.path_leader] if gcf is not None else []
                        free = [r for r in spec.ids if r not in fixed]
                        pinned = [spec.robots[spec.index(r)].pose[:2] for r in fixed]
                        for seed in seeds:
                            key = RunKey(law, topo.label, n, latency, loss, seed, mode, runtime)
                            poses = None
                            if starts is not None:
                                at = (seed, tuple(free), tuple(pinned))
                                if at not in drawn:
                                    p = draw_starts(
                                        seed, len(free), starts.region, starts.min_spacing, pinned
                                    )
                                    drawn[at] = {
                                        rid: (float(p[0, k]), float(p[1, k]), float(p[2, k]))
                                        for k, rid in enumerate(free)
                                    }
                                poses = drawn[at]
                            tasks.append(Task(key, text, poses))
    return tasks
