"""``gcf-mesh init``: a new scenario file, commented, valid and feasible.

Two ways: a paper figure (:func:`figure_text`: the shipped ``configs/figNN_*.yaml``, which
are commented already), or a team of one's own (:func:`team_text`: ``N`` robots in ``K``
groups of one shape, the group leaders abreast of the path leader, the path leader on a
circle or a line). Either text names the package's JSON Schema in its first line, for an
editor (:data:`~gcf_mesh.scenario_schema.SCHEMA_LINE`), and :func:`checked` holds it to the
project's own loader and feasibility check before anything is written: what ``init``
writes, ``validate`` accepts.

A team's start poses are behind its slots, seeded, so that a run shows the formation
forming; its circle turns as :func:`gcf_mesh.generate.turn_rate` allows, so every slot can
be held (a wide team turns slower).
"""

from __future__ import annotations

import errno
import importlib.resources
import math
import os
import random
import re
import textwrap
from pathlib import Path

from gcf_mesh import limits as lim
from gcf_mesh.core.shapes import SHAPES, Point, shape_points
from gcf_mesh.errors import GcfMeshError
from gcf_mesh.fields import name_problem
from gcf_mesh.laws import formation_laws, parse_formation, parse_scenario
from gcf_mesh.scenario import RunSpec
from gcf_mesh.scenario_schema import SCHEMA_FILE, SCHEMA_LINE, schema_line

__all__ = [
    "PATHS",
    "InitOptionError",
    "checked",
    "figure_text",
    "figures",
    "scenario_name",
    "schema_target",
    "team_text",
    "write_new",
]

PATHS = ("circle", "line")
"""What the path leader of a team drives (``--path``)."""

LEADER_SPEED = 1.0
"""m/s: the path leader's speed (its own limit, as the paper's leader)."""

LEADER_LIMITS = (1.0, 0.2)
"""The path leader's ``v_max`` [m/s] and ``omega_max`` [rad/s] (Sec. 4.1)."""

FOLLOWER_LIMITS = (2.0, 2.0)
"""Every other robot's ``v_max`` [m/s] and ``omega_max`` [rad/s] (``robot_defaults``)."""

SLOWEST_SLOT = 0.5
"""The least share of the leader's speed a team's slot moves at on its circle: the slot
nearest the turn's centre moves at ``v - omega |y|``, and a robot closes on a slow slot
slowly (on Fig. 12's team at 0.05 rad/s a slot at 16 m inside took 64 s)."""

START_BEHIND = 2.0
"""m: how far behind its slot a robot starts (before the seeded scatter)."""

SCATTER = 0.3
"""A start's scatter about that point, a fraction of the spacing in x and y (so starts
stay apart: slots are a spacing apart or more)."""


class InitOptionError(GcfMeshError, ValueError):
    """An ``init`` option with a value it cannot take: ``str(err)`` is ``"--OPTION:
    expected ..."``."""

    def __init__(self, option: str, message: str) -> None:
        self.option = option
        super().__init__(f"{option}: {message}")


# --- A paper figure -------------------------------------------------------------------------


def figures() -> dict[int, str]:
    """The paper's figures the package ships, by number: the file name of each
    (``configs/figNN_*.yaml``; of two for one figure, the first by name)."""
    folder = importlib.resources.files("gcf_mesh").joinpath("configs")
    out: dict[int, str] = {}
    for name in sorted(p.name for p in folder.iterdir()):
        m = re.fullmatch(r"fig(\d+)_.*\.yaml", name)
        if m is not None:
            out.setdefault(int(m.group(1)), name)
    return out


