"""GCF's and Kanayama's ``V``: the paper's Lyapunov function, beside ``e_f`` against the
true slots that every formation law's meter measures
(:class:`~gcf_mesh.laws.slots.SlotMeter`)."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from gcf_mesh.core.metrics import lyapunov
from gcf_mesh.laws.gcf.gains import GcfControllerSpec
from gcf_mesh.laws.slots import Value
from gcf_mesh.scenario import Scenario

__all__ = ["paper_lyapunov"]

FloatArray = NDArray[np.float64]


def paper_lyapunov(scenario: Scenario) -> Value:
    """Eq. 29 (signs restored) with the scenario's ``k_theta``, ``k_y`` and ``d``."""
    c = scenario.controller
    if not isinstance(c, GcfControllerSpec):
        raise TypeError(f"{scenario.law} is not GCF or Kanayama")
    k_theta, k_y, d = c.k_theta, c.k_y, scenario.d

    def value(
        errors: FloatArray,
        t: FloatArray,
        followers: FloatArray,
        leaders: FloatArray,
        which: NDArray[np.intp],
    ) -> FloatArray:
        return lyapunov(errors, t, k_theta, k_y, d)

    return value
