"""PFC, the paper's comparison method (its reference [2]): robots on a ring about a target,
each hearing the robot ahead and behind (:mod:`gcf_mesh.core.pfc`). Its files have a
``pfc`` section; everything of it that needs numpy is imported when first used."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from gcf_mesh.laws.base import Law
from gcf_mesh.laws.pfc.controller import pfc_controller
from gcf_mesh.laws.pfc.scenario import parse_pfc

if TYPE_CHECKING:
    from gcf_mesh.laws.base import Run
    from gcf_mesh.measurement import TickMeter
    from gcf_mesh.scenario import RunSpec

__all__ = ["PFC"]


def _simulate(spec: RunSpec) -> Run:
    from gcf_mesh.laws.pfc.simulate import simulate_pfc

    return simulate_pfc(spec)


def _meter(spec: RunSpec, history: bool) -> TickMeter:
    from gcf_mesh.laws.pfc.meter import RingMeter

    return RingMeter(spec, history)


def _parse(data: Any, text: str, source: str) -> RunSpec:
    return parse_pfc(data, text, source)


PFC = Law(
    name="pfc",
    title="practical formation control on a ring (Xu et al. 2021)",
    section="pfc",
    controller=pfc_controller,
    simulate=_simulate,
    meter=_meter,
    example="fig13_spiral_pfc.yaml",
    parse=_parse,
)
