"""In-process simulation of PFC on our unicycles, beside :mod:`gcf_mesh.simulate` for GCF:
the same kinematics (Eq. 19, RK4), the same per-robot limits, the same tolerance and the
same definition of convergence time."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from gcf_mesh.core.kinematics import rk4_step, saturate
from gcf_mesh.core.metrics import convergence_time, convergence_times
from gcf_mesh.core.pfc import create_pfc_law, pfc_error, ring_point_velocity, unicycle_inputs
from gcf_mesh.pfc_scenario import PfcScenario

__all__ = ["PfcResult", "simulate_pfc"]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class PfcResult:
    """Every tick of a PFC run: ``poses`` ``(T, 3, N)``; ``error``, ``radius_error`` and
    ``dalpha`` ``(T, N)`` in robot index order."""

    scenario: PfcScenario
    times: FloatArray
    poses: FloatArray
    inputs: FloatArray
    error: FloatArray
    radius_error: FloatArray
    dalpha: FloatArray

    @property
    def convergence_time(self) -> float | None:
        return convergence_time(self.times, self.error, self.scenario.tolerance)

    def summary(self) -> dict[str, Any]:
        per = convergence_times(self.times, self.error, self.scenario.tolerance)
        t = self.convergence_time
        return {
            "scenario": self.scenario.name,
            "law": "pfc",
            "tolerance": self.scenario.tolerance,
            "duration": float(self.times[-1]),
            "converged": t is not None,
            "convergence_time": None if t is None else round(t, 6),
            "robots": {
                str(r.id): {
                    "convergence_time": None if c is None else round(c, 6),
                    "final_error": float(self.error[-1, n]),
                    "peak_error": float(self.error[:, n].max()),
                }
                for n, (r, c) in enumerate(zip(self.scenario.robots, per, strict=True))
            },
        }


def simulate_pfc(s: PfcScenario) -> PfcResult:
    """Run ``s`` in process; robots hear their ring neighbours' current polar state (a
    robot process hears its neighbours' previous state extrapolated by one tick along their
    inputs, which is the same state when the plant's physics step is the control step)."""
    n = len(s.robots)
    order = s.order
    law = create_pfc_law(s.k_r, s.k_theta)
    target = np.array(s.target)
    v_c = np.array(s.target_velocity)
    v_max = np.array([r.v_max for r in s.robots])[order]
    w_max = np.array([r.omega_max for r in s.robots])[order]
    poses = np.array([r.pose for r in s.robots], dtype=float).T[:, order]
    inputs = np.zeros((2, n))
    steps = s.steps
    out_poses = np.empty((steps + 1, 3, n))
    out_inputs = np.empty((steps + 1, 2, n))
    out_err = np.empty((steps + 1, n))
    out_rad = np.empty((steps + 1, n))
    out_da = np.empty((steps + 1, n))
    for k in range(steps + 1):
        centre = target + v_c * (k * s.dt)
        u, r, dalpha = ring_point_velocity(
            law, poses, inputs, centre, v_c, s.radii, s.gaps, s.d, s.dt
        )
        inputs = saturate(unicycle_inputs(poses[2], u, s.d), v_max, w_max)
        out_poses[k], out_inputs[k] = poses, inputs
        out_err[k] = pfc_error(r, s.radii, dalpha)
        out_rad[k], out_da[k] = r - s.radii, dalpha
        poses = rk4_step(poses, inputs, s.d, s.dt)
    back = np.argsort(order)  # ring order -> robot index order
    return PfcResult(
        s,
        s.dt * np.arange(steps + 1, dtype=float),
        out_poses[:, :, back],
        out_inputs[:, :, back],
        out_err[:, back],
        out_rad[:, back],
        out_da[:, back],
    )
