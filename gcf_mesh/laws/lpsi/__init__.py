"""l-psi: the separation-bearing leader following of Desai, Ostrowski and Kumar (2001), the
classic baseline of leader-follower formations (:mod:`gcf_mesh.core.lpsi`). Every follower
keeps the distance and bearing its slot gives to its own leader (its group leader; a group
leader's is the path leader); the path leader follows its path.

What a robot process needs (the controller, the gains) is imported here; the simulator and
the meter, which need numpy, when first used.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from gcf_mesh.laws.base import Law
from gcf_mesh.laws.lpsi.controller import lpsi_controller
from gcf_mesh.laws.lpsi.gains import read_lpsi_controller

if TYPE_CHECKING:
    from gcf_mesh.laws.base import Run
    from gcf_mesh.measurement import TickMeter
    from gcf_mesh.scenario import RunSpec

__all__ = ["LPSI"]


def _simulate(spec: RunSpec) -> Run:
    from gcf_mesh.laws.lpsi.simulate import simulate_lpsi

    return simulate_lpsi(spec)


def _meter(spec: RunSpec, history: bool) -> TickMeter:
    from gcf_mesh.laws.lpsi.simulate import lpsi_lyapunov
    from gcf_mesh.laws.slots import SlotMeter

    return SlotMeter(spec, history, value_for=lpsi_lyapunov)


LPSI = Law(
    name="lpsi",
    title="separation-bearing leader following (Desai, Ostrowski, Kumar 2001)",
    section="controller",
    controller=lpsi_controller,
    simulate=_simulate,
    meter=_meter,
    example="fig08_triangle_column.yaml",
    read_controller=read_lpsi_controller,
    replans=True,
)
