"""l-psi's ``controller`` section::

    controller:
      law: lpsi
      gains: {a1: 1.5, a2: 1.5}   # 1/s: l' = a1 (l_d - l), psi' = a2 (psi_d - psi)
      max_age: 0.5               # s

Desai, Ostrowski and Kumar give no gains for our robots either; the defaults put both loops
on the time constant of GCF's along-track gain ``k_x = 1.5`` (the README's gains policy:
one set for every case, never tuned per case).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from gcf_mesh import limits as lim
from gcf_mesh.errors import ScenarioError
from gcf_mesh.fields import Fields
from gcf_mesh.scenario import ControllerSpec, read_max_age

__all__ = ["DEFAULT_LPSI_GAINS", "LpsiControllerSpec", "read_lpsi_controller"]

DEFAULT_LPSI_GAINS = {"a1": 1.5, "a2": 1.5}


@dataclass(frozen=True)
class LpsiControllerSpec(ControllerSpec):
    """The separation and bearing gains ``a1``, ``a2`` [1/s]. A robot follows its own
    leader (its group leader; a group leader the path leader), whom Eq. 15's graphs (and
    the complete one) let it hear; the star, nearest and range graphs need not."""

    a1: float
    a2: float

    topologies: ClassVar[tuple[str, ...]] = ("grouped", "flat", "explicit")


def read_lpsi_controller(ctl: Fields, dt: float, d: float) -> LpsiControllerSpec:
    """The section above (its ``law`` already read and checked by the scenario reader). The
    law steers the point ``d`` ahead of the axle, so it needs ``d > 0``."""
    if d <= 0.0:
        raise ScenarioError(
            ctl.source,
            "d",
            f"expected d > 0 under law lpsi (it steers the point d ahead of the axle), got {d:g}",
        )
    gains = ctl.opt_node("gains")
    gain = {"gt": 0, "le": lim.MAX_GAIN}
    spec = LpsiControllerSpec(
        law=ctl.data["law"],
        a1=gains.number("a1", DEFAULT_LPSI_GAINS["a1"], **gain),
        a2=gains.number("a2", DEFAULT_LPSI_GAINS["a2"], **gain),
        max_age=read_max_age(ctl, dt),
    )
    gains.done()
    return spec
