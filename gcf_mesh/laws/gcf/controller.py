"""What a GCF or Kanayama robot process computes each tick, from its own pose and its
neighbours' states; :class:`~gcf_mesh.nodes.robot.RobotNode` does the I/O and timing.

It returns the command and the estimate the robot publishes for its neighbours (formation
frame ``(theta_F, v_F, omega_F)`` and reference point), or None when it cannot act (a
follower with no fresh neighbour, or under a ``range`` topology none within the radius):
the robot then brakes.

Everything here is in plain floats: the scalar fast path of :mod:`gcf_mesh.core.scalar`
(one robot's tick without numpy, which costs microseconds per operation on arrays of one
robot); it agrees with the numpy reference of :mod:`gcf_mesh.core.control` to rounding, a
unit test checks it.
"""

from __future__ import annotations

from collections.abc import Sequence

from gcf_mesh.core import scalar
from gcf_mesh.core.graph import in_range
from gcf_mesh.core.paths import LeaderLaw
from gcf_mesh.laws.base import Controller, Pose, Tick
from gcf_mesh.laws.formation import FormationController
from gcf_mesh.laws.gcf.gains import GcfControllerSpec
from gcf_mesh.messages import RobotState
from gcf_mesh.scenario import RunSpec, Scenario

__all__ = ["GcfController", "gcf_controller"]


class GcfController(FormationController):
    """GCF or Kanayama: the path leader follows its path, followers run the consensus
    (Eq. 13) and track their virtual leader (Eq. 28), on the scalar fast path
    (:mod:`gcf_mesh.core.scalar`). The path laws of :mod:`gcf_mesh.core.control` are
    scalar already and are called as they are."""

    def __init__(self, s: Scenario, robot_id: int, path: LeaderLaw | None = None) -> None:
        super().__init__(s, robot_id, path)
        self.s = s
        self.weights = s.weights(robot_id)
        assert isinstance(s.controller, GcfControllerSpec)
        self.by_reference = s.controller.consensus == "reference"
        self.law = _scalar_tracking_law(s)
        # Under a range topology the robot hears every robot (its weights name them all)
        # and uses the states of those within the radius (None: a fixed graph).
        self.radius = s.topology_radius if s.topology_changes else None

    def follower_tick(self, pose: Pose, fresh: Sequence[RobotState], now: float) -> Tick | None:
        r = self.radius
        if r is not None:
            # Who is in range: this robot's own pose and the position each state carries,
            # all it can know (the simulator decides with the same data, to the bit).
            x0, y0 = pose[0], pose[1]
            fresh = [st for st in fresh if in_range(x0, y0, st.pose[0], st.pose[1], r)]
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
        return (scalar.clip(v, self.v_max), scalar.clip(w, self.w_max)), frame_out, reference


def _scalar_tracking_law(s: Scenario) -> scalar.ScalarLaw:
    """The scalar twin of :func:`gcf_mesh.laws.gcf.simulate.build_tracking_law`."""
    c = s.controller
    assert isinstance(c, GcfControllerSpec)
    if c.law == "gcf":
        return scalar.scalar_gcf_law(c.k_x, c.k_y, c.k_theta, c.k_a, c.k_b, s.d)
    return scalar.scalar_kanayama_law(c.k_x, c.k_y, c.k_theta)


def gcf_controller(s: RunSpec, robot_id: int, previous: Controller | None) -> Controller:
    """Robot ``robot_id``'s controller (:meth:`FormationController.for_robot`)."""
    return GcfController.for_robot(s, robot_id, previous)
