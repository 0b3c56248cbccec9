"""GCF, the paper's law (consensus reference, Eq. 13, and tracking, Eq. 28), and its
Kanayama tracking variant: one folder, two registered names (``gcf``, ``kanayama``).

What a robot process needs (the controller, the gains) is imported here; the simulator and
the meter, which need numpy, when first used.
"""

from __future__ import annotations

from dataclasses import replace
from typing import TYPE_CHECKING

from gcf_mesh.laws.base import Law
from gcf_mesh.laws.gcf.controller import gcf_controller
from gcf_mesh.laws.gcf.gains import read_gcf_controller

if TYPE_CHECKING:
    from gcf_mesh.laws.base import Run
    from gcf_mesh.measurement import TickMeter
    from gcf_mesh.scenario import RunSpec

__all__ = ["GCF", "KANAYAMA"]


def _simulate(spec: RunSpec) -> Run:
    from gcf_mesh.laws.gcf.simulate import simulate

    return simulate(spec)


def _prepare() -> None:
    from gcf_mesh.laws.gcf.simulate import prepare_kernels

    prepare_kernels()


def _meter(spec: RunSpec, history: bool) -> TickMeter:
    from gcf_mesh.laws.gcf.meter import paper_lyapunov
    from gcf_mesh.laws.slots import SlotMeter

    return SlotMeter(spec, history, value_for=paper_lyapunov)


GCF = Law(
    name="gcf",
    title="grouping consistent formation: consensus reference (Eq. 13), GCF tracking (Eq. 28)",
    section="controller",
    controller=gcf_controller,
    simulate=_simulate,
    meter=_meter,
    example="fig08_triangle_column.yaml",
    read_controller=read_gcf_controller,
    replans=True,
    prepare=_prepare,
)

KANAYAMA = replace(
    GCF, name="kanayama", title="consensus reference (Eq. 13), Kanayama's tracking law"
)
