"""In-process simulation of PFC on our unicycles, beside GCF's
(:mod:`gcf_mesh.laws.gcf.simulate`): the same kinematics (Eq. 19, RK4), the same per-robot
limits, the same tolerance and the same definition of convergence time. Its error is the
ring error of :func:`gcf_mesh.core.pfc.pfc_error` [m] and its ``V`` is ``e^2 / 2``; the
radius error [m] and gap error [rad] are its traces."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from gcf_mesh.core.kinematics import rk4_step, saturate
from gcf_mesh.core.pfc import create_pfc_law, pfc_error, ring_point_velocity, unicycle_inputs
from gcf_mesh.laws.base import Run, require_ideal_network
from gcf_mesh.laws.pfc.scenario import PfcScenario
from gcf_mesh.scenario import RunSpec

__all__ = ["simulate_pfc"]

FloatArray = NDArray[np.float64]


def simulate_pfc(spec: RunSpec) -> Run:
    """Run ``s`` in process; robots hear their ring neighbours' current polar state (a
    robot process hears its neighbours' previous state extrapolated by one tick along their
    inputs, which is the same state when the plant's physics step is the control step)."""
    if not isinstance(spec, PfcScenario):
        raise TypeError("simulate_pfc runs PFC scenarios")
    s = spec
    require_ideal_network(s, "pfc")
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
    error = out_err[:, back]
    return Run(
        spec=s,
        times=s.dt * np.arange(steps + 1, dtype=float),
        poses=out_poses[:, :, back],
        inputs=out_inputs[:, :, back],
        measured=s.ids,
        error=error,
        value=0.5 * error**2,
        traces={"radius_error": out_rad[:, back], "dalpha": out_da[:, back]},
    )
