"""GCF, the paper's law (consensus reference, Eq. 13, and tracking, Eq. 28), and its
Kanayama tracking variant: one folder, two registered names (``gcf``, ``kanayama``)."""

from __future__ import annotations

from dataclasses import replace
from functools import partial

from gcf_mesh.laws.base import Law
from gcf_mesh.laws.formation import SlotMeter
from gcf_mesh.laws.gcf.controller import gcf_controller
from gcf_mesh.laws.gcf.gains import read_gcf_controller
from gcf_mesh.laws.gcf.meter import paper_lyapunov
from gcf_mesh.laws.gcf.simulate import simulate

__all__ = ["GCF", "KANAYAMA"]

GCF = Law(
    name="gcf",
    title="grouping consistent formation: consensus reference (Eq. 13), GCF tracking (Eq. 28)",
    section="controller",
    controller=gcf_controller,
    simulate=simulate,
    meter=partial(SlotMeter, value_for=paper_lyapunov),
    example="fig08_triangle_column.yaml",
    read_controller=read_gcf_controller,
    replans=True,
)

KANAYAMA = replace(
    GCF, name="kanayama", title="consensus reference (Eq. 13), Kanayama's tracking law"
)
