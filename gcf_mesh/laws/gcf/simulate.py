"""The in-process reference simulator: every robot in one vectorised, deterministic loop.

It models the same information flow as the distributed runtime in lockstep mode with an
ideal network, so the two can be compared on one scenario:

* at control tick ``k`` (time ``k * dt``) each robot reads its own pose and the states its
  neighbours published at tick ``k - 1`` (at tick 0, the announcement each robot makes on
  start: its start pose, zero velocity, and its own heading as its formation estimate);
* neighbour states are extrapolated by their age (one tick) with the senders' velocities;
  what a robot publishes as its point is its reference point or its position, as the
  scenario's ``controller.consensus`` says (:data:`gcf_mesh.core.control.CONSENSUS_MODES`);
* the path leader runs its path law; followers run the consensus reference and the tracking
  law; inputs are saturated to each robot's limits and held for the tick (zero-order hold)
  while the kinematics are integrated with RK4 at ``physics_dt``;
* ``e_f`` and ``V`` are measured at every tick against the true slots (see
  :mod:`gcf_mesh.core.metrics`);
* a scheduled formation switch (:func:`~gcf_mesh.scenario.formations_in_force`) gives every
  robot its new slot from its tick on; what neighbours heard at that tick was published with
  the slots of the tick before, as in the runtime (states carry their sender's slot).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from gcf_mesh.core.control import (
    TrackingLaw,
    consensus_reference,
    create_gcf_law,
    create_kanayama_law,
    extrapolate,
    follower_inputs,
    slot_velocity,
)
from gcf_mesh.core.kinematics import point_velocity, rk4_step, saturate
from gcf_mesh.laws.base import Run
from gcf_mesh.laws.formation import build_leader_law
from gcf_mesh.laws.gcf.gains import GcfControllerSpec
from gcf_mesh.laws.gcf.meter import paper_lyapunov
from gcf_mesh.laws.hearing import Hearing
from gcf_mesh.laws.slots import measure_phases, measure_slots, switch_extras
from gcf_mesh.scenario import RunSpec, Scenario, formations_in_force

__all__ = ["build_tracking_law", "measure", "simulate"]

FloatArray = NDArray[np.float64]


def build_tracking_law(scenario: Scenario) -> TrackingLaw:
    """The followers' tracking law (GCF Eq. 28 or Kanayama) with the scenario's gains."""
    c = _gains(scenario)
    if c.law == "gcf":
        return create_gcf_law(c.k_x, c.k_y, c.k_theta, c.k_a, c.k_b, scenario.d)
    return create_kanayama_law(c.k_x, c.k_y, c.k_theta)


def _gains(scenario: Scenario) -> GcfControllerSpec:
    c = scenario.controller
    if not isinstance(c, GcfControllerSpec):
        raise TypeError(f"{scenario.law} is not GCF or Kanayama")
    return c


def simulate(spec: RunSpec) -> Run:
    """Run ``spec`` in process and return every tick's state: ``error`` is ``e_f``
    (Eq. 32) and ``value`` the Lyapunov function (Eq. 29) of every follower against its true
    slot; the trace ``references`` ``(T, M, 2)`` holds the true slot points."""
    if not isinstance(spec, Scenario):
        raise TypeError("simulate runs formation scenarios")
    scenario = spec
    n = len(scenario.robots)
    dt, d = scenario.dt, scenario.d
    lead = scenario.index(scenario.path_leader)
    fol = np.array([i for i in range(n) if i != lead], dtype=np.intp)
    hearing = Hearing(scenario, fol)  # the graph of each tick (range: from the poses)
    phases = formations_in_force(scenario)
    switches = {k: p.slot_array() for k, p in phases[1:]}
    slots = scenario.slot_array()
    pub_slots = slots  # the slots the states heard were published with
    v_max = np.array([r.v_max for r in scenario.robots])
    w_max = np.array([r.omega_max for r in scenario.robots])
    law = build_tracking_law(scenario)
    path = build_leader_law(scenario)
    age = np.full(n, dt)

    by_reference = _gains(scenario).consensus == "reference"

    poses = scenario.start_poses()
    # What each robot announced on start (see the module docstring).
    pub_points = poses[:2].T.copy()
    pub_vel = np.zeros((n, 2))
    pub_frames = np.vstack((poses[2], np.zeros(n), np.zeros(n)))
    # Range: the positions the states carry, and their estimates' stamps [s].
    pub_pos = poses[:2].T.copy()
    pub_stamp = np.full(n, -dt)
    cut_ticks = 0

    steps = scenario.steps
    times: FloatArray = dt * np.arange(steps + 1, dtype=float)
    out_poses = np.empty((steps + 1, 3, n))
    out_inputs = np.empty((steps + 1, 2, n))
    for k in range(steps + 1):
        t = float(times[k])
        slots = switches.get(k, slots)
        if hearing.changes:
            age = t - pub_stamp
        src_points, src_frames = extrapolate(pub_points, pub_vel, pub_frames, age)
        weights = hearing.rows(poses[:2].T, pub_pos, age)
        on, off = fol, fol[:0]
        if hearing.changes:
            live = weights.any(axis=1)
            on, off, weights = fol[live], fol[~live], weights[live]
        inputs = np.empty((2, n))
        frames = np.empty((3, n))
        points = poses[:2].T.copy()
        if on.size:
            ref = consensus_reference(weights, src_points, pub_slots, src_frames, slots[on], d)
            inputs[:, on], _ = follower_inputs(poses[:, on], ref, law, d)
            frames[:, on] = ref.frames
            if by_reference:
                points[on] = ref.points
        if off.size:
            # Cut off from everyone: it brakes and repeats its last estimate, stamp and all,
            # as a robot process with no fresh neighbour does.
            cut_ticks += off.size
            inputs[:, off] = 0.0
            frames[:, off] = pub_frames[:, off]
            points[off] = pub_points[off] if by_reference else points[off]
        inputs[:, lead] = path(poses[:, lead], t)
        inputs = saturate(inputs, v_max, w_max)
        frames[:, lead] = (poses[2, lead], inputs[0, lead], inputs[1, lead])
        out_poses[k] = poses
        out_inputs[k] = inputs

        # What each robot publishes at tick k, heard by its neighbours at tick k + 1.
        pub_points, pub_frames, pub_slots = points, frames, slots
        if hearing.changes:
            pub_pos = poses[:2].T.copy()
            pub_stamp = np.where(np.isin(np.arange(n), off), pub_stamp, t)
        if by_reference:
            pub_vel = slot_velocity(frames, slots, d)
        else:
            pub_vel = point_velocity(poses[2], inputs[0], inputs[1], d).T
        for _ in range(scenario.substeps):
            poses = rk4_step(poses, inputs, d, scenario.physics_dt)

    measured = tuple(scenario.ids[i] for i in fol)
    e_f, v_lyap, refs = measure_phases(phases, times, out_poses, out_inputs, measure)
    ids = scenario.ids
    return Run(
        spec=scenario,
        times=times,
        poses=out_poses,
        inputs=out_inputs,
        measured=tuple(ids[i] for i in fol),
        error=e_f,
        value=v_lyap,
        traces={"references": refs},
        extras={
            "topology": scenario.topology_mode,
            **({"cut_off_ticks": cut_ticks} if hearing.changes else {}),
            **switch_extras(scenario, times, e_f, measured),
        },
    )


def measure(
    scenario: Scenario, times: FloatArray, poses: FloatArray, inputs: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """``e_f`` ``(T, M)``, Lyapunov ``V`` (Eq. 29) ``(T, M)`` and true slot points
    ``(T, M, 2)`` of a run given its ``poses`` ``(T, 3, N)`` and ``inputs`` ``(T, 2, N)``."""
    return measure_slots(scenario, times, poses, inputs, paper_lyapunov(scenario))
