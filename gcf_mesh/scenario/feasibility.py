"""Can every robot hold its slot? The speed and turn rate each slot needs on the
leader's path against the robot's limits, and the message that says which cannot."""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass, replace
from functools import lru_cache
from typing import TYPE_CHECKING

from gcf_mesh.errors import ScenarioError
from gcf_mesh.fields import (
    Fields,
    parse_yaml,
)

if TYPE_CHECKING:
    pass
from gcf_mesh.scenario.model import (
    FEASIBILITY,
    CirclePath,
    Feasibility,
    GoalPath,
    LinePath,
    Scenario,
    WaypointPath,
)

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
