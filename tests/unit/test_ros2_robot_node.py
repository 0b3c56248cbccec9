"""The node of ``robot --ros2`` (``gcf_mesh.ros2.robot.Ros2RobotNode``) without ROS 2: a
stand-in base gives it odometry samples and takes its commands, a memory transport is the
mesh. It drives on its odometry (placed in the world), saturates its commands, publishes its
body pose, and brakes (zero command, no state) when the odometry is stale or the mesh lost."""

from __future__ import annotations

import dataclasses
import time
from pathlib import Path
from typing import Any

import pytest

from gcf_mesh import keys
from gcf_mesh.laws import load_scenario
from gcf_mesh.messages import BodyPose, PlantPose, RobotState, decode, encode
from gcf_mesh.nodes.runtime import RunClock, StopFlag
from gcf_mesh.ros2.frames import point_ahead, to_world
from gcf_mesh.ros2.odometry import OdomSample
from gcf_mesh.ros2.robot import Ros2Options, Ros2RobotNode, namespace_problem
from gcf_mesh.scenario import ClockSpec, Scenario
from gcf_mesh.transport import MemoryBus, MemoryTransport

CONFIGS = Path(__file__).resolve().parents[2] / "configs"
RUN = "node"
ORIGIN = (5.0, -2.0, 0.5)


class FakeBase:
    """What the node asks of :class:`~gcf_mesh.ros2.robot.Ros2Base`."""

    def __init__(self) -> None:
        self.sample: OdomSample | None = None
        self.commands: list[tuple[float, float]] = []

    def latest(self) -> OdomSample | None:
        return self.sample

    def drive(self, v: float, omega: float) -> None:
        self.commands.append((v, omega))


class Rig:
    def __init__(self, v_max: float = 2.0) -> None:
        s = load_scenario(CONFIGS / "fig12_grouped.yaml")
        assert isinstance(s, Scenario)
        robots = tuple(
            dataclasses.replace(r, external=True, v_max=v_max) if r.id == 5 else r for r in s.robots
        )
        self.s = dataclasses.replace(
            s, robots=robots, clock=ClockSpec(mode="realtime", time_scale=1.0)
        )
        bus = MemoryBus()
        self.mesh = MemoryTransport(bus)
        self.heard: dict[str, list[Any]] = {"state": [], "body": []}
        self.mesh.subscribe(
            keys.robot_state(RUN, 5), lambda k, p: self.heard["state"].append(decode(p))
        )
        self.mesh.subscribe(
            keys.robot_body(RUN, 5), lambda k, p: self.heard["body"].append(decode(p))
        )
        self.base = FakeBase()
        self.clock = RunClock(start_wall=time.time() - 10.0, time_scale=1.0)
        self.node = Ros2RobotNode(
            self.s,
            5,
            MemoryTransport(bus),
            RUN,
            StopFlag(install=False),
            self.base,  # type: ignore[arg-type]
            ORIGIN,
            self.clock,
        )

    def odometry(self, axle: tuple[float, float, float], v: float = 0.3, age: float = 0.0) -> None:
        now = time.time()
        self.base.sample = OdomSample(now - age, now, axle, v, 0.1)

    def tick(self, k: int = 200) -> None:
        t = k * self.s.dt
        self.node._deliver(t)
        self.node.step(k, t)


def test_it_drives_on_its_odometry_placed_in_the_world_and_reports_its_body() -> None:
    rig = Rig()
    rig.odometry((1.0, 2.0, 0.2))
    rig.tick()
    world = to_world(ORIGIN, point_ahead((1.0, 2.0, 0.2), rig.s.d))
    assert rig.node.pose is not None and rig.node.pose.pose == pytest.approx(world)
    assert len(rig.base.commands) == 1 and rig.base.commands[0] == rig.node.cmd
    (body,) = rig.heard["body"]
    assert isinstance(body, BodyPose) and body.pose == pytest.approx(world)
    assert body.inputs == pytest.approx((0.3, 0.1))
    assert body.stamp == pytest.approx(rig.clock.at(rig.base.sample.stamp))  # type: ignore[union-attr]
    (state,) = rig.heard["state"]
    assert isinstance(state, RobotState) and state.tick == 200


def test_its_commands_are_saturated_to_its_limits() -> None:
    rig = Rig(v_max=0.05)
    rig.odometry((-40.0, 30.0, 3.0))  # far from its slot: the law asks for more than 0.05
    for k in range(200, 205):
        rig.odometry((-40.0, 30.0, 3.0))
        for j in rig.node.neighbours:  # fresh neighbours, the path leader among them
            rig.node.states[j] = RobotState(
                robot_id=j,
                seq=k,
                tick=k,
                stamp=k * rig.s.dt,
                wall=time.time(),
                pose=(0.0, 0.0, 0.0),
                inputs=(1.0, 0.1),
                reference=(0.0, 0.0),
                formation=(0.0, 1.0, 0.1),
                slot=rig.s.slots[j],
                stale_neighbours=0,
            )
        rig.tick(k)
    assert max(abs(v) for v, _ in rig.base.commands) == pytest.approx(0.05)
    assert all(abs(w) <= 2.0 for _, w in rig.base.commands)


def test_stale_odometry_brakes_and_publishes_no_state() -> None:
    rig = Rig()
    rig.odometry((1.0, 2.0, 0.2), age=rig.s.max_age + 0.3)
    rig.tick()
    assert rig.base.commands == [(0.0, 0.0)] and rig.node.stale_ticks == 1
    assert rig.heard["state"] == [] and rig.heard["body"] == []
    rig.odometry((1.0, 2.0, 0.2))  # odometry back: it drives again
    rig.tick(201)
    assert len(rig.heard["state"]) == 1 and len(rig.heard["body"]) == 1


def test_no_odometry_at_all_brakes() -> None:
    rig = Rig()
    rig.tick()
    assert rig.base.commands == [(0.0, 0.0)] and rig.heard["state"] == []


def test_a_lost_mesh_brakes() -> None:
    rig = Rig()
    rig.node.last_roster = time.time() - 1.0 - rig.s.max_age - 0.1
    rig.odometry((1.0, 2.0, 0.2))
    rig.tick()
    assert rig.base.commands == [(0.0, 0.0)] and rig.node.lost_ticks == 1


def test_the_plant_s_pose_of_it_is_not_its_pose() -> None:
    rig = Rig()
    echo = PlantPose(robot_id=5, seq=1, tick=200, stamp=10.0, wall=time.time(), pose=(9, 9, 0))
    rig.mesh.put(keys.plant_pose(RUN, 5), encode(echo))
    for key, msg, wall in rig.node.inbox.drain():
        rig.node._receive(key, msg, wall, rig.clock)
    rig.node._deliver(10.0)
    assert rig.node.pose is None


def test_topics_and_namespaces() -> None:
    assert Ros2Options("/tb3_0").topic("odom") == "/tb3_0/odom"
    assert Ros2Options("robots/a/").topic("cmd_vel") == "/robots/a/cmd_vel"
    assert Ros2Options("/").topic("odom") == "/odom"
    assert Ros2Options("/a", odom_topic="wheel/odom").topic("odom") == "wheel/odom"
    assert namespace_problem("/tb3_0") is None and namespace_problem("/") is None
    for bad in ("/0abc", "/a b", "/a//b", "/a-b"):
        assert namespace_problem(bad) is not None, bad