def figure_text(figure: int, schema: str, name: str | None = None) -> str:
    """The shipped scenario of paper figure ``figure``, its first line naming the schema at
    ``schema`` (a path relative to the file written, or a URL), its name ``name`` if given.
    """
    shipped = figures()
    if figure not in shipped:
        numbers = ", ".join(str(n) for n in shipped)
        raise InitOptionError("--figure", f"expected one of {numbers}, got {figure}")
    file = shipped[figure]
    text = importlib.resources.files("gcf_mesh").joinpath("configs", file).read_text("utf-8")
    lines = text.splitlines()
    if lines and lines[0].startswith(SCHEMA_LINE):
        lines = lines[1:]
    if name is not None:
        _check_name(name)
        lines = [f"name: {name}" if line.startswith("name: ") else line for line in lines]
    head = [schema_line(schema), f"# gcf-mesh init --figure {figure}: configs/{file}"]
    return "\n".join([*head, *lines]) + "\n"


# --- A team of one's own --------------------------------------------------------------------


def team_text(
    robots: int,
    groups: int,
    shape: str,
    spacing: float,
    *,
    law: str = "gcf",
    path: str = "circle",
    name: str = "my-team",
    seed: int = 0,
    duration: float = 40.0,
    schema: str = "scenario.schema.json",
    source: str = "<init>",
) -> str:
    """A scenario of ``robots`` robots (ids 1..N) in ``groups`` groups (sizes differing by
    one at most), each in ``shape`` ``spacing`` [m] apart behind its leader, the group
    leaders in a line abreast of robot 1, the path leader, which drives ``path`` at
    :data:`LEADER_SPEED` for ``duration`` [s] under ``law``; starts seeded by ``seed``.
    Commented for a reader who edits it. Raises :class:`InitOptionError` naming the option
    with a value it cannot take (a team the loader refuses: its ``ScenarioError``, naming
    ``source``)."""
    _check_team(robots, groups, shape, spacing, law, path, name, seed, duration)
    ids = list(range(1, robots + 1))
    sizes = [robots // groups + (1 if k < robots % groups else 0) for k in range(groups)]
    teams = [ids[sum(sizes[:k]) : sum(sizes[: k + 1])] for k in range(groups)]
    leaders = [t[0] for t in teams]
    followers = [shape_points(shape, len(t) - 1, spacing) for t in teams]
    # Groups side by side: a leader's line as wide as the widest group and a spacing more.
    half_width = max((abs(y) for slots in followers for _, y in slots), default=0.0)
    lead_spacing = math.ceil(10.0 * (2.0 * half_width + 2.0 * spacing)) / 10.0
    anchors: list[Point] = [(0.0, 0.0), *shape_points("line", groups - 1, lead_spacing)]
    slots: dict[int, Point] = {}
    for team, anchor, offsets in zip(teams, anchors, followers, strict=True):
        slots[team[0]] = anchor
        for rid, (x, y) in zip(team[1:], offsets, strict=True):
            slots[rid] = (anchor[0] + x, anchor[1] + y)
    rng = random.Random(seed)
    poses = {1: (0.0, 0.0, 0.0)}
    for rid in ids[1:]:
        x, y = slots[rid]
        poses[rid] = (
            round(x - START_BEHIND + rng.uniform(-SCATTER, SCATTER) * spacing, 2),
            round(y + rng.uniform(-SCATTER, SCATTER) * spacing, 2),
            round(rng.uniform(-0.5, 0.5), 2),
        )

    def text(drive: str, omega: float) -> str:
        return _team_yaml(
            name, seed, duration, law, drive, omega, shape, spacing, teams, leaders,
            lead_spacing, poses, schema,
        )  # fmt: skip

    if path == "line":
        return text("line", 0.0)
    from gcf_mesh.generate import turn_rate

    # The slots depend on neither the path nor the starts: read them off the team driving
    # straight, as the loader places them, then give the circle the fastest turn they can
    # all keep up with, and one slow enough that the slot nearest the turn's centre still
    # moves at SLOWEST_SLOT of the leader's speed (a slow slot is caught up with slowly).
    probe = parse_formation(text("line", 0.0), source)
    widest = max(abs(y) for _, y in probe.slots.values())
    omega = turn_rate(probe)
    if widest > 0 and omega * widest > (1.0 - SLOWEST_SLOT) * LEADER_SPEED:
        gentle = (1.0 - SLOWEST_SLOT) * LEADER_SPEED / widest
        omega = float(f"{math.floor(gentle * 1e4) / 1e4:.3g}")
    return text("circle", omega)


def _check_team(
    robots: int,
    groups: int,
    shape: str,
    spacing: float,
    law: str,
    path: str,
    name: str,
    seed: int,
    duration: float,
) -> None:
    if not 2 <= robots <= lim.MAX_ROBOTS:
        raise InitOptionError("--robots", f"expected from 2 to {lim.MAX_ROBOTS}, got {robots}")
    if not 1 <= groups <= robots:
        raise InitOptionError("--groups", f"expected from 1 to --robots ({robots}), got {groups}")
    if shape not in SHAPES:
        raise InitOptionError("--shape", f"expected one of {', '.join(SHAPES)}, got {shape!r}")
    if not (math.isfinite(spacing) and 0 < spacing <= 100.0):
        raise InitOptionError("--spacing", f"expected metres in (0, 100], got {spacing:g}")
    if law not in formation_laws():
        laws = ", ".join(formation_laws())
        raise InitOptionError("--law", f"expected one of {laws}, got {law!r}")
    if path not in PATHS:
        raise InitOptionError("--path", f"expected one of {', '.join(PATHS)}, got {path!r}")
    if not 0 <= seed <= lim.MAX_SEED:
        raise InitOptionError("--seed", f"expected an integer from 0 to {lim.MAX_SEED}")
    if not (math.isfinite(duration) and 0.05 <= duration <= 3600.0):
        raise InitOptionError("--duration", f"expected seconds from 0.05 to 3600, got {duration:g}")
    _check_name(name)


def _check_name(name: str) -> None:
    problem = name_problem(name)
    if problem is not None:
        raise InitOptionError("--name", f"{problem}, got {name!r}")


def _team_yaml(
    name: str,
    seed: int,
    duration: float,
    law: str,
    path: str,
    omega: float,
    shape: str,
    spacing: float,
    teams: list[list[int]],
    leaders: list[int],
    lead_spacing: float,
    poses: dict[int, tuple[float, float, float]],
    schema: str,
) -> str:
    n, k = len(poses), len(teams)
    drives = f"a circle at {LEADER_SPEED:g} m/s" if path == "circle" else "straight on"
    group_word = "group" if k == 1 else "groups"
    who = (
        f"{n} robots in one group, a {shape} behind robot 1"
        if k == 1
        else f"{n} robots in {k} groups, each a {shape} behind its leader, the group leaders "
        "abreast of robot 1"
    )
    about = (
        f"{who}, the path leader, which drives {drives}. Written by gcf-mesh init; every "
        "field is in docs/scenario-reference.md, and gcf-mesh validate FILE checks an edit."
    )
    lines = [
        schema_line(schema),
        *(f"# {line}" for line in textwrap.wrap(about, 90)),
        f"name: {name}",
        f"description: {n} robots, {k} {group_word} in {shape} formations; the path leader "
        f"drives {drives}.",
        _commented(f"seed: {seed}", "seeds the link emulator (when there is a network:)"),
        "time:",
        _commented("  dt: 0.05", "s, control period (20 Hz)"),
        _commented(f"  duration: {_num(duration)}", "s"),
        "convergence:",
        _commented("  tolerance: 0.1", "m, |e_f| of every follower (Eq. 32)"),
        _commented("d: 0.01", "m, axle offset (Sec. 4.1)"),
        "robot_defaults:",
        _commented(f"  v_max: {_num(FOLLOWER_LIMITS[0])}", "m/s, every robot without its own"),
        _commented(f"  omega_max: {_num(FOLLOWER_LIMITS[1])}", "rad/s"),
        _commented("robots:", "id, start pose [x m, y m, heading rad], behind its slot"),
    ]
    for rid, (x, y, th) in poses.items():
        if rid == 1:
            v, w = LEADER_LIMITS
            lines.append(
                f"  - {{id: 1, pose: [{x}, {y}, {th}], v_max: {_num(v)}, omega_max: {_num(w)}}}"
                "   # path leader, Sec. 4.1 limits"
            )
        else:
            lines.append(f"  - {{id: {rid}, pose: [{x}, {y}, {th}]}}")
    lines += [
        _commented("groups:", "every robot in one; slots [m] relative to the group's leader"),
        f"  # shapes: {', '.join(SHAPES)}",
    ]
    for g, team in enumerate(teams, start=1):
        members = ", ".join(str(r) for r in team)
        lines += [
            f"  - name: g{g}",
            f"    leader: {team[0]}",
            f"    members: [{members}]",
            f"    formation: {{shape: {shape}, spacing: {_num(spacing)}}}",
        ]
    if k > 1:
        others = ", ".join(str(r) for r in leaders[1:])
        lines.append(
            f"leaders_formation: {{shape: line, spacing: {_num(lead_spacing)}, members: "
            f"[{others}]}}   # group leaders beside robot 1"
        )
    lines += ["leader:", "  id: 1"]
    if path == "circle":
        lines.append(
            f"  path: {{type: circle, v: {_num(LEADER_SPEED)}, omega: {omega:g}}}"
            "   # m/s, rad/s: the fastest turn every slot can keep up with"
        )
    else:
        lines.append(f"  path: {{type: line, v: {_num(LEADER_SPEED)}}}   # m/s")
    lines += [
        "topology:",
        _commented("  mode: grouped", "followers hear their group, leaders each other (Eq. 15)"),
        "controller:",
        _commented(f"  law: {law}", " | ".join(formation_laws())),
        "# Optional sections (docs/scenarios.md): network (latency, loss), clock (realtime |",
        "# lockstep), schedule (formation switches), feasibility.",
    ]
    return "\n".join(lines) + "\n"


def _commented(line: str, comment: str) -> str:
    """``line`` with ``comment`` beside it, the comments of a file in one column."""
    return f"{line.ljust(19)}# {comment}"


def _num(x: float) -> str:
    """A number as the shipped configs write it: ``40.0``, ``1.5``."""
    return repr(float(x))


# --- Checking and writing -------------------------------------------------------------------


def scenario_name(out: Path) -> str:
    """A scenario name made of ``out``'s file name (``my team.yaml``: ``my-team``)."""
    stem = re.sub(r"[^A-Za-z0-9_.-]+", "-", out.stem).lstrip("-.")[: lim.MAX_NAME_LENGTH]
    return stem or "my-scenario"


def schema_target(out: Path) -> str:
    """How ``out`` names the package's schema: its path relative to ``out``'s folder (as
    the shipped configs do) when both are in one tree (a clone), else its absolute path
    (an editor reads either)."""
    folder = out.resolve().parent
    try:
        shared = Path(os.path.commonpath([SCHEMA_FILE, folder]))
    except ValueError:  # another drive
        shared = Path(folder.anchor)
    if shared == Path(shared.anchor):
        return SCHEMA_FILE.as_posix()
    return os.path.relpath(SCHEMA_FILE, folder).replace(os.sep, "/")


def checked(text: str, source: str) -> RunSpec:
    """``text`` loaded by the project's own loader (every bound and the feasibility check),
    or its :class:`~gcf_mesh.errors.ScenarioError`."""
    return parse_scenario(text, source)


def write_new(out: Path, text: str, force: bool) -> None:
    """Write ``text`` to ``out``; refuse (``FileExistsError``) an existing ``out`` unless
    ``force``, and a folder always (``IsADirectoryError``)."""
    if out.is_dir():
        raise IsADirectoryError(errno.EISDIR, os.strerror(errno.EISDIR), str(out))
    if (out.exists() or out.is_symlink()) and not force:
        raise FileExistsError(str(out))
    out.write_text(text, encoding="utf-8")
