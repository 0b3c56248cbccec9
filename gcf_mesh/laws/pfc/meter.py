"""Measuring a PFC run, live or from a recording."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from gcf_mesh.core.pfc import alpha_errors, pfc_error, polar
from gcf_mesh.laws.pfc.scenario import PfcScenario
from gcf_mesh.measurement import TickMeter
from gcf_mesh.scenario import RunSpec

__all__ = ["RingMeter"]

FloatArray = NDArray[np.float64]


class RingMeter(TickMeter):
    """PFC: every robot's error ``sqrt((r - R)^2 + (R Delta_alpha)^2)`` [m] (see
    :mod:`gcf_mesh.core.pfc`); ``V`` is ``e^2 / 2``. A robot's target is on its circle
    ``R_i`` at the angle its neighbours ask of it, ``theta_i - Delta_alpha_i``."""

    def _configure(self, scenario: RunSpec) -> tuple[tuple[int, ...], int | None]:
        if not isinstance(scenario, PfcScenario):
            raise TypeError("RingMeter measures PFC scenarios")
        self._pfc = scenario
        self._back = np.argsort(scenario.order)  # ring order -> index order
        return scenario.ids, None

    def _evaluate(self, poses: FloatArray, t: float) -> tuple[FloatArray, FloatArray, FloatArray]:
        s = self._pfc
        centre = s.centre(t)
        ring = poses[:, s.order]
        r, theta = polar(ring[:2].T, centre)
        dalpha, _, _ = alpha_errors(theta, np.zeros_like(theta), s.gaps)
        e = pfc_error(r, s.radii, dalpha)
        goal = theta - dalpha
        targets = centre[:, None] + s.radii * np.vstack((np.cos(goal), np.sin(goal)))
        return e[self._back], 0.5 * e[self._back] ** 2, targets[:, self._back]
