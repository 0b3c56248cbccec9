"""The linear sum assignment problem in plain Python: scipy's algorithm
(``scipy.optimize.linear_sum_assignment``, the shortest augmenting path of Crouse 2016, as
in scipy's ``rectangular_lsap.cpp``), step for step, so that it returns scipy's assignment
(ties included) on square cost matrices.

Why a second implementation: parsing a scenario with ``assign: optimal`` assigns slots, and
a robot process parses its scenario; importing scipy (and numpy) for a handful of slots
would cost it more memory than the rest of the robot. It is ``O(n^3)`` in Python, so
:mod:`gcf_mesh.scenario` uses it only up to :data:`PURE_MAX` robots and scipy beyond. A
unit test holds it to scipy on random and tie-heavy matrices.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

__all__ = ["PURE_MAX", "min_cost_assignment"]

PURE_MAX = 64
"""The largest problem :mod:`gcf_mesh.scenario` solves here rather than with scipy."""


def min_cost_assignment(cost: Sequence[Sequence[float]]) -> list[int]:
    """For a square cost matrix (finite entries), ``cols`` with row ``i`` assigned to column
    ``cols[i]`` at minimum total cost: scipy's ``linear_sum_assignment(cost)[1]``."""
    n = len(cost)
    if any(len(row) != n for row in cost):
        raise ValueError("the cost matrix must be square")
    u = [0.0] * n
    v = [0.0] * n
    path = [-1] * n
    col4row = [-1] * n
    row4col = [-1] * n
    for cur_row in range(n):
        # Shortest augmenting path from cur_row (Crouse's pseudocode, scipy's order).
        min_val = 0.0
        remaining = list(range(n - 1, -1, -1))  # reversed: a constant matrix gives identity
        sr = [False] * n
        sc = [False] * n
        shortest = [math.inf] * n
        i = cur_row
        sink = -1
        while sink == -1:
            index = -1
            lowest = math.inf
            sr[i] = True
            row = cost[i]
            for it, j in enumerate(remaining):
                r = min_val + row[j] - u[i] - v[j]
                if r < shortest[j]:
                    path[j] = i
                    shortest[j] = r
                # Among equal minima prefer an unassigned column (a new sink).
                if shortest[j] < lowest or (shortest[j] == lowest and row4col[j] == -1):
                    lowest = shortest[j]
                    index = it
            min_val = lowest
            j = remaining[index]
            if row4col[j] == -1:
                sink = j
            else:
                i = row4col[j]
            sc[j] = True
            remaining[index] = remaining[-1]
            remaining.pop()
        # Update the dual variables.
        u[cur_row] += min_val
        for k in range(n):
            if sr[k] and k != cur_row:
                u[k] += min_val - shortest[col4row[k]]
        for k in range(n):
            if sc[k]:
                v[k] -= min_val - shortest[k]
        # Augment the previous solution along the path.
        j = sink
        while True:
            k = path[j]
            row4col[j] = k
            col4row[k], j = j, col4row[k]
            if k == cur_row:
                break
    return col4row
