"""Formation shapes as slots, and assignment of robots to slots (Fig. 2, Sec. 4, Eq. 20).

A slot is a point in the *formation frame*: origin at the anchor robot (a group leader),
``x`` forward along the formation heading, ``y`` to the left, metres. Eq. 20 writes the same
point in polar form, distance ``l`` and bearing ``phi``; :func:`to_polar` converts. Every
shape returns the slots of its ``n`` followers, shape ``(n, 2)``, the anchor excluded. The
shapes are computed in plain Python in :mod:`gcf_mesh.core.shapes` (a robot process parses
its scenario without numpy) and returned here as arrays.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from gcf_mesh.core.shapes import SHAPES, shape_points

__all__ = [
    "SHAPES",
    "assign_slots",
    "from_polar",
    "shape_slots",
    "slots_to_world",
    "to_polar",
]

FloatArray = NDArray[np.float64]


def shape_slots(shape: str, n: int, spacing: float) -> FloatArray:
    """Slots ``(n, 2)`` [m] of ``n`` followers in the named shape, ``spacing`` [m] apart
    (:func:`gcf_mesh.core.shapes.shape_points` as an array).

    Raises ``ValueError`` for an unknown shape, ``n < 0`` or ``spacing <= 0``.
    """
    return np.array(shape_points(shape, n, spacing), dtype=float).reshape(max(n, 0), 2)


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
