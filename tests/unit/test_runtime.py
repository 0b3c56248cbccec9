"""Node logic over the in-memory transport: receiving, link emulation, stale data."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from gcf_mesh import keys
from gcf_mesh.laws import load_scenario
from gcf_mesh.membership import encode_members, plan_join
from gcf_mesh.messages import PlantPose, RobotState, Roster, VelocityCommand, decode, encode
from gcf_mesh.netem import LinkConfig
from gcf_mesh.nodes.plant import PlantNode
from gcf_mesh.nodes.robot import RobotNode
from gcf_mesh.nodes.runtime import (
    LOCKSTEP_AHEAD,
    RETIRED_LINKS,
    ROSTER_FORGET,
    ROSTER_PENDING,
    WINDOW_MARGIN,
    Counters,
    Inbox,
    LinkIn,
    Reporter,
    RosterFollower,
    RunClock,
    StopFlag,
    in_window,
    message_window,
    roster_lead,
)
from gcf_mesh.scenario import ClockSpec, NetworkSpec, Scenario
from gcf_mesh.transport import MemoryBus, MemoryTransport
from gcf_mesh.transport.memory import key_matches

FIG8 = Path(__file__).resolve().parents[2] / "configs" / "fig08_triangle_column.yaml"


def test_key_matching() -> None:
    assert key_matches("gcf/r/robot/*/state", "gcf/r/robot/3/state")
    assert not key_matches("gcf/r/robot/*/state", "gcf/r/robot/3/cmd")
    assert key_matches("gcf/r/**", "gcf/r/robot/3/state")
    assert key_matches("gcf/r/**", "gcf/r")
    assert not key_matches("gcf/r/robot/*", "gcf/r/robot/3/state")


def test_inbox_drops_and_counts_malformed() -> None:
    counters = Counters()
    inbox = Inbox(counters)
    cb = inbox.callback(PlantPose)
    cb("k", b"garbage")
    cb("k", encode(VelocityCommand(robot_id=1, seq=0, tick=0, stamp=0, wall=0, v=0, omega=0)))
    good = PlantPose(robot_id=1, seq=0, tick=0, stamp=0.0, wall=0.0, pose=(1.0, 2.0, 0.0))
    cb("k", encode(good))
    received = [msg for _, msg, _ in inbox.drain()]
    assert received == [good]
    assert counters.malformed == 2  # not msgpack, and a command where a pose belongs


def test_lockstep_link_rounds_delay_to_ticks() -> None:
    # 50 ms on a 50 ms tick is one tick; a state is never usable in the tick it was sent.
    link: LinkIn[str] = LinkIn.create("a->b", LinkConfig(latency=0.05), seed=1, dt=0.05)
    assert link.offer_at_tick("s3", tick=3, min_ticks=1)
    assert link.due(3.0) == [] and link.due(4.0) == ["s3"]
    slow: LinkIn[str] = LinkIn.create("a->b", LinkConfig(latency=0.12), seed=1, dt=0.05)
    slow.offer_at_tick("s3", tick=3, min_ticks=0)
    assert slow.due(5.0) == [] and slow.due(6.0) == ["s3"]  # ceil(0.12 / 0.05) = 3
    ideal: LinkIn[str] = LinkIn.create("p->b", LinkConfig(), seed=1, dt=0.05)
    ideal.offer_at_tick("p3", tick=3, min_ticks=0)
    assert ideal.due(3.0) == ["p3"]


def test_lossy_link_drops_deterministically() -> None:
    a: LinkIn[int] = LinkIn.create("x->y", LinkConfig(loss=0.5), seed=4, dt=0.05)
    b: LinkIn[int] = LinkIn.create("x->y", LinkConfig(loss=0.5), seed=4, dt=0.05)
    fate_a = [a.offer_at_tick(k, k, 1) for k in range(200)]
    fate_b = [b.offer_at_tick(k, k, 1) for k in range(200)]
    assert fate_a == fate_b and 60 < sum(fate_a) < 140
    assert a.model.stats.dropped == 200 - sum(fate_a)


class Harness:
    """Robot 1 of Fig. 8 (it hears 2, 3, 4, 5) on an in-memory bus, and what it publishes."""

    def __init__(self) -> None:
        # Lockstep: link emulation works in ticks, so no clock is needed.
        self.s = dataclasses.replace(load_scenario(FIG8), clock=ClockSpec("lockstep", 1.0))
        self.bus = MemoryBus()
        self.out: list[object] = []
        spy = MemoryTransport(self.bus)
        spy.subscribe("gcf/r/robot/1/*", lambda k, p: self.out.append(decode(p)))
        self.node = RobotNode(self.s, 1, MemoryTransport(self.bus), "r", StopFlag(install=False))
        self.feed = MemoryTransport(self.bus)

    def put(self, key: str, msg: object) -> None:
        self.feed.put(key, encode(msg))  # type: ignore[arg-type]
        for k, m, w in self.node.inbox.drain():
            self.node._receive(k, m, w, None)

    def state(self, j: int, tick: int, stamp: float) -> RobotState:
        x, y = self.s.slots[j]
        return RobotState(
            robot_id=j,
            seq=tick + 2,
            tick=tick,
            stamp=stamp,
            wall=0.0,
            pose=(x, y, 0.0),
            inputs=(1.0, 0.0),
            reference=(x, y),
            formation=(0.0, 1.0, 0.0),
            slot=(x, y),
            stale_neighbours=0,
        )


def test_robot_brakes_without_a_pose() -> None:
    h = Harness()
    h.node.step(0, 0.0)
    cmd = [m for m in h.out if isinstance(m, VelocityCommand)][-1]
    assert (cmd.v, cmd.omega) == (0.0, 0.0)


def test_robot_ignores_stale_neighbours_and_counts_them() -> None:
    h = Harness()
    h.node.tick = 20  # lockstep: the robot is at tick 20
    h.put(
        keys.plant_pose("r", 1),
        PlantPose(robot_id=1, seq=1, tick=20, stamp=1.0, wall=0.0, pose=(-5.0, 0.0, 0.0)),
    )
    h.put(keys.robot_state("r", 5), h.state(5, 19, 0.95))  # fresh
    h.put(keys.robot_state("r", 2), h.state(2, 2, 0.10))  # 0.9 s old: stale
    h.node._deliver(20.0)
    h.node.step(20, 1.0)
    state = [m for m in h.out if isinstance(m, RobotState)][-1]
    cmd = [m for m in h.out if isinstance(m, VelocityCommand)][-1]
    assert state.stale_neighbours == 3  # 2 (too old), 3 and 4 (never heard)
    assert cmd.v > 0.0  # it follows the fresh leader
    # With only stale neighbours it brakes.
    h.node.states.pop(5)
    h.node.step(21, 1.05)
    cmd = [m for m in h.out if isinstance(m, VelocityCommand)][-1]
    assert (cmd.v, cmd.omega) == (0.0, 0.0)


def test_robot_counts_forged_sender() -> None:
    h = Harness()
    # Robot 3's state published on robot 2's key: dropped and counted.
    h.put(keys.robot_state("r", 2), h.state(3, 1, 0.05))
    assert h.node.counters.malformed == 1 and 3 not in h.node.states


def test_robot_follows_like_the_simulator_at_tick_zero() -> None:
    from gcf_mesh.laws.gcf.simulate import simulate

    h = Harness()
    for j in (2, 3, 4, 5):
        peer = RobotNode(h.s, j, MemoryTransport(h.bus), "r", StopFlag(install=False))
        peer.announce()
    for k, m, w in h.node.inbox.drain():
        h.node._receive(k, m, w, None)
    start = h.s.robots[h.s.index(1)].pose
    h.put(
        keys.plant_pose("r", 1),
        PlantPose(robot_id=1, seq=1, tick=0, stamp=0.0, wall=0.0, pose=start),
    )
    h.node._deliver(0.0)
    h.node.step(0, 0.0)
    cmd = [m for m in h.out if isinstance(m, VelocityCommand)][-1]
    r = simulate(load_scenario(FIG8))
    assert np.allclose([cmd.v, cmd.omega], r.inputs[0, :, h.s.index(1)], atol=1e-12)


def test_stop_flag_without_handlers() -> None:
    flag = StopFlag(install=False)
    assert not flag.wait(0.0)
    flag.set()
    assert flag.is_set() and flag.wait(1.0)


@pytest.mark.parametrize("command", [True, False])
def test_memory_transport_liveliness(command: bool) -> None:
    bus = MemoryBus()
    seen: list[tuple[str, bool]] = []
    a, b = MemoryTransport(bus), MemoryTransport(bus)
    a.declare_token("gcf/r/alive/robot/1")
    b.watch_liveliness("gcf/r/alive/**", lambda k, alive: seen.append((k, alive)))
    a.publisher("x", command=command)
    a.close()
    assert seen == [("gcf/r/alive/robot/1", True), ("gcf/r/alive/robot/1", False)]


def test_robot_without_a_pose_repeats_its_last_estimate_not_zeros() -> None:
    h = Harness()
    h.node.step(0, 0.0)  # no pose yet: brake
    state = [m for m in h.out if isinstance(m, RobotState)][-1]
    x, y, th = h.s.robots[h.s.index(1)].pose
    # Its start announcement's content, with the announcement's own stamp (so neighbours
    # age it out), never a reference at the origin stamped "now".
    assert state.reference == (x, y) and state.formation == (th, 0.0, 0.0)
    assert state.stamp == -h.s.dt


# --- Windows: what a node accepts around its own clock ------------------------------------

FIG12 = Path(__file__).resolve().parents[2] / "configs" / "fig12_grouped.yaml"


def test_in_window_is_inclusive_on_both_sides() -> None:
    assert in_window(10, 10, 0, 0)
    assert in_window(7, 10, 3, 1) and in_window(11, 10, 3, 1)
    assert not in_window(6, 10, 3, 1) and not in_window(12, 10, 3, 1)
    assert not in_window(2**40, 10, 3, 1)


def test_message_window_sizes() -> None:
    s = load_scenario(FIG12)  # realtime, dt 0.05 s, max_age 0.5 s, ideal links
    w = message_window(s)
    assert (w.behind, w.ahead) == (10 + WINDOW_MARGIN, 10 + WINDOW_MARGIN)
    # A link's worst delay widens what may be behind: 0.1 s + 4 x 0.02 s is 4 ticks.
    slow = dataclasses.replace(
        s, network=NetworkSpec(LinkConfig(latency=0.1, jitter=0.02), {(2, 6): LinkConfig()})
    )
    assert message_window(slow).behind == math.ceil((0.5 + 0.18) / 0.05) + WINDOW_MARGIN
    assert message_window(slow).ahead == w.ahead
    # Lockstep: a robot and the plant are never more than a tick apart.
    lock = dataclasses.replace(s, clock=ClockSpec("lockstep", 1.0))
    assert message_window(lock).ahead == LOCKSTEP_AHEAD == 1
    # Stamps: a state's may be old (a repeated estimate), not in the future.
    assert w.stamp(-1e6, 10.0, oldest=False) and not w.stamp(-1e6, 10.0)
    assert w.stamp(10.0 + w.ahead * w.dt, 10.0)
    assert not w.stamp(10.0 + (w.ahead + 1) * w.dt, 10.0)
    assert not w.stamp(10.0 - (w.behind + 1) * w.dt, 10.0)


class RealtimeRig:
    """A node of Fig. 12 (realtime) on an in-memory bus, 5 s into its run."""

    def __init__(self) -> None:
        self.s = load_scenario(FIG12)
        self.bus = MemoryBus()
        self.feed = MemoryTransport(self.bus)
        self.clock = RunClock(start_wall=1_000.0, time_scale=1.0)
        self.now = 5.0  # s of run time "now"
        self.tick = 100

    def deliver(
        self, node: PlantNode | RobotNode, key: str, msg: object, at: float | None = None
    ) -> None:
        """Put ``msg`` on the bus; the node receives it as if it arrived at run time ``at``."""
        self.feed.put(key, encode(msg))  # type: ignore[arg-type]
        wall = self.clock.start_wall + (self.now if at is None else at)
        for k, m, _ in node.inbox.drain():
            node._receive(k, m, wall, self.clock)

    def cmd(
        self, rid: int, tick: int, v: float = 0.5, omega: float = 0.1, **kw: Any
    ) -> VelocityCommand:
        fields = {"seq": tick, "stamp": tick * self.s.dt, "wall": 1_005.0, **kw}
        return VelocityCommand(robot_id=rid, tick=tick, v=v, omega=omega, **fields)

    def state(self, j: int, tick: int, stamp: float | None = None) -> RobotState:
        x, y = self.s.slots[j]
        return RobotState(
            robot_id=j,
            seq=max(tick, 0),
            tick=tick,
            stamp=tick * self.s.dt if stamp is None else stamp,
            wall=1_005.0,
            pose=(x, y, 0.0),
            inputs=(1.0, 0.0),
            reference=(x, y),
            formation=(0.0, 1.0, 0.0),
            slot=(x, y),
            stale_neighbours=0,
        )

    def plant(self) -> PlantNode:
        return PlantNode(self.s, MemoryTransport(self.bus), "r", StopFlag(install=False))

    def robot(self, rid: int) -> RobotNode:
        return RobotNode(self.s, rid, MemoryTransport(self.bus), "r", StopFlag(install=False))


def test_plant_drops_and_counts_commands_outside_its_window() -> None:
    rig = RealtimeRig()
    plant = rig.plant()
    key = keys.robot_cmd("r", 6)
    ahead = plant.window.ahead
    for forged in (
        rig.cmd(6, 2**31 - 1),  # far future: would drive robot 6 for the rest of the run
        rig.cmd(6, rig.tick + ahead + 1),  # just beyond the window
        rig.cmd(6, rig.tick - plant.window.behind - 1),  # older than anything usable
        rig.cmd(6, rig.tick, stamp=1e8),  # a stamp that would never age out
    ):
        rig.deliver(plant, key, forged)
    assert plant.counters.out_of_window == 4 and plant.counters.malformed == 0
    # None reached the link emulation (its statistics and random stream are untouched).
    assert plant.links[6].model.stats.sent == 0
    assert plant.heard[6] == -1
    plant._inputs(rig.now, rig.now)
    assert 6 not in plant.latest
    # The real command, and one at the edge of the window, are taken.
    rig.deliver(plant, key, rig.cmd(6, rig.tick, v=0.7))
    rig.deliver(plant, key, rig.cmd(6, rig.tick + ahead, v=0.3))
    u = plant._inputs(rig.now, rig.now)
    assert plant.counters.out_of_window == 4
    assert plant.latest[6].tick == rig.tick + ahead
    assert u[0, plant.ids.index(6)] == 0.3


def test_a_command_at_the_edge_of_the_window_wins_only_until_the_clock_passes_it() -> None:
    rig = RealtimeRig()
    plant = rig.plant()
    key = keys.robot_cmd("r", 6)
    forged_tick = rig.tick + plant.window.ahead
    rig.deliver(plant, key, rig.cmd(6, forged_tick, v=2.0, omega=2.0))
    for k in range(rig.tick, forged_tick + 3):
        rig.now = k * rig.s.dt
        rig.deliver(plant, key, rig.cmd(6, k, v=0.1, omega=0.0))
        u = plant._inputs(rig.now + 1e-6, rig.now + 1e-6)  # arrivals are rounded wall times
    assert plant.latest[6].tick == forged_tick + 2  # the real commands took over
    assert u[0, plant.ids.index(6)] == 0.1


def test_plant_saturates_every_command_to_the_robots_own_limits() -> None:
    rig = RealtimeRig()
    plant = rig.plant()
    leader = rig.s.robots[rig.s.index(1)]
    follower = rig.s.robots[rig.s.index(6)]
    rig.deliver(plant, keys.robot_cmd("r", 1), rig.cmd(1, rig.tick, v=99.0, omega=-99.0))
    rig.deliver(plant, keys.robot_cmd("r", 6), rig.cmd(6, rig.tick, v=-99.0, omega=99.0))
    u = plant._inputs(rig.now, rig.now)
    n1, n6 = plant.ids.index(1), plant.ids.index(6)
    assert (u[0, n1], u[1, n1]) == (leader.v_max, -leader.omega_max)
    assert (u[0, n6], u[1, n6]) == (-follower.v_max, follower.omega_max)


def test_plant_keeps_a_pose_rather_than_leave_the_bounds() -> None:
    from gcf_mesh.limits import MAX_COORDINATE

    rig = RealtimeRig()
    plant = rig.plant()
    n = plant.ids.index(6)
    plant.poses[:, n] = (MAX_COORDINATE - 0.01, 0.0, 0.0)
    u = np.zeros((2, len(plant.ids)))
    u[0, n] = 2.0  # 0.1 m in one step: beyond the bounds
    before = plant.poses.copy()
    plant._step(u, 0.05)
    assert np.array_equal(plant.poses[:, n], before[:, n]) and plant.counters.held == 1
    u[0, n], u[0, 0] = 0.0, np.inf  # a non-finite input (none can arrive) is not integrated
    plant._step(u, 0.05)
    assert np.isfinite(plant.poses).all() and plant.counters.held == 2
    assert plant.poses[0, 0] == before[0, 0]


def _roster(s: Scenario, version: int, tick: int) -> Roster:
    return Roster(
        version=version,
        effective_tick=tick,
        start_wall=1_000.0,
        time_scale=1.0,
        scenario=s.text,
        members=encode_members(s),
        replies={},
    )


def test_plant_lets_go_of_a_robot_that_left() -> None:
    rig = RealtimeRig()
    plant = rig.plant()
    subscribers = len(rig.bus.subscribers)
    joined = plan_join(rig.s, group="b")
    rid = joined.robot_id
    rig.deliver(plant, keys.roster("r"), _roster(joined.scenario, 1, rig.tick))
    plant._follow_roster(rig.tick)
    assert rid in plant.ids and rid in plant.links and rid in plant.pubs
    rig.deliver(plant, keys.robot_cmd("r", rid), rig.cmd(rid, rig.tick))
    plant._inputs(rig.now, rig.now)
    assert rid in plant.latest
    rig.deliver(plant, keys.roster("r"), _roster(rig.s, 2, rig.tick + 1))
    plant._follow_roster(rig.tick + 1)
    assert rid not in plant.ids
    for held in (plant.links, plant.pubs, plant.latest, plant.heard):
        assert rid not in held
    assert set(plant.reporter.links) == {f"robot/{i}->plant" for i in rig.s.ids}
    # Its statistics are still reported, and carry on if it comes back with its id.
    report = plant.reporter.report()
    assert report.links[f"robot/{rid}->plant"]["sent"] == 1
    assert len(rig.bus.subscribers) == subscribers
    spare = plant.spare_pubs[rid]
    rig.deliver(plant, keys.roster("r"), _roster(joined.scenario, 3, rig.tick + 2))
    plant._follow_roster(rig.tick + 2)
    rig.deliver(plant, keys.robot_cmd("r", rid), rig.cmd(rid, rig.tick + 2))
    assert plant.reporter.report().links[f"robot/{rid}->plant"]["sent"] == 2
    assert plant.pubs[rid] is spare and not plant.spare_pubs  # its publisher, reused


def test_plant_keeps_a_bounded_number_of_spare_publishers() -> None:
    from gcf_mesh.nodes.plant import SPARE_PUBLISHERS

    rig = RealtimeRig()
    plant = rig.plant()
    s = rig.s
    for n in range(SPARE_PUBLISHERS + 10):  # newcomers with new ids, each gone again
        joined = plan_join(s, robot_id=100 + n)
        tick = rig.tick + 2 * n
        rig.now = tick * s.dt
        rig.deliver(plant, keys.roster("r"), _roster(joined.scenario, 2 * n + 1, tick))
        plant._follow_roster(tick)
        rig.deliver(plant, keys.roster("r"), _roster(s, 2 * n + 2, tick + 1))
        plant._follow_roster(tick + 1)
    assert plant.counters.out_of_window == 0
    assert len(plant.spare_pubs) == SPARE_PUBLISHERS and set(plant.pubs) == set(s.ids)
    assert len(plant.links) == len(s.ids)


def test_robot_drops_and_counts_states_and_poses_outside_its_window() -> None:
    rig = RealtimeRig()
    robot = rig.robot(6)
    w = robot.window
    pose = PlantPose(
        robot_id=6, seq=1, tick=rig.tick, stamp=rig.now, wall=1_005.0, pose=(1.0, 2.0, 0.0)
    )
    for forged in (
        dataclasses.replace(pose, tick=2**31 - 1),
        dataclasses.replace(pose, tick=rig.tick + w.ahead + 1),
        dataclasses.replace(pose, stamp=rig.now + 100.0),
        dataclasses.replace(pose, stamp=rig.now - 100.0),
    ):
        rig.deliver(robot, keys.plant_pose("r", 6), forged)
    for forged_state in (
        rig.state(7, 2**31 - 1),
        rig.state(7, rig.tick - w.behind - 1),
        rig.state(7, rig.tick, stamp=rig.now + 60.0),
        rig.state(7, -1, stamp=rig.now + 60.0),
    ):
        rig.deliver(robot, keys.robot_state("r", 7), forged_state)
    assert robot.counters.out_of_window == 8 and robot.counters.malformed == 0
    assert robot.pose_link.model.stats.sent == 0 and robot.state_links[7].model.stats.sent == 0
    robot._deliver(rig.now)
    assert robot.pose is None and 7 not in robot.states
    # A state whose estimate is old (a robot repeating its last one) is not out of window.
    rig.deliver(robot, keys.robot_state("r", 7), rig.state(7, rig.tick, stamp=-0.05))
    rig.deliver(robot, keys.plant_pose("r", 6), pose)
    robot._deliver(rig.now)
    assert robot.counters.out_of_window == 8
    assert robot.states[7].tick == rig.tick and robot.pose == pose


def test_a_far_future_state_cannot_pin_a_neighbour() -> None:
    rig = RealtimeRig()
    robot = rig.robot(6)
    key = keys.robot_state("r", 7)
    rig.deliver(robot, key, rig.state(7, 2**31 - 1))  # dropped
    edge = rig.tick + robot.window.ahead  # the furthest a forgery gets: a few ticks
    rig.deliver(robot, key, rig.state(7, edge))
    for k in range(rig.tick, edge + 2):
        rig.now = k * rig.s.dt
        rig.deliver(robot, key, rig.state(7, k))
        robot._deliver(rig.now)
    assert robot.states[7].tick == edge + 1


def test_robot_lets_go_of_a_neighbour_that_left() -> None:
    rig = RealtimeRig()
    robot = rig.robot(6)  # hears 2 and 7; a newcomer in group b is heard too
    subscribers, watchers = len(rig.bus.subscribers), len(rig.bus.watchers)
    joined = plan_join(rig.s, group="b")
    rid = joined.robot_id
    rig.deliver(robot, keys.roster("r"), _roster(joined.scenario, 1, rig.tick))
    robot._follow_roster(rig.tick)
    assert rid in robot.neighbours and rid in robot.listening
    assert len(rig.bus.subscribers) == subscribers + 1 and len(rig.bus.watchers) == watchers + 1
    rig.deliver(robot, keys.robot_state("r", rid), _state_of(joined.scenario, rid, rig.tick))
    robot._deliver(rig.now)
    assert rid in robot.states
    rig.deliver(robot, keys.roster("r"), _roster(rig.s, 2, rig.tick + 1))
    robot._follow_roster(rig.tick + 1)
    assert rid not in robot.neighbours
    assert len(rig.bus.subscribers) == subscribers and len(rig.bus.watchers) == watchers
    for held in (robot.listening, robot.state_links, robot.states, robot.heard):
        assert rid not in held
    assert f"robot/{rid}->robot/6" not in robot.reporter.links
    assert f"robot/{rid}->robot/6" in robot.reporter.report().links  # statistics stay
    # A state of the robot that left, still in flight, is dropped before decoding.
    rig.deliver(robot, keys.robot_state("r", rid), _state_of(joined.scenario, rid, rig.tick))
    assert rid not in robot.states and robot.counters.malformed == 0


def _state_of(s: Scenario, j: int, tick: int) -> RobotState:
    x, y = s.slots[j]
    return RobotState(
        robot_id=j,
        seq=tick,
        tick=tick,
        stamp=tick * s.dt,
        wall=1_005.0,
        pose=(x, y, 0.0),
        inputs=(1.0, 0.0),
        reference=(x, y),
        formation=(0.0, 1.0, 0.0),
        slot=(x, y),
        stale_neighbours=0,
    )


# --- Rosters ---------------------------------------------------------------------------------


def test_a_roster_far_ahead_of_the_clock_is_dropped_and_counted() -> None:
    s = load_scenario(FIG12)
    counters = Counters()
    follower = RosterFollower(s, counters)
    one = plan_join(s).scenario
    follower.offer(_roster(one, 5, 2**31 - 1), now_tick=100, wall=0.0)
    assert counters.out_of_window == 1 and follower.version == 0
    # The supervisor's own change (at most its lead and slack ahead) is taken.
    follower.offer(_roster(one, 5, 100 + roster_lead(s)), now_tick=100, wall=0.0)
    assert follower.version == 5 and follower.due(100 + roster_lead(s)) is not None
    assert follower.ahead >= roster_lead(s) + message_window(s).ahead


def test_an_absurd_roster_version_gives_way_to_the_supervisors_re_sends() -> None:
    s = load_scenario(FIG12)
    counters = Counters()
    follower = RosterFollower(s, counters)
    real = plan_join(s).scenario
    forged = plan_join(real).scenario
    follower.offer(_roster(real, 1, 100), now_tick=100, wall=0.0)
    assert follower.due(100) is not None
    follower.offer(_roster(forged, 2**40, 110), now_tick=100, wall=1.0)  # locks out v1 ...
    assert follower.version == 2**40
    for wall in (2.0, 3.0, 4.0):  # ... while it is fresh (it was never re-sent)
        follower.offer(_roster(real, 1, 100), now_tick=100, wall=wall)
        assert follower.version == 2**40
    follower.offer(_roster(real, 1, 100), now_tick=100, wall=1.0 + ROSTER_FORGET + 0.1)
    assert follower.version == 1
    back = follower.due(105)  # the forged change, still waiting, is gone with it
    assert back is not None and back.ids == real.ids
    assert follower.due(200) is None
    # The supervisor's next change is followed as ever.
    follower.offer(_roster(forged, 2, 210), now_tick=200, wall=6.0)
    assert follower.due(210) is not None and follower.version == 2
    assert counters.malformed == 0


def test_a_roster_version_that_is_re_sent_holds() -> None:
    s = load_scenario(FIG12)
    follower = RosterFollower(s, Counters())
    one = plan_join(s).scenario
    follower.offer(_roster(one, 7, 100), now_tick=100, wall=0.0)
    for wall in range(1, 20):  # re-sent every second, as the supervisor does
        follower.offer(_roster(one, 7, 100), now_tick=100, wall=float(wall))
        follower.offer(_roster(s, 3, 100), now_tick=100, wall=float(wall) + 0.5)  # stale
    assert follower.version == 7


def test_waiting_roster_changes_are_bounded_and_never_reverted() -> None:
    s = load_scenario(FIG12)
    follower = RosterFollower(s, Counters())
    one, two = plan_join(s).scenario, plan_join(plan_join(s).scenario).scenario
    follower.offer(_roster(one, 1, 150), now_tick=100, wall=0.0)
    follower.offer(_roster(two, 2, 120), now_tick=100, wall=0.0)  # newer, due earlier
    first = follower.due(130)
    assert first is not None and first.ids == two.ids
    assert follower.due(160) is None  # the older change, superseded, never comes back
    for v in range(3, 3 + 3 * ROSTER_PENDING):
        follower.offer(_roster(one if v % 2 else two, v, 100 + v), now_tick=100, wall=0.0)
    assert len(follower._pending) <= ROSTER_PENDING


def test_reporter_keeps_a_bounded_number_of_retired_links() -> None:
    class Sink:
        def put(self, payload: bytes) -> None:
            pass

    reporter = Reporter(Sink(), "plant", [], Counters())
    for i in range(1, RETIRED_LINKS + 50):
        link: LinkIn[int] = LinkIn.create(f"robot/{i}->plant", LinkConfig(), seed=1, dt=0.05)
        reporter.add(link)
        link.offer_at_tick(0, 0, 0)
        reporter.retire(link)
    report = reporter.report()
    assert len(report.links) == RETIRED_LINKS and not reporter.links
    assert f"robot/{RETIRED_LINKS + 49}->plant" in report.links  # the newest are kept
    assert "robot/1->plant" not in report.links


def test_only_the_last_report_is_final_and_it_goes_out_however_recent_the_last() -> None:
    sent: list[bytes] = []

    class Sink:
        def put(self, payload: bytes) -> None:
            sent.append(payload)

    reporter = Reporter(Sink(), "robot-1", [], Counters(), period=3600.0)
    reporter.tick()
    reporter.tick()  # within the period: nothing
    reporter.last()  # within the period too, but the supervisor waits for it
    reports = [decode(p) for p in sent]
    assert [r.final for r in reports] == [False, True]  # type: ignore[union-attr]


def test_a_full_inbox_drops_the_oldest_counts_them_and_keeps_its_own_items() -> None:
    counters = Counters()
    inbox = Inbox(counters, limit=5)
    cb = inbox.callback(PlantPose)
    inbox.push("alive", "token")
    for k in range(12):
        pose = PlantPose(robot_id=1, seq=k, tick=k, stamp=0.0, wall=0.0, pose=(0.0, 0.0, 0.0))
        cb("k", encode(pose))
    got = list(inbox.drain())
    assert got[0][1] == "token"
    assert [m.tick for _, m, _ in got[1:]] == [7, 8, 9, 10, 11], "the newest"
    assert counters.overflow == 7
    # The node reports it.
    report = Reporter(_Sink(), "robot-1", [], counters).report()
    assert decode(encode(report)).overflow == 7  # type: ignore[union-attr]


def test_drain_stops_at_what_was_there_when_it_began() -> None:
    # Under a flood faster than the loop, an endless drain never let the loop see its stop.
    inbox = Inbox(Counters())
    cb = inbox.callback(PlantPose)
    pose = encode(PlantPose(robot_id=1, seq=0, tick=0, stamp=0.0, wall=0.0, pose=(0, 0, 0)))
    for _ in range(3):
        cb("k", pose)
    seen = 0
    for _ in inbox.drain():
        seen += 1
        cb("k", pose)  # more arrives while the loop works
    assert seen == 3
    assert len(list(inbox.drain())) == 3


class _Sink:
    def put(self, payload: bytes) -> None:
        pass

    def close(self) -> None:
        pass
