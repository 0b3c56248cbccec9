"""Node logic over the in-memory transport: receiving, link emulation, stale data."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from gcf_mesh import keys
from gcf_mesh.messages import PlantPose, RobotState, VelocityCommand, decode, encode
from gcf_mesh.netem import LinkConfig
from gcf_mesh.nodes.robot import RobotNode
from gcf_mesh.nodes.runtime import Counters, Inbox, LinkIn, StopFlag
from gcf_mesh.scenario import ClockSpec, load_scenario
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
    from gcf_mesh.simulate import simulate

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
