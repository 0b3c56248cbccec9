"""A robot whose body moves outside the plant (``robot --ros2``): marked in the membership,
refused where it cannot run, and republished by the plant from its measured body poses
instead of integrated (issue 22)."""

from __future__ import annotations

import dataclasses
import math
import time
from pathlib import Path

import pytest

from gcf_mesh import keys
from gcf_mesh.core.scalar import rk4_pose
from gcf_mesh.laws import load_scenario
from gcf_mesh.membership import (
    EXTERNAL_BODIES,
    MembershipError,
    decode_members,
    encode_members,
    parse_want,
    plan_join,
)
from gcf_mesh.messages import BodyPose, JoinRequest, VelocityCommand, encode
from gcf_mesh.nodes.plant import PlantNode
from gcf_mesh.nodes.runtime import RunClock, StopFlag
from gcf_mesh.nodes.supervisor import Supervisor
from gcf_mesh.scenario import ClockSpec, Scenario
from gcf_mesh.transport import MemoryBus, MemoryTransport

CONFIGS = Path(__file__).resolve().parents[2] / "configs"
RUN = "ext"
START = 1_000.0  # the run's time zero, wall [s]


def _scenario(mode: str = "realtime", time_scale: float = 1.0) -> Scenario:
    s = load_scenario(CONFIGS / "fig12_grouped.yaml")
    assert isinstance(s, Scenario)
    return dataclasses.replace(s, clock=ClockSpec(mode=mode, time_scale=time_scale))


def test_an_external_member_survives_the_roster_and_old_rosters_have_none() -> None:
    s = _scenario()
    plan = plan_join(s, external=True, v_max=1.5, omega_max=1.0)
    doc = encode_members(plan.scenario)
    assert doc["external"] == [plan.robot_id]
    back = decode_members(s, doc)
    assert [r.id for r in back.robots if r.external] == [plan.robot_id]
    assert "external" not in encode_members(s)  # none: the table is as before
    assert not any(r.external for r in decode_members(s, encode_members(s)).robots)


@pytest.mark.parametrize("external", [[99], ["4"], [True], "4", list(range(1, 40))], ids=repr)
def test_a_forged_external_list_is_refused(external: object) -> None:
    s = _scenario()
    doc = {**encode_members(s), "external": external}
    with pytest.raises(ValueError, match="external"):
        decode_members(s, doc)


def test_want_takes_external_as_a_flag_only() -> None:
    assert parse_want({"external": True}) == {"external": True}
    with pytest.raises(ValueError, match="external must be true or false"):
        parse_want({"external": 1})


@pytest.mark.parametrize(("mode", "scale"), [("lockstep", 1.0), ("realtime", 2.0)])
def test_a_ros2_robot_joins_realtime_runs_at_wall_speed_only(mode: str, scale: float) -> None:
    with pytest.raises(MembershipError, match="time_scale 1 only"):
        plan_join(_scenario(mode, scale), external=True)


def test_the_supervisor_of_a_lockstep_run_tells_a_ros2_robot_why() -> None:
    sup = Supervisor(
        _scenario("lockstep"), MemoryTransport(MemoryBus()), RUN, StopFlag(install=False), print
    )
    sup.start_wall = time.time()
    sup.members.start(sup.start_wall)
    for nonce, want in (("ros", {"external": True}), ("sim", {})):
        msg = JoinRequest(nonce=nonce, wall=time.time(), started=time.time(), want=want)
        sup._handle(keys.join(RUN, nonce), msg, time.time())
    assert sup.members.replies["ros"] == EXTERNAL_BODIES
    assert "a lockstep run waits for a fixed set" in str(sup.members.replies["sim"])


# --- the plant --------------------------------------------------------------------------------


class Rig:
    """A realtime plant of fig12 in which robot 4's body is external."""

    def __init__(self) -> None:
        base = _scenario()
        robots = tuple(
            dataclasses.replace(r, external=True) if r.id == 4 else r for r in base.robots
        )
        self.s = dataclasses.replace(base, robots=robots)
        self.bus = MemoryBus()
        self.feed = MemoryTransport(self.bus)
        self.plant = PlantNode(self.s, MemoryTransport(self.bus), RUN, StopFlag(install=False))
        self.clock = RunClock(start_wall=START, time_scale=1.0)
        self.n = self.s.index(4)

    def arrive(self, key: str, payload: bytes, at: float) -> None:
        self.feed.put(key, payload)
        for k, msg, _ in self.plant.inbox.drain():
            self.plant._receive(k, msg, START + at, self.clock)

    def body(
        self,
        stamp: float,
        pose: tuple[float, float, float],
        inputs: tuple[float, float],
        at: float,
        rid: int = 4,
        key_id: int = 4,
    ) -> None:
        msg = BodyPose(
            robot_id=rid,
            seq=1,
            tick=round(at / self.s.dt),
            stamp=stamp,
            wall=START,
            pose=pose,
            inputs=inputs,
        )
        self.arrive(keys.robot_body(RUN, key_id), encode(msg), at)


