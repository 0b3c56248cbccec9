"""What an l-psi robot process computes each tick: the path leader follows its path; every
other robot keeps its separation and bearing to its own leader (its group leader; a group
leader's is the path leader), from the leader's latest state extrapolated to now."""

from __future__ import annotations

import math
from collections.abc import Sequence

from gcf_mesh.core import scalar
from gcf_mesh.core.paths import LeaderLaw
from gcf_mesh.laws.base import Controller, Inputs, Pose, Tick
from gcf_mesh.laws.formation import FormationController, leader_of
from gcf_mesh.laws.lpsi.gains import LpsiControllerSpec
from gcf_mesh.messages import RobotState
from gcf_mesh.scenario import RunSpec, Scenario

__all__ = ["LpsiController", "lpsi_controller", "relative_slot"]


def relative_slot(s: Scenario, robot_id: int) -> tuple[float, float]:
    """Robot ``robot_id``'s slot relative to its leader's, in the formation frame [m]:
    where l-psi holds it in its leader's frame."""
    lead = leader_of(s, robot_id)
    return (
        s.slots[robot_id][0] - s.slots[lead][0],
        s.slots[robot_id][1] - s.slots[lead][1],
    )


class LpsiController(FormationController):
    """One robot under l-psi (:mod:`gcf_mesh.core.lpsi`), in plain floats.

    A follower uses only its leader's state: extrapolated by its age along the leader's
    published inputs (its point at its velocity, its heading at its turn rate, as GCF's
    consensus does), it gives the leader's pose and inputs to the law; without a fresh state
    of its leader the follower brakes. It publishes its own heading and command as its frame
    and, as its reference, the point its slot asks for."""

    def __init__(self, s: Scenario, robot_id: int, path: LeaderLaw | None = None) -> None:
        c = s.controller
        if not isinstance(c, LpsiControllerSpec):
            raise TypeError(f"{s.law} is not lpsi")
        super().__init__(s, robot_id, path)
        self.a1, self.a2 = c.a1, c.a2
        self.leader = None if self.is_leader else leader_of(s, robot_id)
        self.rel = relative_slot(s, robot_id) if not self.is_leader else (0.0, 0.0)
        self.l_d, self.psi_d = scalar.lpsi_slot(self.rel[0], self.rel[1], self.d)

    def follower_tick(self, pose: Pose, fresh: Sequence[RobotState], now: float) -> Tick | None:
        st = next((s for s in fresh if s.robot_id == self.leader), None)
        if st is None:
            return None
        leader, inputs = extrapolated(st, now - st.stamp, self.d)
        v, w = scalar.lpsi_inputs(
            leader, inputs, pose, self.l_d, self.psi_d, self.a1, self.a2, self.d
        )
        u = (scalar.clip(v, self.v_max), scalar.clip(w, self.w_max))
        c, s = math.cos(leader[2]), math.sin(leader[2])
        target = (
            leader[0] + c * self.rel[0] - s * self.rel[1],
            leader[1] + s * self.rel[0] + c * self.rel[1],
        )
        return u, (pose[2], u[0], u[1]), target


def extrapolated(st: RobotState, age: float, d: float) -> tuple[Pose, Inputs]:
    """A state's pose ``age`` [s] on along its inputs (its point at its velocity, its
    heading at its turn rate), and those inputs."""
    x, y, th = st.pose
    v, w = st.inputs
    vx, vy = scalar.point_velocity(th, v, w, d)
    return (x + vx * age, y + vy * age, scalar.wrap_angle(th + w * age)), (v, w)


def lpsi_controller(s: RunSpec, robot_id: int, previous: Controller | None) -> Controller:
    """Robot ``robot_id``'s controller (:meth:`FormationController.for_robot`)."""
    return LpsiController.for_robot(s, robot_id, previous)
