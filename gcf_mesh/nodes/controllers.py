"""What a robot process computes each tick, per formation law, from its own pose and its
neighbours' states; :class:`~gcf_mesh.nodes.robot.RobotNode` does the I/O and timing.

Each controller returns the command and the estimate the robot publishes for its
neighbours (formation frame ``(theta_F, v_F, omega_F)`` and reference point), or None when
it cannot act (a follower with no fresh neighbour, a PFC robot missing a ring neighbour):
the robot then brakes.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from gcf_mesh.core.control import (
    LeaderLaw,
    consensus_reference,
    extrapolate,
    follower_inputs,
    slot_velocity,
)
from gcf_mesh.core.kinematics import point_velocity, rk4_step, saturate
from gcf_mesh.core.pfc import create_pfc_law, ring_point_velocity, unicycle_inputs
from gcf_mesh.laws import build_leader_law, build_tracking_law
from gcf_mesh.messages import RobotState
from gcf_mesh.pfc_scenario import PfcScenario
from gcf_mesh.scenario import RunSpec, Scenario

__all__ = ["Controller", "GcfController", "PfcController", "controller_for"]

FloatArray = NDArray[np.float64]
Result = tuple[FloatArray, FloatArray, FloatArray]
"""``(u (2,), frame (3,), reference (2,))``."""


class Controller(Protocol):
    """One robot's law. ``slot`` is published in its states (GCF: the formation slot [m];
    PFC: its radius ``R_i`` [m] and gap ``a*_i`` [rad])."""

    slot: tuple[float, float]

    def compute(
        self, pose: FloatArray, applied: FloatArray, fresh: Sequence[RobotState], now: float
    ) -> Result | None:
        """This tick's result from ``pose`` ``(3, 1)`` (at ``now`` [s]), the command being
        applied ``(2,)`` and the fresh neighbour states (in id order)."""
        ...


class GcfController:
    """GCF or Kanayama: the path leader follows its path, followers run the consensus
    (Eq. 13) and track their virtual leader (Eq. 28)."""

    def __init__(self, s: Scenario, robot_id: int, path: LeaderLaw | None = None) -> None:
        self.s = s
        row = s.adjacency[s.index(robot_id)]
        self.weights = {j: float(row[s.index(j)]) for j in s.neighbours(robot_id)}
        x, y = s.slots[robot_id]
        self.slot = (x, y)
        self.is_leader = robot_id == s.path_leader
        robot = s.robots[s.index(robot_id)]
        self.v_max, self.w_max = robot.v_max, robot.omega_max
        self.law = build_tracking_law(s)
        # A path law may keep state (waypoints): one that is running is carried over.
        self.path = path if path is not None else build_leader_law(s)

    def compute(
        self, pose: FloatArray, applied: FloatArray, fresh: Sequence[RobotState], now: float
    ) -> Result | None:
        if self.is_leader:
            u = np.array(self.path(pose[:, 0], now))
            u = saturate(u.reshape(2, 1), self.v_max, self.w_max)[:, 0]
            return u, np.array([pose[2, 0], u[0], u[1]]), pose[:2, 0].copy()
        if not fresh:
            return None
        s, d = self.s, self.s.d
        k = len(fresh)
        frames = np.array([st.formation for st in fresh], dtype=float).T
        slots = np.array([st.slot for st in fresh], dtype=float)
        if s.controller.consensus == "reference":
            points = np.array([st.reference for st in fresh], dtype=float)
            vel = slot_velocity(frames, slots, d)
        else:
            poses = np.array([st.pose for st in fresh], dtype=float).T
            inputs = np.array([st.inputs for st in fresh], dtype=float).T
            points = poses[:2].T.copy()
            vel = point_velocity(poses[2], inputs[0], inputs[1], d).T
        age = np.array([now - st.stamp for st in fresh])
        points, frames = extrapolate(points, vel, frames, age)
        weights = np.array([[self.weights[st.robot_id] for st in fresh]]).reshape(1, k)
        own = np.array(self.slot).reshape(1, 2)
        ref = consensus_reference(weights, points, slots, frames, own, d)
        u, _ = follower_inputs(pose, ref, self.law, d)
        u = saturate(u, self.v_max, self.w_max)[:, 0]
        return u, ref.frames[:, 0], ref.points[0]


class PfcController:
    """PFC on the ring: the robot's own step of :func:`~gcf_mesh.core.pfc.ring_point_velocity`
    over the 3-robot ring (behind, self, ahead), the neighbours' poses extrapolated to
    ``now`` along their published inputs; the published frame is ``(theta, v, omega)``
    of the robot itself and the reference its own position."""

    def __init__(self, s: PfcScenario, robot_id: int) -> None:
        self.s = s
        self.behind, self.ahead = s.ring_neighbours(robot_id)
        p, n = s.ring_position(robot_id), len(s.robots)
        trio = [(p - 1) % n, p, (p + 1) % n]
        self.radii, self.gaps = s.radii[trio], s.gaps[trio]
        self.slot = (float(s.radii[p]), float(s.gaps[p]))
        robot = s.robots[s.index(robot_id)]
        self.v_max, self.w_max = robot.v_max, robot.omega_max
        self.law = create_pfc_law(s.k_r, s.k_theta)

    def compute(
        self, pose: FloatArray, applied: FloatArray, fresh: Sequence[RobotState], now: float
    ) -> Result | None:
        by_id = {st.robot_id: st for st in fresh}
        if self.behind not in by_id or self.ahead not in by_id:
            return None
        s, d = self.s, self.s.d
        poses, inputs = [], []
        for st in (by_id[self.behind], None, by_id[self.ahead]):
            if st is None:
                poses.append(pose[:, 0])
                inputs.append(applied)
                continue
            p = np.array(st.pose, dtype=float).reshape(3, 1)
            u_j = np.array(st.inputs, dtype=float)
            age = now - st.stamp
            poses.append((rk4_step(p, u_j.reshape(2, 1), d, age) if age > 0 else p)[:, 0])
            inputs.append(u_j)
        trio, trio_inputs = np.column_stack(poses), np.column_stack(inputs)
        u_point, _, _ = ring_point_velocity(
            self.law,
            trio,
            trio_inputs,
            s.centre(now),
            np.array(s.target_velocity),
            self.radii,
            self.gaps,
            d,
            s.dt,
        )
        u = unicycle_inputs(trio[2, 1:2], u_point[1:2], d)
        u = saturate(u, self.v_max, self.w_max)[:, 0]
        return u, np.array([pose[2, 0], u[0], u[1]]), pose[:2, 0].copy()


def controller_for(s: RunSpec, robot_id: int, previous: Controller | None = None) -> Controller:
    """The controller of robot ``robot_id`` under ``s``'s law (``previous``: the one it
    replaces when the membership changes, whose path law carries on)."""
    if isinstance(s, PfcScenario):
        return PfcController(s, robot_id)
    if isinstance(s, Scenario):
        path = previous.path if isinstance(previous, GcfController) else None
        return GcfController(s, robot_id, path)
    raise TypeError(f"no controller for {type(s).__name__}")
