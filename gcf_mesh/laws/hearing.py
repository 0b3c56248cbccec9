"""Whom each follower hears at a tick of an in-process simulator: the one per-tick
adjacency hook of :mod:`gcf_mesh.laws.gcf.simulate`.

A fixed graph (``grouped``, ``flat``, ``explicit``, ``star``, ``nearest``) gives the same
rows of :attr:`~gcf_mesh.scenario.Scenario.adjacency` at every tick. Under ``range`` the rows
are rebuilt each tick from what each robot can know, as a robot process decides
(:class:`~gcf_mesh.laws.gcf.controller.GcfController`): its own pose at the tick and the
position each state it holds carries (:func:`~gcf_mesh.core.topology.range_adjacency`),
among the states still fresh (no older than ``controller.max_age``). A follower whose row
is then empty is cut off and brakes, as a robot process with no fresh neighbour does.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from gcf_mesh.core.topology import range_adjacency
from gcf_mesh.scenario import Scenario

__all__ = ["Hearing"]

FloatArray = NDArray[np.float64]


class Hearing:
    """The followers' rows ``(M, N)`` of the graph at each tick (``followers``: their
    indices ``(M,)``)."""

    def __init__(self, s: Scenario, followers: NDArray[np.intp]) -> None:
        self.followers = followers
        self.changes = s.topology_changes
        """True when the rows change from tick to tick (``range``)."""
        self.radius = float(s.topology_radius or 0.0)
        self.max_age = s.max_age
        self.leader = s.index(s.path_leader)
        self._fixed = s.adjacency[followers]

    def rows(self, own: FloatArray, heard: FloatArray, age: FloatArray) -> FloatArray:
        """The followers' rows at a tick.

        Parameters
        ----------
        own : ``(N, 2)`` [m] each robot's own position at the tick.
        heard : ``(N, 2)`` [m] the position each robot's last state carried (or
            ``(N, N, 2)``, ``heard[i, j]`` what robot ``i`` holds for robot ``j``).
        age : ``(N,)`` [s] how old each state's estimate is (or ``(N, N)``, per receiver).

        A fixed graph returns its rows whatever the arguments (an ideal network: every state
        is a tick old, so fresh).
        """
        if not self.changes:
            return self._fixed
        a = range_adjacency(own, self.radius, self.leader, heard)
        # A state older than max_age is not used (a braking robot repeats its last estimate
        # with that estimate's stamp, so that it ages out).
        a = a * (np.asarray(age) <= self.max_age)
        return np.asarray(a[self.followers])
