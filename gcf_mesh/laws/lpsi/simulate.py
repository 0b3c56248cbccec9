"""In-process simulation of l-psi, with the information flow of the distributed runtime in
lockstep on an ideal network (as GCF's, :mod:`gcf_mesh.laws.gcf.simulate`): at control tick
``k`` each follower reads its own pose and the state its leader published at tick ``k - 1``
(at tick 0, the leader's announcement: its start pose, zero inputs), extrapolated by its
age (one tick) along the leader's inputs; the path leader runs its path law; inputs are
saturated and held over the tick while RK4 integrates at ``physics_dt``."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from gcf_mesh.core.kinematics import point_velocity, rk4_step, saturate, wrap_angle
from gcf_mesh.core.lpsi import lpsi_inputs, lpsi_value, slot_separation_bearing
from gcf_mesh.laws.base import Run, require_ideal_network
from gcf_mesh.laws.formation import build_leader_law
from gcf_mesh.laws.lpsi.gains import LpsiControllerSpec
from gcf_mesh.laws.slots import (
    Value,
    followers_of,
    leader_indices,
    measure_phases,
    measure_slots,
    switch_extras,
)
from gcf_mesh.scenario import RunSpec, Scenario, formations_in_force

__all__ = ["lpsi_lyapunov", "simulate_lpsi", "slot_targets"]

FloatArray = NDArray[np.float64]


def _gains(spec: RunSpec) -> tuple[Scenario, LpsiControllerSpec]:
    if not isinstance(spec, Scenario) or not isinstance(spec.controller, LpsiControllerSpec):
        raise TypeError("expected an l-psi formation scenario")
    return spec, spec.controller


def slot_targets(s: Scenario) -> tuple[FloatArray, FloatArray]:
    """``(l_d, psi_d)`` ``(M,)`` of the followers (:func:`followers_of` order), from their
    slots relative to their own leaders'."""
    fol = followers_of(s)
    slots = s.slot_array()
    return slot_separation_bearing(slots[fol] - slots[leader_indices(s, fol)], s.d)


def lpsi_lyapunov(s: Scenario) -> Value:
    """:func:`gcf_mesh.core.lpsi.lpsi_value` of each follower to its own leader."""
    l_d, psi_d = slot_targets(s)
    d = s.d

    def value(
        errors: FloatArray,
        t: FloatArray,
        followers: FloatArray,
        leaders: FloatArray,
        which: NDArray[np.intp],
    ) -> FloatArray:
        return lpsi_value(leaders, followers, l_d[which], psi_d[which], d)

    return value


def simulate_lpsi(spec: RunSpec) -> Run:
    """Run ``spec`` in process (see the module docstring); ``error`` is ``e_f`` (Eq. 32)
    against the true slots, ``value`` l-psi's ``V``."""
    s, c = _gains(spec)
    require_ideal_network(s, "lpsi")
    n, dt, d = len(s.robots), s.dt, s.d
    lead = s.index(s.path_leader)
    fol = followers_of(s)
    leaders = leader_indices(s, fol)
    phases = formations_in_force(s)
    targets = {k: slot_targets(p) for k, p in phases[1:]}
    l_d, psi_d = slot_targets(s)
    v_max = np.array([r.v_max for r in s.robots])
    w_max = np.array([r.omega_max for r in s.robots])
    path = build_leader_law(s)

    poses = s.start_poses()
    pub_poses, pub_inputs = poses.copy(), np.zeros((2, n))  # the announcements
    steps = s.steps
    times: FloatArray = dt * np.arange(steps + 1, dtype=float)
    out_poses = np.empty((steps + 1, 3, n))
    out_inputs = np.empty((steps + 1, 2, n))
    for k in range(steps + 1):
        l_d, psi_d = targets.get(k, (l_d, psi_d))
        vel = point_velocity(pub_poses[2], pub_inputs[0], pub_inputs[1], d)
        heard = np.vstack((pub_poses[:2] + vel * dt, wrap_angle(pub_poses[2] + pub_inputs[1] * dt)))
        inputs = np.empty((2, n))
        if fol.size:
            inputs[:, fol] = lpsi_inputs(
                heard[:, leaders], pub_inputs[:, leaders], poses[:, fol], l_d, psi_d, c.a1, c.a2, d
            )
        inputs[:, lead] = path(poses[:, lead], float(times[k]))
        inputs = saturate(inputs, v_max, w_max)
        out_poses[k], out_inputs[k] = poses, inputs
        pub_poses, pub_inputs = poses, inputs
        for _ in range(s.substeps):
            poses = rk4_step(poses, inputs, d, s.physics_dt)

    measured = tuple(s.ids[int(i)] for i in fol)
    e_f, v, refs = measure_phases(
        phases,
        times,
        out_poses,
        out_inputs,
        lambda p, t, x, u: measure_slots(p, t, x, u, lpsi_lyapunov(p)),
    )
    return Run(
        spec=s,
        times=times,
        poses=out_poses,
        inputs=out_inputs,
        measured=tuple(s.ids[int(i)] for i in fol),
        error=e_f,
        value=v,
        traces={"references": refs},
        extras={"topology": s.topology_mode, **switch_extras(s, times, e_f, measured)},
    )
