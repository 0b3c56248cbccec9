"""Formation shapes as slots, and assignment of robots to slots (Fig. 2, Sec. 4, Eq. 20).

A slot is a point in the *formation frame*: origin at the anchor robot (a group leader),
``x`` forward along the formation heading, ``y`` to the left, metres. Eq. 20 writes the same
point in polar form, distance ``l`` and bearing ``phi``; :func:`to_polar` converts. Every
shape returns the slots of its ``n`` followers, shape ``(n, 2)``, the anchor excluded.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "SHAPES",
    "assign_slots",
    "from_polar",
    "shape_slots",
    "slots_to_world",
    "to_polar",
]

FloatArray = NDArray[np.float64]


def _alternating_side(k: int) -> tuple[int, float]:
    """Rank ``ceil(k/2)`` and side (+1 left for odd k, -1 right for even k) of follower k."""
    return (k + 1) // 2, 1.0 if k % 2 == 1 else -1.0


def _line(n: int, s: float) -> FloatArray:
    """Abreast of the anchor, alternately left and right."""
    out = []
    for k in range(1, n + 1):
        rank, side = _alternating_side(k)
        out.append((0.0, side * rank * s))
    return np.array(out).reshape(n, 2)


def _column(n: int, s: float) -> FloatArray:
    """One behind another."""
    return np.array([(-k * s, 0.0) for k in range(1, n + 1)]).reshape(n, 2)


def _wedge(n: int, s: float) -> FloatArray:
    """A V opening backwards, arms at 45 degrees, alternately left and right."""
    c = s / math.sqrt(2.0)
    out = []
    for k in range(1, n + 1):
        rank, side = _alternating_side(k)
        out.append((-rank * c, side * rank * c))
    return np.array(out).reshape(n, 2)


def _triangle(n: int, s: float) -> FloatArray:
    """Filled equilateral triangle, anchor at the apex; row j holds j+1 robots, left to
    right, rows ``s*sqrt(3)/2`` apart."""
    out: list[tuple[float, float]] = []
    row = 1
    while len(out) < n:
        for m in range(row + 1):
            if len(out) == n:
                break
            out.append((-row * s * math.sqrt(3.0) / 2.0, (row / 2.0 - m) * s))
        row += 1
    return np.array(out).reshape(n, 2)


def _double_row(n: int, s: float) -> FloatArray:
    """Two columns ``s`` apart; the anchor heads the left one."""
    out = []
    for k in range(1, n + 1):
        out.append((-(k // 2) * s, -s if k % 2 == 1 else 0.0))
    return np.array(out).reshape(n, 2)


def _rectangle(n: int, s: float, aspect: float = 0.5) -> FloatArray:
    """All ``n + 1`` robots evenly on a rectangle's perimeter, ``s`` apart along it.

    The rectangle is ``W`` wide (lateral) and ``aspect * W`` deep; the anchor is at the
    middle of the front edge and the followers go clockwise (seen from above) from it. With
    six robots and the default aspect this is a 2 x 3 grid.
    """
    total = n + 1
    width = total * s / (2.0 * (1.0 + aspect))
    depth = aspect * width
    # Corners clockwise from the front-right corner, starting at the anchor (front middle).
    path = np.array(
        [
            (0.0, 0.0),
            (0.0, -width / 2),
            (-depth, -width / 2),
            (-depth, width / 2),
            (0.0, width / 2),
            (0.0, 0.0),
        ]
    )
    seg = np.diff(path, axis=0)
    seg_len = np.hypot(seg[:, 0], seg[:, 1])
    cum = np.concatenate(([0.0], np.cumsum(seg_len)))
    out = []
    for k in range(1, n + 1):
        arc = k * s
        i = min(int(np.searchsorted(cum, arc, side="right")) - 1, len(seg) - 1)
        frac = (arc - cum[i]) / seg_len[i]
        out.append(path[i] + frac * seg[i])
    return np.array(out).reshape(n, 2)


def _circle(n: int, s: float) -> FloatArray:
    """All ``n + 1`` robots on a circle, neighbouring robots ``s`` apart (chord); the
    anchor at its front, the centre straight behind it."""
    total = n + 1
    radius = s / (2.0 * math.sin(math.pi / total))
    angles = 2.0 * math.pi * np.arange(1, n + 1) / total
    return np.column_stack((-radius + radius * np.cos(angles), radius * np.sin(angles)))


def _spiral(n: int, s: float, turn: float = math.pi / 3) -> FloatArray:
    """Archimedean spiral ``r = b * phi`` winding out from the anchor at its centre.

    Follower ``k`` sits at ``phi_k = k * turn`` [rad] and ``r_k = k * s`` (so ``b = s/turn``),
    at the bearing ``pi + phi_k`` in the formation frame.
    """
    k = np.arange(1, n + 1, dtype=float)
    r = k * s
    phi = math.pi + k * turn
    return np.column_stack((r * np.cos(phi), r * np.sin(phi)))


_SHAPES: dict[str, Callable[[int, float], FloatArray]] = {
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
"""Names accepted by :func:`shape_slots`."""


def shape_slots(shape: str, n: int, spacing: float) -> FloatArray:
    """Slots ``(n, 2)`` [m] of ``n`` followers in the named shape, ``spacing`` [m] apart.

    Raises ``ValueError`` for an unknown shape, ``n < 0`` or ``spacing <= 0``.
    """
    if shape not in _SHAPES:
        raise ValueError(f"unknown formation shape {shape!r}; expected one of {SHAPES}")
    if n < 0:
        raise ValueError(f"n must be >= 0, got {n}")
    if not (math.isfinite(spacing) and spacing > 0):
        raise ValueError(f"spacing must be a finite number > 0, got {spacing}")
    if n == 0:
        return np.zeros((0, 2))
    return _SHAPES[shape](n, float(spacing))


def to_polar(slots: ArrayLike) -> tuple[FloatArray, FloatArray]:
    """Slots ``(n, 2)`` to Eq. 20's distance ``l`` [m] and bearing ``phi`` [rad]."""
    s = np.asarray(slots, dtype=float).reshape(-1, 2)
    return np.hypot(s[:, 0], s[:, 1]), np.arctan2(s[:, 1], s[:, 0])


