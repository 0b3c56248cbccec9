"""Random start poses for Monte-Carlo studies: uniform in a rectangle, a minimum spacing apart.

``gcf-mesh sweep --starts random`` draws each seed's start set here. The draw is a pure
function of its arguments (the seed included), so a seed's start set is the same on every
machine, every Dask worker and at every point of a study that shares the robot count: two
topologies (or laws, or networks) at the same seed start from the same poses, and compare as
pairs.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

__all__ = ["DRAWS_PER_ROBOT", "STARTS_STREAM", "draw_starts"]

STARTS_STREAM = 0x57A27
"""Mixed into the seed (``SeedSequence([seed, STARTS_STREAM])``): the start poses are a
stream of their own, independent of the link emulation's draws from the same seed."""

DRAWS_PER_ROBOT = 10_000
"""Candidate points tried for one robot before the spacing is declared impossible to meet."""

_BATCH = 256  # candidates drawn at once: one numpy call instead of one per candidate


def draw_starts(
    seed: int,
    n: int,
    region: tuple[float, float, float, float],
    min_spacing: float,
    fixed: Sequence[tuple[float, float]] = (),
) -> NDArray[np.float64]:
    """``n`` start poses ``(3, n)`` (x [m], y [m], theta [rad]) drawn for ``seed``.

    Positions are uniform in ``region`` ``(xmin, xmax, ymin, ymax)`` [m], each at least
    ``min_spacing`` [m] from every other and from the ``fixed`` points [m] (robots that keep
    their poses, e.g. the path leader); headings uniform in ``[-pi, pi)``. Rejection
    sampling, robot after robot, in a fixed order of draws, so the result depends on the
    arguments only.

    Raises
    ------
    ValueError
        The spacing could not be met: some robot found no free point in
        :data:`DRAWS_PER_ROBOT` candidates (the message says which and how many were placed).
    """
    xmin, xmax, ymin, ymax = region
    if not (xmin < xmax and ymin < ymax):
        raise ValueError(f"expected xmin < xmax and ymin < ymax, got {list(region)}")
    if n < 0 or min_spacing < 0:
        raise ValueError("expected n >= 0 and min_spacing >= 0")
    rng = np.random.default_rng(np.random.SeedSequence([seed, STARTS_STREAM]))
    placed = np.empty((len(fixed) + n, 2))
    placed[: len(fixed)] = np.asarray(fixed, dtype=float).reshape(-1, 2)
    count = len(fixed)
    gap2 = min_spacing * min_spacing
    for k in range(n):
        tried = 0
        while True:
            if tried >= DRAWS_PER_ROBOT:
                raise ValueError(
                    f"could not place robot {k + 1} of {n} at least {min_spacing:g} m from the "
                    f"others in [{xmin:g}, {xmax:g}] x [{ymin:g}, {ymax:g}] m "
                    f"({DRAWS_PER_ROBOT} draws): expected a larger region or a smaller spacing"
                )
            cand = np.column_stack(
                (rng.uniform(xmin, xmax, _BATCH), rng.uniform(ymin, ymax, _BATCH))
            )
            tried += _BATCH
            if count:
                diff = cand[:, None, :] - placed[None, :count, :]
                free = np.flatnonzero(((diff * diff).sum(axis=2) >= gap2).all(axis=1))
            else:
                free = np.arange(_BATCH)
            if free.size:
                placed[count] = cand[free[0]]
                count += 1
                break
    headings = rng.uniform(-math.pi, math.pi, n)
    return np.vstack((placed[len(fixed) :].T, headings))
