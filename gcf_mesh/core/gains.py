"""The tracking laws' parameters: what the consensus may average, and the checks of the
gains, shared by the numpy laws of :mod:`gcf_mesh.core.control` (which re-exports
:data:`CONSENSUS_MODES`) and their scalar twins of :mod:`gcf_mesh.core.scalar`, so that a
robot process and a scenario parser need no numpy for them."""

from __future__ import annotations

import math

__all__ = ["CONSENSUS_MODES", "check_gcf_gains", "check_kanayama_gains"]

CONSENSUS_MODES = ("reference", "position")
"""What a robot's neighbours contribute as ``x_j`` in Eq. 13.

``reference``: the neighbour's own reference point (for the path leader, its position), so
the consensus spreads the leader's state through the graph and every follower tracks the
virtual leader that Eq. 20 builds from the leader; the paper's reading, and the default.
``position``: the neighbour's measured position, so followers also keep formation relative to
where their neighbours actually are (slower: the graph's common mode is only pulled by the
leader's edges).
"""


def _positive(name: str, value: float) -> float:
    if not (math.isfinite(value) and value > 0):
        raise ValueError(f"gain {name} must be a finite number > 0, got {value}")
    return float(value)


def check_kanayama_gains(k_x: float, k_y: float, k_theta: float) -> None:
    """``ValueError`` unless every gain is a finite number > 0."""
    for name, value in (("k_x", k_x), ("k_y", k_y), ("k_theta", k_theta)):
        _positive(name, value)


def check_gcf_gains(
    k_x: float, k_y: float, k_theta: float, k_a: float, k_b: float, d: float
) -> None:
    """``ValueError`` unless every gain is a finite number > 0, ``k_a + k_b = 1`` and
    ``d`` [m] is finite and >= 0 (Eq. 28)."""
    check_kanayama_gains(k_x, k_y, k_theta)
    _positive("k_a", k_a)
    _positive("k_b", k_b)
    if abs(k_a + k_b - 1.0) > 1e-9:
        raise ValueError(f"gains k_a + k_b must equal 1, got {k_a} + {k_b}")
    if not (math.isfinite(d) and d >= 0):
        raise ValueError(f"d must be a finite number >= 0, got {d}")
