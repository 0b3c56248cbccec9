"""PFC, the paper's comparison method (its reference [2]): robots on a ring about a target,
each hearing the robot ahead and behind (:mod:`gcf_mesh.core.pfc`)."""

from __future__ import annotations

from gcf_mesh.laws.base import Law
from gcf_mesh.laws.pfc.controller import pfc_controller
from gcf_mesh.laws.pfc.meter import RingMeter
from gcf_mesh.laws.pfc.scenario import parse_pfc
from gcf_mesh.laws.pfc.simulate import simulate_pfc

__all__ = ["PFC"]

PFC = Law(
    name="pfc",
    title="practical formation control on a ring (Xu et al. 2021)",
    section="pfc",
    controller=pfc_controller,
    simulate=simulate_pfc,
    meter=RingMeter,
    example="fig13_spiral_pfc.yaml",
    parse=parse_pfc,
)
