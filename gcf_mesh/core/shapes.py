"""Formation shapes as lists of slots, in plain Python: what parsing a scenario needs, so
that a robot process loads its scenario without numpy.
:func:`gcf_mesh.core.formations.shape_slots` returns the same slots as an ``(n, 2)`` array
(the numbers are computed here once, for both).

A slot is a point in the *formation frame*: origin at the anchor robot (a group leader),
``x`` forward along the formation heading, ``y`` to the left, metres. Every shape returns
the slots of its ``n`` followers, the anchor excluded.
"""

from __future__ import annotations

import bisect
import itertools
import math
from collections.abc import Callable, Sequence

__all__ = ["SHAPES", "Point", "shape_points", "world_points"]

Point = tuple[float, float]
"""``(x [m], y [m])``."""


def _alternating_side(k: int) -> tuple[int, float]:
    """Rank ``ceil(k/2)`` and side (+1 left for odd k, -1 right for even k) of follower k."""
    return (k + 1) // 2, 1.0 if k % 2 == 1 else -1.0


def _line(n: int, s: float) -> list[Point]:
    """Abreast of the anchor, alternately left and right."""
    out = []
    for k in range(1, n + 1):
        rank, side = _alternating_side(k)
        out.append((0.0, side * rank * s))
    return out


def _column(n: int, s: float) -> list[Point]:
    """One behind another."""
    return [(-k * s, 0.0) for k in range(1, n + 1)]


def _wedge(n: int, s: float) -> list[Point]:
    """A V opening backwards, arms at 45 degrees, alternately left and right."""
    c = s / math.sqrt(2.0)
    out = []
    for k in range(1, n + 1):
        rank, side = _alternating_side(k)
        out.append((-rank * c, side * rank * c))
    return out


def _triangle(n: int, s: float) -> list[Point]:
    """Filled equilateral triangle, anchor at the apex; row j holds j+1 robots, left to
    right, rows ``s*sqrt(3)/2`` apart."""
    out: list[Point] = []
    row = 1
    while len(out) < n:
        for m in range(row + 1):
            if len(out) == n:
                break
            out.append((-row * s * math.sqrt(3.0) / 2.0, (row / 2.0 - m) * s))
        row += 1
    return out


def _double_row(n: int, s: float) -> list[Point]:
    """Two columns ``s`` apart; the anchor heads the left one."""
    return [(-(k // 2) * s, -s if k % 2 == 1 else 0.0) for k in range(1, n + 1)]


def _rectangle(n: int, s: float, aspect: float = 0.5) -> list[Point]:
    """All ``n + 1`` robots evenly on a rectangle's perimeter, ``s`` apart along it.

    The rectangle is ``W`` wide (lateral) and ``aspect * W`` deep; the anchor is at the
    middle of the front edge and the followers go clockwise (seen from above) from it. With
    six robots and the default aspect this is a 2 x 3 grid.
    """
    total = n + 1
    width = total * s / (2.0 * (1.0 + aspect))
    depth = aspect * width
    # Corners clockwise from the front-right corner, starting at the anchor (front middle).
    path = [
        (0.0, 0.0),
        (0.0, -width / 2),
        (-depth, -width / 2),
        (-depth, width / 2),
        (0.0, width / 2),
        (0.0, 0.0),
    ]
    seg = [(b[0] - a[0], b[1] - a[1]) for a, b in itertools.pairwise(path)]
    seg_len = [math.hypot(dx, dy) for dx, dy in seg]
    cum = [0.0, *itertools.accumulate(seg_len)]
    out = []
    for k in range(1, n + 1):
        arc = k * s
        i = min(bisect.bisect_right(cum, arc) - 1, len(seg) - 1)
        frac = (arc - cum[i]) / seg_len[i]
        out.append((path[i][0] + frac * seg[i][0], path[i][1] + frac * seg[i][1]))
    return out


def _circle(n: int, s: float) -> list[Point]:
    """All ``n + 1`` robots on a circle, neighbouring robots ``s`` apart (chord); the
    anchor at its front, the centre straight behind it."""
    total = n + 1
    radius = s / (2.0 * math.sin(math.pi / total))
    out = []
    for k in range(1, n + 1):
        angle = 2.0 * math.pi * k / total
        out.append((-radius + radius * math.cos(angle), radius * math.sin(angle)))
    return out


def _spiral(n: int, s: float, turn: float = math.pi / 3) -> list[Point]:
    """Archimedean spiral ``r = b * phi`` winding out from the anchor at its centre.

    Follower ``k`` sits at ``phi_k = k * turn`` [rad] and ``r_k = k * s`` (so ``b = s/turn``),
    at the bearing ``pi + phi_k`` in the formation frame.
    """
    out = []
    for k in range(1, n + 1):
        r = k * s
        phi = math.pi + k * turn
        out.append((r * math.cos(phi), r * math.sin(phi)))
    return out


_SHAPES: dict[str, Callable[[int, float], list[Point]]] = {
    "line": _line,
    "wedge": _wedge,
    "column": _column,
    "triangle": _triangle,
    "double_row": _double_row,
    "rectangle": _rectangle,
    "circle": _circle,
    "spiral": _spiral,
}

SHAPES: tuple[str, ...] = tuple(_SHAPES)
"""Names accepted by :func:`shape_points`."""


def shape_points(shape: str, n: int, spacing: float) -> list[Point]:
    """Slots [m] of ``n`` followers in the named shape, ``spacing`` [m] apart.

    Raises ``ValueError`` for an unknown shape, ``n < 0`` or ``spacing <= 0``.
    """
    if shape not in _SHAPES:
        raise ValueError(f"unknown formation shape {shape!r}; expected one of {SHAPES}")
    if n < 0:
        raise ValueError(f"n must be >= 0, got {n}")
    if not (math.isfinite(spacing) and spacing > 0):
        raise ValueError(f"spacing must be a finite number > 0, got {spacing}")
    if n == 0:
        return []
    return _SHAPES[shape](n, float(spacing))


def world_points(anchor_pose: Sequence[float], slots: Sequence[Point]) -> list[Point]:
    """World points of ``slots`` for an anchor at pose ``(x, y, theta)`` (Eq. 20), as
    :func:`gcf_mesh.core.formations.slots_to_world` computes them."""
    x, y, th = (float(v) for v in anchor_pose)
    c, si = math.cos(th), math.sin(th)
    return [(x + c * sx - si * sy, y + si * sx + c * sy) for sx, sy in slots]
