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
  :mod:`gcf_mesh.core.metrics`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from gcf_mesh.core.control import (
    consensus_reference,
    extrapolate,
    follower_inputs,
    slot_velocity,
)
from gcf_mesh.core.kinematics import point_velocity, rk4_step, saturate
from gcf_mesh.core.metrics import (
    convergence_time,
    convergence_times,
    formation_error,
    lyapunov,
    lyapunov_increases,
    slot_errors,
    true_reference,
)
from gcf_mesh.laws import build_leader_law, build_tracking_law
from gcf_mesh.scenario import Scenario

__all__ = ["SimResult", "simulate"]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class SimResult:
    """A finished simulation, sampled at every control tick.

    ``times`` ``(T,)`` [s]; ``poses`` ``(T, 3, N)`` and ``inputs`` ``(T, 2, N)`` in robot index
    order; ``e_f`` and ``lyapunov`` ``(T, M)`` for the ``M`` followers ``follower_ids`` (every
    robot but the path leader); ``references`` ``(T, M, 2)`` the true slot points.
    """

    scenario: Scenario
    times: FloatArray
    poses: FloatArray
    inputs: FloatArray
    e_f: FloatArray
    lyapunov: FloatArray
    references: FloatArray
    follower_ids: tuple[int, ...]

    @property
    def convergence_times(self) -> dict[int, float | None]:
        """Per-follower convergence time [s], ``None`` if it never settles."""
        per = convergence_times(self.times, self.e_f, self.scenario.tolerance)
        return dict(zip(self.follower_ids, per, strict=True))

    @property
    def convergence_time(self) -> float | None:
        """Formation convergence time [s], ``None`` if some follower never settles."""
        return convergence_time(self.times, self.e_f, self.scenario.tolerance)

    @property
    def lyapunov_increases(self) -> dict[int, int]:
        """Sampled steps at which ``V`` grew, per follower (0 means ``dV/dt <= 0`` held)."""
        inc = lyapunov_increases(self.lyapunov)
        return {rid: int(n) for rid, n in zip(self.follower_ids, inc, strict=True)}

    def summary(self) -> dict[str, Any]:
        """A JSON-ready summary."""
        final = self.e_f[-1]
        return {
            "scenario": self.scenario.name,
            "law": self.scenario.controller.law,
            "topology": self.scenario.topology_mode,
            "tolerance": self.scenario.tolerance,
            "duration": float(self.times[-1]),
            "converged": self.convergence_time is not None,
            "convergence_time": _ms(self.convergence_time),
            "robots": {
                str(rid): {
                    "convergence_time": _ms(self.convergence_times[rid]),
                    "final_e_f": float(final[m]),
                    "peak_abs_e_f": float(np.abs(self.e_f[:, m]).max()),
                    "lyapunov_increases": self.lyapunov_increases[rid],
                }
                for m, rid in enumerate(self.follower_ids)
            },
        }


def _ms(t: float | None) -> float | None:
    """A sample time without the float noise of ``k * dt`` (1 us resolution)."""
    return None if t is None else round(t, 6)


