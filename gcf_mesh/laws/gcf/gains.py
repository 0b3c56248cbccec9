"""GCF's and Kanayama's ``controller`` section::

    controller:
      law: gcf                 # or kanayama
      consensus: reference     # or position (gcf_mesh.core.control.CONSENSUS_MODES)
      gains: {k_x: 1.5, k_y: 2.0, k_theta: 0.5, k_a: 0.5, k_b: 0.5}
      max_age: 0.5             # s

The paper gives no gains; the defaults are the values every shipped scenario states (the
README's model section), so a file written for another formation law runs under
``--law gcf`` with them.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from gcf_mesh import limits as lim
from gcf_mesh.core.gains import CONSENSUS_MODES
from gcf_mesh.fields import Fields
from gcf_mesh.scenario import ControllerSpec, read_max_age

__all__ = ["DEFAULT_GAINS", "GcfControllerSpec", "read_gcf_controller"]

DEFAULT_GAINS = {"k_x": 1.5, "k_y": 2.0, "k_theta": 0.5, "k_a": 0.5, "k_b": 0.5}
"""The gains of every shipped scenario (not given by the paper)."""


@dataclass(frozen=True)
class GcfControllerSpec(ControllerSpec):
    """Tracking law (``gcf`` = Eq. 28, or ``kanayama``), what the consensus averages (see
    :data:`gcf_mesh.core.control.CONSENSUS_MODES`) and the gains."""

    consensus: Literal["reference", "position"]
    k_x: float
    k_y: float
    k_theta: float
    k_a: float
    k_b: float

    def metadata(self) -> dict[str, str]:
        return {"consensus": self.consensus}


def read_gcf_controller(ctl: Fields, dt: float, d: float) -> GcfControllerSpec:
    """The section above (its ``law`` already read and checked by the scenario reader)."""
    law = ctl.data["law"]
    consensus = ctl.string("consensus", "reference", choices=CONSENSUS_MODES)
    gains = ctl.opt_node("gains")
    gain = {"gt": 0, "le": lim.MAX_GAIN}
    split = {"ge": lim.MIN_GAIN_SPLIT, "le": 1.0}
    spec = GcfControllerSpec(
        law=law,
        consensus=consensus,  # type: ignore[arg-type]
        k_x=gains.number("k_x", DEFAULT_GAINS["k_x"], **gain),
        k_y=gains.number("k_y", DEFAULT_GAINS["k_y"], **gain),
        k_theta=gains.number("k_theta", DEFAULT_GAINS["k_theta"], **gain),
        k_a=gains.number("k_a", DEFAULT_GAINS["k_a"], **split),
        k_b=gains.number("k_b", DEFAULT_GAINS["k_b"], **split),
        max_age=read_max_age(ctl, dt),
    )
    if abs(spec.k_a + spec.k_b - 1.0) > 1e-9:
        raise gains.error("k_b", f"expected k_a + k_b = 1, got {spec.k_a:g} + {spec.k_b:g}")
    gains.done()
    return spec
