"""l-psi: the separation-bearing leader following of Desai, Ostrowski and Kumar (2001), the
classic baseline of leader-follower formations (:mod:`gcf_mesh.core.lpsi`). Every follower
keeps the distance and bearing its slot gives to its own leader (its group leader; a group
leader's is the path leader); the path leader follows its path."""

from __future__ import annotations

from functools import partial

from gcf_mesh.laws.base import Law
from gcf_mesh.laws.formation import SlotMeter
from gcf_mesh.laws.lpsi.controller import lpsi_controller
from gcf_mesh.laws.lpsi.gains import read_lpsi_controller
from gcf_mesh.laws.lpsi.simulate import lpsi_lyapunov, simulate_lpsi

__all__ = ["LPSI"]

LPSI = Law(
    name="lpsi",
    title="separation-bearing leader following (Desai, Ostrowski, Kumar 2001)",
    section="controller",
    controller=lpsi_controller,
    simulate=simulate_lpsi,
    meter=partial(SlotMeter, value_for=lpsi_lyapunov),
    example="fig08_triangle_column.yaml",
    read_controller=read_lpsi_controller,
    replans=True,
)
