"""PFC scenario files: the same robots, time and convergence sections as GCF scenarios (see
:mod:`gcf_mesh.scenario`), and a ``pfc`` section instead of groups, leader and controller::

    pfc:
      target: [0.0, 0.0]            # m, the point the ring forms around
      target_velocity: [0.0, 0.0]   # m/s
      k_r: 1.0                      # radial gain (the reference's value)
      k_theta: 1.0                  # angular gain
      spiral: {r0: 2.0, growth: 0.5}  # R_i = r0 + growth * 2 pi i / N, gaps 2 pi / N
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml
from numpy.typing import NDArray

from gcf_mesh.core.pfc import ring_order, spiral_layout
from gcf_mesh.errors import ScenarioError
from gcf_mesh.scenario import _NAME, Robot, _Node, _robots, read_scenario_text

__all__ = ["PfcScenario", "is_pfc_file", "load_pfc_scenario", "parse_pfc_scenario"]


@dataclass(frozen=True, eq=False)
class PfcScenario:
    """A validated PFC scenario; ``order`` is the ring (robot indices, counter-clockwise
    about the target at the start), ``radii`` and ``gaps`` in ring order."""

    name: str
    source: str
    text: str
    dt: float
    duration: float
    tolerance: float
    d: float
    robots: tuple[Robot, ...]
    target: tuple[float, float]
    target_velocity: tuple[float, float]
    k_r: float
    k_theta: float
    order: NDArray[np.intp]
    radii: NDArray[np.float64]
    gaps: NDArray[np.float64]

    @property
    def steps(self) -> int:
        return round(self.duration / self.dt)


def is_pfc_file(text: str) -> bool:
    """True for YAML whose top level has a ``pfc`` section."""
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError:
        return False
    return isinstance(data, dict) and "pfc" in data


def parse_pfc_scenario(text: str, source: str = "<pfc scenario>") -> PfcScenario:
    """Parse and validate PFC scenario YAML ``text``."""
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise ScenarioError(source, "YAML", f"malformed YAML: {exc}") from None
    top = _Node(source, "", data)
    name = top.string("name")
    if not _NAME.match(name):
        raise top.error("name", "expected letters, digits, '_', '.' or '-' only")
    top.string("description", "")
    top.integer("seed", 0, ge=0)
    time = top.node("time")
    dt = time.number("dt", gt=0)
    duration = time.number("duration", gt=0)
    time.done()
    conv = top.node("convergence")
    tolerance = conv.number("tolerance", gt=0)
    conv.done()
    d = top.number("d", 0.01, gt=0)
    robots = _robots(top)
    if len(robots) < 2:
        raise top.error("robots", "a PFC ring needs at least 2 robots")
    pfc = top.node("pfc")
    tx, ty = pfc.vector("target", 2)
    vx, vy = pfc.vector("target_velocity", 2, [0.0, 0.0])
    k_r = pfc.number("k_r", 1.0, gt=0)
    k_theta = pfc.number("k_theta", 1.0, gt=0)
    spiral = pfc.node("spiral")
    r0 = spiral.number("r0", gt=0)
    growth = spiral.number("growth", ge=0)
    spiral.done()
    pfc.done()
    top.done()
    starts = np.array([r.pose[:2] for r in robots])
    if np.any(np.hypot(*(starts - np.array([tx, ty])).T) < 1e-9):
        raise ScenarioError(
            source, "robots", "a robot starts on the target: its angle is undefined"
        )
    radii, gaps = spiral_layout(len(robots), r0, growth)
    return PfcScenario(
        name=name,
        source=source,
        text=text,
        dt=dt,
        duration=duration,
        tolerance=tolerance,
        d=d,
        robots=robots,
        target=(tx, ty),
        target_velocity=(vx, vy),
        k_r=k_r,
        k_theta=k_theta,
        order=ring_order(starts, np.array([tx, ty])),
        radii=radii,
        gaps=gaps,
    )


def load_pfc_scenario(path: str | Path) -> PfcScenario:
    """Load and validate the PFC scenario file at ``path``."""
    return parse_pfc_scenario(read_scenario_text(path), str(path))
