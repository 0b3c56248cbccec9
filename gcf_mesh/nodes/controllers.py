"""What a robot process computes each tick, per formation law, from its own pose and its
neighbours' states; :class:`~gcf_mesh.nodes.robot.RobotNode` does the I/O and timing.

Each controller returns the command and the estimate the robot publishes for its
neighbours (formation frame ``(theta_F, v_F, omega_F)`` and reference point), or None when
it cannot act (a follower with no fresh neighbour, a PFC robot missing a ring neighbour):
the robot then brakes.

Everything here is in plain floats (:meth:`Controller.tick`). GCF and Kanayama run the
scalar fast path of :mod:`gcf_mesh.core.scalar` (one robot's tick without numpy, which
costs microseconds per operation on arrays of one robot); it agrees with the numpy
reference of :mod:`gcf_mesh.core.control` to rounding, a unit test checks it. PFC runs the
numpy core (:meth:`PfcController.compute`), so only a PFC robot imports numpy (this module
does not: a GCF robot process saves numpy's memory).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Protocol

from gcf_mesh.core import scalar
from gcf_mesh.core.paths import LeaderLaw
from gcf_mesh.laws import build_leader_law
from gcf_mesh.messages import RobotState
from gcf_mesh.pfc_scenario import PfcScenario
from gcf_mesh.scenario import RunSpec, Scenario

if TYPE_CHECKING:
    import numpy as np
    from numpy.typing import NDArray

    FloatArray = NDArray[np.float64]

__all__ = ["Controller", "GcfController", "PfcController", "controller_for"]

Result = tuple["FloatArray", "FloatArray", "FloatArray"]
"""``(u (2,), frame (3,), reference (2,))``: what :meth:`PfcController.compute` returns."""

Pose = tuple[float, float, float]
"""``(x [m], y [m], theta [rad])``."""

Inputs = tuple[float, float]
"""``(v [m/s], omega [rad/s])``."""

Tick = tuple[Inputs, scalar.Frame, tuple[float, float]]
"""``((v, omega), (theta_F, v_F, omega_F), (x_ref, y_ref))``: the saturated command, the
formation-frame estimate and the reference point [m] a robot publishes."""


class Controller(Protocol):
    """One robot's law. ``slot`` is published in its states (GCF: the formation slot [m];
    PFC: its radius ``R_i`` [m] and gap ``a*_i`` [rad])."""

    slot: tuple[float, float]

    def tick(
        self, pose: Pose, applied: Inputs, fresh: Sequence[RobotState], now: float
    ) -> Tick | None:
        """This tick's result from ``pose`` (at ``now`` [s]), the command being applied and
        the fresh neighbour states (in id order); None: cannot act (brake)."""
        ...


class GcfController:
    """GCF or Kanayama: the path leader follows its path, followers run the consensus
    (Eq. 13) and track their virtual leader (Eq. 28), on the scalar fast path
    (:mod:`gcf_mesh.core.scalar`). The path laws of :mod:`gcf_mesh.core.control` are
    scalar already and are called as they are."""

    def __init__(self, s: Scenario, robot_id: int, path: LeaderLaw | None = None) -> None:
        self.s = s
        self.weights = s.weights(robot_id)
        x, y = s.slots[robot_id]
        self.slot = (float(x), float(y))
        self.is_leader = robot_id == s.path_leader
        robot = s.robots[s.index(robot_id)]
        self.v_max, self.w_max = float(robot.v_max), float(robot.omega_max)
        self.d = float(s.d)
        self.by_reference = s.controller.consensus == "reference"
        self.law = _scalar_tracking_law(s)
        # A path law may keep state (waypoints): one that is running is carried over.
        self.path = path if path is not None else build_leader_law(s)

    def tick(
        self, pose: Pose, applied: Inputs, fresh: Sequence[RobotState], now: float
    ) -> Tick | None:
        v_max, w_max = self.v_max, self.w_max
        if self.is_leader:
            v, w = self.path(pose, now)
            u = (scalar.clip(float(v), v_max), scalar.clip(float(w), w_max))
            return u, (pose[2], u[0], u[1]), (pose[0], pose[1])
        if not fresh:
            return None
        d, weights, wrap = self.d, self.weights, scalar.wrap_angle
        sources: list[scalar.Source] = []
        for st in fresh:
            frame = st.formation
            slot_x, slot_y = st.slot
            if self.by_reference:
                x, y = st.reference
                vx, vy = scalar.slot_velocity(frame, slot_x, slot_y, d)
            else:
                x, y, theta = st.pose
                vx, vy = scalar.point_velocity(theta, st.inputs[0], st.inputs[1], d)
            age = now - st.stamp
            sources.append(
                (
                    weights[st.robot_id],
                    x + vx * age,
                    y + vy * age,
                    slot_x,
                    slot_y,
                    wrap(frame[0] + frame[2] * age),
                    frame[1],
                    frame[2],
                )
            )
        (v, w), frame_out, reference = scalar.follower_inputs(
            pose, sources, self.slot[0], self.slot[1], self.law, d
        )
        return (scalar.clip(v, v_max), scalar.clip(w, w_max)), frame_out, reference


def _scalar_tracking_law(s: Scenario) -> scalar.ScalarLaw:
    """The scalar twin of :func:`gcf_mesh.laws.build_tracking_law`."""
    c = s.controller
    if c.law == "gcf":
        return scalar.scalar_gcf_law(c.k_x, c.k_y, c.k_theta, c.k_a, c.k_b, s.d)
    return scalar.scalar_kanayama_law(c.k_x, c.k_y, c.k_theta)


class PfcController:
    """PFC on the ring: the robot's own step of :func:`~gcf_mesh.core.pfc.ring_point_velocity`
    over the 3-robot ring (behind, self, ahead), the neighbours' poses extrapolated to
    ``now`` along their published inputs; the published frame is ``(theta, v, omega)``
    of the robot itself and the reference its own position."""

    def __init__(self, s: PfcScenario, robot_id: int) -> None:
        from gcf_mesh.core.pfc import create_pfc_law

        self.s = s
        self.behind, self.ahead = s.ring_neighbours(robot_id)
        p, n = s.ring_position(robot_id), len(s.robots)
        trio = [(p - 1) % n, p, (p + 1) % n]
        self.radii, self.gaps = s.radii[trio], s.gaps[trio]
        self.slot = (float(s.radii[p]), float(s.gaps[p]))
        robot = s.robots[s.index(robot_id)]
        self.v_max, self.w_max = robot.v_max, robot.omega_max
        self.law = create_pfc_law(s.k_r, s.k_theta)

    def tick(
        self, pose: Pose, applied: Inputs, fresh: Sequence[RobotState], now: float
    ) -> Tick | None:
        import numpy as np

        result = self.compute(
            np.array(pose, dtype=float).reshape(3, 1), np.array(applied, dtype=float), fresh, now
        )
        if result is None:
            return None
        u, frame, reference = result
        return (
            (float(u[0]), float(u[1])),
            (float(frame[0]), float(frame[1]), float(frame[2])),
            (float(reference[0]), float(reference[1])),
        )

    def compute(
        self, pose: FloatArray, applied: FloatArray, fresh: Sequence[RobotState], now: float
    ) -> Result | None:
        """This tick's result from ``pose`` ``(3, 1)`` (at ``now`` [s]), the command being
        applied ``(2,)`` and the fresh neighbour states (in id order), in numpy."""
        import numpy as np

        from gcf_mesh.core.kinematics import rk4_step, saturate
        from gcf_mesh.core.pfc import ring_point_velocity, unicycle_inputs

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
