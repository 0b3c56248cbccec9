"""Generated scenarios of any size, for benchmarks and ``gcf-mesh sweep``: ``N`` robots in groups of
``group_size``, wedges inside groups, group leaders abreast, the leader on a wide circle.

The circle turns at :data:`TURN_RATE` unless the team is too wide for it: a slot far out on
the outside of the turn moves faster than the leader (``v + omega |s_y|``,
:mod:`gcf_mesh.core.feasibility`), and from about 45 robots on the outermost would need more
than the followers' 2 m/s, a team that could never converge. So the turn rate is lowered
until every slot needs at most :data:`SLOT_SPEED_SHARE` of its robot's ``v_max``, which
leaves a quarter of it for catching up; teams of up to 22 robots (in groups of five)
turn at 0.05 rad/s as before.
"""

from __future__ import annotations

import math

import numpy as np
import yaml

from gcf_mesh.core.feasibility import slot_speed, turn_rate_limit
from gcf_mesh.errors import ScenarioError
from gcf_mesh.laws import parse_formation
from gcf_mesh.scenario import Scenario

__all__ = ["SLOT_SPEED_SHARE", "TURN_RATE", "generated_scenario", "generated_yaml", "turn_rate"]

LEADER_SPEED = 1.0
"""m/s, the path leader's speed on its circle (its own limit, as the paper's leader)."""

TURN_RATE = 0.05
"""rad/s, the circle's turn rate for a team whose slots can all keep up with it."""

SLOT_SPEED_SHARE = 0.75
"""The most of a robot's ``v_max`` its slot may need on the generated circle: the rest is
for a follower to catch up with its slot from where it starts."""


def generated_scenario(
    n: int,
    group_size: int = 5,
    duration: float = 30.0,
    seed: int = 0,
    mode: str = "grouped",
    *,
    k: int | None = None,
    radius: float | None = None,
) -> Scenario:
    """A valid scenario with ``n`` robots (ids 1..n), robots scattered behind the leader;
    ``mode`` is its ``topology.mode``, with ``k`` (``nearest``) or ``radius`` [m]
    (``range``)."""
    text = generated_yaml(n, group_size, duration, seed, mode, k=k, radius=radius)
    return parse_formation(text, f"<generated {n}>")


def generated_yaml(
    n: int,
    group_size: int = 5,
    duration: float = 30.0,
    seed: int = 0,
    mode: str = "grouped",
    clock: str = "realtime",
    *,
    k: int | None = None,
    radius: float | None = None,
) -> str:
    """The YAML text of :func:`generated_scenario`."""
    topology: dict[str, object] = {"mode": mode}
    if k is not None:
        topology["k"] = k
    if radius is not None:
        topology["radius"] = radius
    rng = np.random.default_rng(seed)
    ids = list(range(1, n + 1))
    groups = [ids[i : i + group_size] for i in range(0, n, group_size)]
    robots = [{"id": 1, "pose": [0.0, 0.0, 0.0], "v_max": 1.0, "omega_max": 0.2}]
    for rid in ids[1:]:
        x, y = (
            rng.uniform(-3.0 * len(groups), 0.0),
            rng.uniform(-2.5 * len(groups), 2.5 * len(groups)),
        )
        robots.append({"id": rid, "pose": [float(x), float(y), float(rng.uniform(-1, 1))]})
    doc = {
        "name": f"generated-{n}",
        "seed": seed,
        "time": {"dt": 0.05, "duration": duration},
        "convergence": {"tolerance": 0.1},
        "robot_defaults": {"v_max": 2.0, "omega_max": 2.0},
        "robots": robots,
        "groups": [
            {
                "name": f"g{k}",
                "leader": g[0],
                "members": g,
                "formation": {"shape": "wedge", "spacing": 1.5},
            }
            for k, g in enumerate(groups)
        ],
        "leader": {"id": 1, "path": {"type": "line", "v": LEADER_SPEED}},
        "topology": topology,
        "controller": {"law": "gcf", "gains": {"k_x": 1.5, "k_y": 2.0, "k_theta": 0.5}},
        "clock": {"mode": clock},
    }
    if len(groups) > 1:
        doc["leaders_formation"] = {
            "shape": "line",
            "spacing": 5.0,
            "members": [g[0] for g in groups[1:]],
        }
    # The slots depend on neither the path, the graph nor the duration: read them from the
    # team driving straight for a second, grouped (whatever the caller's other choices,
    # which its own validation judges), then give it the fastest turn its slots can keep
    # up with (module docstring).
    probe = {**doc, "time": {"dt": 0.05, "duration": 1.0}, "topology": {"mode": "grouped"}}
    try:
        omega = turn_rate(parse_formation(yaml.safe_dump(probe), f"<generated {n}>"))
    except ScenarioError:  # a team no scenario may hold (1,001 robots): the text, refused
        omega = TURN_RATE  # where it is validated, as it always was
    doc["leader"] = {"id": 1, "path": {"type": "circle", "v": LEADER_SPEED, "omega": omega}}
    return yaml.safe_dump(doc, sort_keys=False)


def turn_rate(team: Scenario) -> float:
    """The generated circle's turn rate [rad/s] for ``team`` (its slots and limits):
    :data:`TURN_RATE` if every slot then needs at most :data:`SLOT_SPEED_SHARE` of its
    robot's ``v_max``, else the largest turn rate at which they all do, rounded down to
    three significant digits (the path leader, on the circle itself, is not a slot)."""
    share = [
        (team.slots[r.id], SLOT_SPEED_SHARE * r.v_max)
        for r in team.robots
        if r.id != team.path_leader  # it drives the path itself
    ]
    if all(slot_speed(s, LEADER_SPEED, TURN_RATE, team.d) <= cap for s, cap in share):
        return TURN_RATE
    top = min(turn_rate_limit(s, LEADER_SPEED, cap, team.d) for s, cap in share)
    scale = 10.0 ** (math.floor(math.log10(top)) - 2)
    return float(f"{math.floor(top / scale) * scale:.3g}")  # 0.0225, not 0.022500000000000003
