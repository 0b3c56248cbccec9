"""Generated scenarios of any size, for benchmarks and ``gcf-mesh sweep``: ``N`` robots in groups of
``group_size``, wedges inside groups, group leaders abreast, the leader on a wide circle."""

from __future__ import annotations

import numpy as np
import yaml

from gcf_mesh.laws import parse_formation
from gcf_mesh.scenario import Scenario

__all__ = ["generated_scenario", "generated_yaml"]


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
        "leader": {"id": 1, "path": {"type": "circle", "v": 1.0, "omega": 0.05}},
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
    return yaml.safe_dump(doc, sort_keys=False)