def simulate(scenario: Scenario) -> SimResult:
    """Run ``scenario`` in process and return every tick's state."""
    n = len(scenario.robots)
    dt, d = scenario.dt, scenario.d
    lead = scenario.index(scenario.path_leader)
    fol = np.array([i for i in range(n) if i != lead], dtype=np.intp)
    weights = scenario.adjacency[fol]
    slots = scenario.slot_array()
    v_max = np.array([r.v_max for r in scenario.robots])
    w_max = np.array([r.omega_max for r in scenario.robots])
    law = build_tracking_law(scenario)
    path = build_leader_law(scenario)
    age = np.full(n, dt)

    by_reference = scenario.controller.consensus == "reference"

    poses = scenario.start_poses()
    # What each robot announced on start (see the module docstring).
    pub_points = poses[:2].T.copy()
    pub_vel = np.zeros((n, 2))
    pub_frames = np.vstack((poses[2], np.zeros(n), np.zeros(n)))

    steps = scenario.steps
    times: FloatArray = dt * np.arange(steps + 1, dtype=float)
    out_poses = np.empty((steps + 1, 3, n))
    out_inputs = np.empty((steps + 1, 2, n))
    for k in range(steps + 1):
        t = float(times[k])
        src_points, src_frames = extrapolate(pub_points, pub_vel, pub_frames, age)
        inputs = np.empty((2, n))
        frames = np.empty((3, n))
        points = poses[:2].T.copy()
        if fol.size:
            ref = consensus_reference(weights, src_points, slots, src_frames, slots[fol], d)
            inputs[:, fol], _ = follower_inputs(poses[:, fol], ref, law, d)
            frames[:, fol] = ref.frames
            if by_reference:
                points[fol] = ref.points
        inputs[:, lead] = path(poses[:, lead], t)
        inputs = saturate(inputs, v_max, w_max)
        frames[:, lead] = (poses[2, lead], inputs[0, lead], inputs[1, lead])
        out_poses[k] = poses
        out_inputs[k] = inputs

        # What each robot publishes at tick k, heard by its neighbours at tick k + 1.
        pub_points, pub_frames = points, frames
        if by_reference:
            pub_vel = slot_velocity(frames, slots, d)
        else:
            pub_vel = point_velocity(poses[2], inputs[0], inputs[1], d).T
        for _ in range(scenario.substeps):
            poses = rk4_step(poses, inputs, d, scenario.physics_dt)

    e_f, v_lyap, refs = measure(scenario, times, out_poses, out_inputs)
    ids = scenario.ids
    return SimResult(
        scenario=scenario,
        times=times,
        poses=out_poses,
        inputs=out_inputs,
        e_f=e_f,
        lyapunov=v_lyap,
        references=refs,
        follower_ids=tuple(ids[i] for i in fol),
    )


_MEASURE_CHUNK = 20_000
"""Follower-ticks measured at once: the error functions make a dozen temporaries per
sample, so whole runs at once would triple sim's memory (scenarios allow
:data:`~gcf_mesh.limits.MAX_ROBOT_TICKS` robot-ticks)."""


def measure(
    scenario: Scenario, times: FloatArray, poses: FloatArray, inputs: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """``e_f`` ``(T, M)``, Lyapunov ``V`` ``(T, M)`` and true slot points ``(T, M, 2)`` of a run
    given its ``poses`` ``(T, 3, N)`` and ``inputs`` ``(T, 2, N)``, in chunks of ticks."""
    n = poses.shape[2]
    lead = scenario.index(scenario.path_leader)
    fol = np.array([i for i in range(n) if i != lead], dtype=np.intp)
    t_count, m = times.size, fol.size
    e_f = np.empty((t_count, m))
    v_lyap = np.empty((t_count, m))
    points = np.empty((t_count, m, 2))
    step = max(1, _MEASURE_CHUNK // max(m, 1))
    for a in range(0, t_count, step):
        b = min(t_count, a + step)
        e_f[a:b], v_lyap[a:b], points[a:b] = _measure(
            scenario, fol, lead, times[a:b], poses[a:b], inputs[a:b]
        )
    return e_f, v_lyap, points


def _measure(
    scenario: Scenario,
    fol: NDArray[np.intp],
    lead: int,
    times: FloatArray,
    poses: FloatArray,
    inputs: FloatArray,
) -> tuple[FloatArray, FloatArray, FloatArray]:
    t_count, m = times.size, fol.size
    slots = np.tile(scenario.slot_array()[fol], (t_count, 1))
    leader_poses = np.repeat(poses[:, :, lead].T, m, axis=1)
    leader_inputs = np.repeat(inputs[:, :, lead].T, m, axis=1)
    followers = poses[:, :, fol].transpose(1, 0, 2).reshape(3, t_count * m)
    errors = slot_errors(leader_poses, leader_inputs, followers, slots, scenario.d)
    points = true_reference(leader_poses, leader_inputs, slots, scenario.d).points
    c = scenario.controller
    v_lyap = lyapunov(errors, np.repeat(times, m), c.k_theta, c.k_y, scenario.d)
    return (
        formation_error(errors).reshape(t_count, m),
        v_lyap.reshape(t_count, m),
        points.reshape(t_count, m, 2),
    )
