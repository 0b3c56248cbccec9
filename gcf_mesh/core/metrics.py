"""Formation metrics: position error (Eq. 32), convergence time, Lyapunov function (Eq. 29).

Decisions:

* ``e_f`` is measured against the *true* slot: the virtual leader built from the path
  leader's own pose and inputs (what the paper's Eq. 20 defines), not against the consensus
  reference a follower computed, which could agree with its neighbours and still be wrong.
* Convergence time is the first sample time after which every follower's ``|e_f|`` stays
  below the scenario's tolerance until the end of the run; ``None`` when the last sample
  is still outside it.
* ``dV/dt <= 0`` is judged on sampled ``V``: a step counts as an increase when ``V`` grows
  by more than ``rtol * V + atol``, the slack for integration round-off.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from gcf_mesh.core.control import Reference, slot_velocity, tracking_error, virtual_leader

__all__ = [
    "convergence_time",
    "convergence_times",
    "formation_error",
    "lyapunov",
    "lyapunov_increases",
    "reform_time",
    "slot_errors",
    "true_reference",
]

FloatArray = NDArray[np.float64]


def formation_error(errors: FloatArray) -> FloatArray:
    """Eq. 32: ``e_f = sqrt(x_e^2 + y_e^2)``, negative when the slot is behind (``x_e < 0``).

    ``errors`` is ``(3, M)`` from :func:`gcf_mesh.core.control.tracking_error`.
    """
    dist = np.hypot(errors[0], errors[1])
    return np.where(errors[0] < 0.0, -dist, dist)


def true_reference(
    leader_poses: FloatArray, leader_inputs: FloatArray, slots: FloatArray, d: float
) -> Reference:
    """Where followers should be: ``K`` (leader state, slot) pairs, elementwise.

    ``leader_poses`` ``(3, K)`` and ``leader_inputs`` ``(2, K)`` are the path leader's pose and
    ``(v, omega)``, ``slots`` ``(K, 2)`` [m] the followers' slots. The result equals
    :func:`~gcf_mesh.core.control.consensus_reference` with the leader as the only, exact
    source (a unit test checks it); this form is vectorised over a whole run at once.
    """
    theta = leader_poses[2]
    c, s = np.cos(theta), np.sin(theta)
    points = np.column_stack(
        (
            leader_poses[0] + c * slots[:, 0] - s * slots[:, 1],
            leader_poses[1] + s * slots[:, 0] + c * slots[:, 1],
        )
    )
    frames = np.vstack((theta, leader_inputs[0], leader_inputs[1]))
    return Reference(points, slot_velocity(frames, slots, d), frames)


def slot_errors(
    leader_poses: FloatArray,
    leader_inputs: FloatArray,
    follower_poses: FloatArray,
    slots: FloatArray,
    d: float,
) -> FloatArray:
    """Eq. 24 errors ``(3, K)`` of ``K`` followers against their true slots, elementwise:
    leader poses ``(3, K)`` and inputs ``(2, K)``, follower poses ``(3, K)``, slots ``(K, 2)``.
    Feed the result to :func:`formation_error` and :func:`lyapunov`."""
    virtual, _, _ = virtual_leader(true_reference(leader_poses, leader_inputs, slots, d), d)
    return tracking_error(follower_poses, virtual)


def convergence_times(times: ArrayLike, e_f: ArrayLike, tolerance: float) -> list[float | None]:
    """Per-follower convergence time [s].

    ``times`` ``(T,)`` increasing, ``e_f`` ``(T, M)``; follower ``m`` converges at the first
    ``times[k]`` with ``|e_f[k:, m]| < tolerance``; ``None`` if it never settles.
    """
    t = np.asarray(times, dtype=float)
    err = np.abs(np.asarray(e_f, dtype=float))
    if err.ndim != 2 or err.shape[0] != t.shape[0]:
        raise ValueError(f"e_f must have shape (T, M) with T = {t.shape[0]}, got {err.shape}")
    if tolerance <= 0:
        raise ValueError(f"tolerance must be > 0, got {tolerance}")
    out: list[float | None] = []
    for col in err.T:
        outside = np.flatnonzero(col >= tolerance)
        if outside.size == 0:
            out.append(float(t[0]) if t.size else None)
        elif outside[-1] == t.size - 1:
            out.append(None)
        else:
            out.append(float(t[outside[-1] + 1]))
    return out


def convergence_time(times: ArrayLike, e_f: ArrayLike, tolerance: float) -> float | None:
    """Formation convergence time [s]: the latest follower's, ``None`` if any never settles."""
    per_robot = convergence_times(times, e_f, tolerance)
    if any(t is None for t in per_robot):
        return None
    return max((t for t in per_robot if t is not None), default=0.0)


def reform_time(
    times: ArrayLike,
    e_f: ArrayLike,
    tolerance: float,
    start: int,
    end: int | None = None,
    switched_at: float | None = None,
) -> float | None:
    """Re-forming time [s] after a formation switch at sample ``start``: the
    :func:`convergence_time` of the samples ``start:end`` (the next switch's, or the run's
    end), less the switch's time ``switched_at`` [s] (by default sample ``start``'s: the
    same unless the switch's own tick has no sample, a tick a live measurement skipped);
    0 when ``e_f`` ``(T, M)`` has no column (nothing moved), ``None`` if some column is not
    in the tolerance for good by ``end`` (or there is no sample)."""
    t = np.asarray(times, dtype=float)[start:end]
    err = np.asarray(e_f, dtype=float)[start:end]
    if t.size == 0:
        return None
    if err.ndim != 2 or err.shape[1] == 0:
        return 0.0
    settled = convergence_time(t, err, tolerance)
    since = float(t[0]) if switched_at is None else switched_at
    return None if settled is None else settled - since


def lyapunov(
    errors: FloatArray, t: FloatArray | float, k_theta: float, k_y: float, d: float
) -> FloatArray:
    """Eq. 29 with its signs restored, per follower ``(M,)``::

    V = (1 + e^-t) [ (x_e - d(1 - cos th_e))^2 / 2 + (y_e + d sin th_e + k_theta th_e)^2 / 2
                     + (1 - cos th_e) / k_y ]
    """
    x_e, y_e, th_e = errors
    bracket = (
        0.5 * (x_e - d * (1.0 - np.cos(th_e))) ** 2
        + 0.5 * (y_e + d * np.sin(th_e) + k_theta * th_e) ** 2
        + (1.0 - np.cos(th_e)) / k_y
    )
    return (1.0 + np.exp(-t)) * bracket


def lyapunov_increases(v: ArrayLike, rtol: float = 1e-6, atol: float = 1e-9) -> NDArray[np.intp]:
    """How many sampled steps of ``V`` ``(T, M)`` increased, per follower ``(M,)``."""
    arr = np.asarray(v, dtype=float)
    if arr.ndim != 2:
        raise ValueError(f"V must have shape (T, M), got {arr.shape}")
    grow = np.diff(arr, axis=0) > rtol * np.abs(arr[:-1]) + atol
    return grow.sum(axis=0).astype(np.intp)