def from_polar(distance: ArrayLike, bearing: ArrayLike) -> FloatArray:
    """Eq. 20's ``(l, phi)`` back to slots ``(n, 2)``."""
    l_ = np.asarray(distance, dtype=float)
    phi = np.asarray(bearing, dtype=float)
    return np.column_stack((l_ * np.cos(phi), l_ * np.sin(phi)))


def slots_to_world(anchor_pose: ArrayLike, slots: ArrayLike) -> FloatArray:
    """World points ``(n, 2)`` of ``slots`` for an anchor at pose ``(x, y, theta)`` (Eq. 20)."""
    x, y, th = (float(v) for v in np.asarray(anchor_pose, dtype=float).reshape(3))
    s = np.asarray(slots, dtype=float).reshape(-1, 2)
    c, si = math.cos(th), math.sin(th)
    return np.column_stack((x + c * s[:, 0] - si * s[:, 1], y + si * s[:, 0] + c * s[:, 1]))


def assign_slots(positions: ArrayLike, targets: ArrayLike) -> NDArray[np.intp]:
    """Robot-to-slot assignment minimising the sum of squared distances.

    ``positions`` and ``targets`` are ``(n, 2)`` world points; returns ``perm`` with robot
    ``k`` assigned to target ``perm[k]``.
    """
    p = np.asarray(positions, dtype=float)
    t = np.asarray(targets, dtype=float)
    if p.ndim != 2 or p.shape[1] != 2 or p.shape != t.shape:
        raise ValueError(f"positions {p.shape} and targets {t.shape} must both be (n, 2)")
    # Imported here: scipy is heavy, and only scenario loading with ``assign: optimal`` needs
    # it (robot processes start faster and smaller without it).
    from scipy.optimize import linear_sum_assignment

    cost = ((p[:, None, :] - t[None, :, :]) ** 2).sum(axis=2)
    rows, cols = linear_sum_assignment(cost)
    perm = np.empty(len(p), dtype=np.intp)
    perm[rows] = cols
    return perm
