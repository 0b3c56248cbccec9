"""What a PFC robot process computes each tick: its own step of the ring law (numpy,
imported when a PFC controller is built: only a PFC robot needs it)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

from gcf_mesh.laws.base import Controller, Inputs, Pose, Tick
from gcf_mesh.laws.pfc.scenario import PfcScenario
from gcf_mesh.messages import RobotState
from gcf_mesh.scenario import RunSpec

if TYPE_CHECKING:
    import numpy as np
    from numpy.typing import NDArray

    FloatArray = NDArray[np.float64]

__all__ = ["PfcController", "pfc_controller"]

Result = tuple["FloatArray", "FloatArray", "FloatArray"]
"""``(u (2,), frame (3,), reference (2,))``: what :meth:`PfcController.compute` returns."""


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
        self.path_index = 0  # PFC has no path leader: no path state to publish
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


def pfc_controller(s: RunSpec, robot_id: int, previous: Controller | None) -> Controller:
    """Robot ``robot_id``'s controller (the ring is fixed: ``previous`` changes nothing)."""
    if not isinstance(s, PfcScenario):
        raise TypeError("a PFC controller needs a PFC scenario")
    return PfcController(s, robot_id)