def test_the_plant_carries_a_body_pose_to_its_tick_by_the_body_s_own_velocity() -> None:
    rig = Rig()
    rig.body(0.96, (1.0, 2.0, 0.3), (0.4, 0.2), at=0.98)
    rig.plant._place_bodies(1.0)
    expected = rk4_pose(1.0, 2.0, 0.3, 0.4, 0.2, rig.s.d, 1.0 - 0.96)
    assert tuple(rig.plant.poses[:, rig.n]) == pytest.approx(expected, abs=1e-12)
    # A newer measurement replaces it; an older one does not.
    rig.body(1.01, (1.1, 2.0, 0.3), (0.0, 0.0), at=1.02)
    rig.body(0.99, (9.0, 9.0, 0.0), (0.0, 0.0), at=1.03)
    rig.plant._place_bodies(1.05)
    assert tuple(rig.plant.poses[:, rig.n]) == pytest.approx((1.1, 2.0, 0.3), abs=1e-12)


def test_a_body_s_velocity_is_saturated_and_an_old_measurement_is_held_where_it_was() -> None:
    rig = Rig()
    robot = rig.s.robots[rig.n]
    rig.body(1.0, (0.0, 0.0, 0.0), (50.0, 0.0), at=1.0)
    rig.plant._place_bodies(1.1)
    assert rig.plant.poses[0, rig.n] == pytest.approx(robot.v_max * 0.1)
    rig.plant._place_bodies(1.0 + rig.s.max_age + 0.2)  # no news for longer than max_age
    assert tuple(rig.plant.poses[:, rig.n]) == (0.0, 0.0, 0.0)


def test_the_plant_does_not_integrate_an_external_body() -> None:
    rig = Rig()
    before = rig.plant.poses.copy()
    for k in range(10):
        for rid in (4, 5):
            cmd = VelocityCommand(
                robot_id=rid, seq=k + 1, tick=k, stamp=k * rig.s.dt, wall=START, v=1.0, omega=0.5
            )
            rig.arrive(keys.robot_cmd(RUN, rid), encode(cmd), k * rig.s.dt)
    rig.plant._integrate_to(10 * rig.s.substeps, frozenset())
    assert tuple(rig.plant.poses[:, rig.n]) == tuple(before[:, rig.n])
    moved = rig.s.index(5)
    assert tuple(rig.plant.poses[:, moved]) != tuple(before[:, moved])


def test_body_poses_are_checked_like_commands() -> None:
    rig = Rig()
    rig.body(1.0, (1.0, 1.0, 0.0), (0.0, 0.0), at=1.0, rid=4, key_id=5)  # another's key
    assert rig.plant.counters.malformed == 1
    rig.body(1e5, (1.0, 1.0, 0.0), (0.0, 0.0), at=1.0)  # a far-future measurement
    rig.body(-50.0, (1.0, 1.0, 0.0), (0.0, 0.0), at=1.0)  # older than the window
    assert rig.plant.counters.out_of_window == 2
    rig.body(1.0, (1.0, 1.0, 0.0), (0.0, 0.0), at=1.0, rid=5, key_id=5)  # not external
    assert rig.plant.bodies == {}
    # One that the velocity would carry out of the wire's bounds is not taken.
    rig.body(1.0, (999_999.9, 0.0, 0.0), (2.0, 0.0), at=1.0)
    before = tuple(rig.plant.poses[:, rig.n])
    rig.plant._place_bodies(1.4)
    assert tuple(rig.plant.poses[:, rig.n]) == before and rig.plant.counters.held == 1


def test_a_body_that_left_is_forgotten() -> None:
    rig = Rig()
    rig.body(1.0, (1.0, 1.0, 0.0), (0.0, 0.0), at=1.0)
    assert 4 in rig.plant.bodies
    rig.plant._forget(4)
    assert 4 not in rig.plant.bodies and math.isfinite(rig.plant.poses[0, 0])
