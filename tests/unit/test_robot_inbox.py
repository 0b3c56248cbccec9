"""The robot's inbox (payloads decoded by its loop, not in the callbacks) and its Zenoh
runtime setting."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import pytest

from gcf_mesh import keys
from gcf_mesh.laws import load_scenario
from gcf_mesh.messages import Control, PlantPose, RobotState, encode
from gcf_mesh.nodes import robot as robot_module
from gcf_mesh.nodes.robot import ZENOH_RUNTIME, RobotNode, _RobotInbox
from gcf_mesh.nodes.runtime import Counters, RunClock, StopFlag
from gcf_mesh.scenario import ClockSpec
from gcf_mesh.transport import MemoryBus, MemoryTransport

FIG8 = Path(__file__).resolve().parents[2] / "configs" / "fig08_triangle_column.yaml"


def _pose(tick: int) -> PlantPose:
    return PlantPose(robot_id=1, seq=tick, tick=tick, stamp=tick * 0.05, wall=1.0, pose=(1, 2, 0))


def test_raw_payloads_are_decoded_when_drained_after_the_decoded_ones() -> None:
    counters = Counters()
    inbox = _RobotInbox(counters)
    raw = inbox.raw_callback(PlantPose)
    decoded = inbox.callback(Control)
    raw("k/pose", encode(_pose(1)))
    decoded("k/control", encode(Control(command="stop", stamp=0.0, wall=1.0)))
    raw("k/pose", b"\xff not msgpack")
    raw("k/pose", encode(Control(command="stop", stamp=0.0, wall=1.0)))  # the wrong type
    raw("k/pose", encode(_pose(2)))
    got = [(key, msg) for key, msg, _ in inbox.drain()]
    assert [key for key, _ in got] == ["k/control", "k/pose", "k/pose"]
    assert [msg.tick for _, msg in got[1:]] == [1, 2]
    assert counters.malformed == 2
    assert list(inbox.drain()) == []


def test_raw_payloads_do_not_wake_the_loop() -> None:
    inbox = _RobotInbox(Counters())
    inbox.raw_callback(PlantPose)("k", encode(_pose(1)))
    assert not inbox.wait(0.0)
    inbox.callback(PlantPose)("k", encode(_pose(1)))
    assert inbox.wait(0.0)


def test_raw_overflow_drops_the_oldest_and_counts() -> None:
    counters = Counters()
    inbox = _RobotInbox(counters, limit=3)
    raw = inbox.raw_callback(PlantPose)
    for tick in range(5):
        raw("k", encode(_pose(tick)))
    assert [msg.tick for _, msg, _ in inbox.drain()] == [2, 3, 4]
    assert counters.overflow == 2


@pytest.mark.parametrize("mode", ["realtime", "lockstep"])
def test_poses_and_states_reach_the_robot_either_way(mode: str) -> None:
    # Realtime robots decode in their loop, lockstep ones in the callbacks: same outcome.
    s = dataclasses.replace(load_scenario(FIG8), clock=ClockSpec(mode, 1.0))
    bus = MemoryBus()
    node = RobotNode(s, 1, MemoryTransport(bus), "r", StopFlag(install=False))
    feed = MemoryTransport(bus)
    clock = RunClock(start_wall=1_000.0, time_scale=1.0)
    x, y = s.slots[2]
    state = RobotState(2, 1, 1, 0.05, 1.0, (x, y, 0.0), (1.0, 0.0), (x, y), (0.0, 1.0, 0.0),
                       (x, y), 0)  # fmt: skip
    feed.put(keys.plant_pose("r", 1), encode(_pose(1)))
    feed.put(keys.robot_state("r", 2), encode(state))
    feed.put(keys.robot_state("r", 2), encode(dataclasses.replace(state, robot_id=3)))  # forged
    node.tick = 1
    for key, msg, _ in node.inbox.drain():
        node._receive(key, msg, 1_000.06, None if mode == "lockstep" else clock)
    node._deliver(2.0 if mode == "lockstep" else 1.0)
    assert node.pose is not None and node.pose.tick == 1
    assert node.states[2] == state
    assert node.counters.malformed == 1


def _main_env(monkeypatch: pytest.MonkeyPatch) -> dict[str, Any]:
    """The environment robot.main opens its transport with (the transport is a stub)."""
    seen: dict[str, Any] = {}

    class Opened(Exception):
        pass

    def fake_open(args: Any) -> Any:
        import os

        seen["ZENOH_RUNTIME"] = os.environ.get("ZENOH_RUNTIME")
        raise Opened

    monkeypatch.setattr("gcf_mesh.nodes.cli_args.open_transport", fake_open)
    monkeypatch.setattr(robot_module, "StopFlag", lambda: StopFlag(install=False))
    with pytest.raises(Opened):
        robot_module.main(
            ["--scenario", str(FIG8), "--id", "1", "--run", "r", "--connect", "tcp/127.0.0.1:9"]
        )
    return seen


def test_main_sets_the_zenoh_runtime_before_the_session(monkeypatch: pytest.MonkeyPatch) -> None:
    # Set, then deleted: so that the teardown removes what main sets.
    monkeypatch.setenv("ZENOH_RUNTIME", "")
    monkeypatch.delenv("ZENOH_RUNTIME")
    assert _main_env(monkeypatch)["ZENOH_RUNTIME"] == ZENOH_RUNTIME


def test_main_keeps_a_users_zenoh_runtime(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("ZENOH_RUNTIME", "(app:(worker_threads:2))")
    assert _main_env(monkeypatch)["ZENOH_RUNTIME"] == "(app:(worker_threads:2))"


def test_a_start_announcement_in_the_starts_lead_is_not_out_of_window() -> None:
    # Found by test_windows: at time scale 2 the run's clock is -0.6 s when the start
    # command comes (0.3 s wall of lead), and a neighbour's announcement (stamp -dt) that
    # arrived then looked 0.6 s ahead of it: counted out of window. An announcement is of
    # time zero; a forged one with a far stamp is still refused.
    s = dataclasses.replace(load_scenario(FIG8), clock=ClockSpec("realtime", 2.0))
    node = RobotNode(s, 1, MemoryTransport(MemoryBus()), "r", StopFlag(install=False))
    clock = RunClock(start_wall=1_000.0, time_scale=2.0)
    x, y = s.slots[2]
    hello = RobotState(2, 1, -1, -s.dt, 1.0, (x, y, 0.0), (0.0, 0.0), (x, y), (0.0, 0.0, 0.0),
                       (x, y), 0)  # fmt: skip
    node._receive(keys.robot_state("r", 2), hello, 1_000.0 - 0.345, clock)  # run time -0.69 s
    assert node.counters.out_of_window == 0 and node.states[2] == hello
    forged = dataclasses.replace(hello, robot_id=3, stamp=50.0)
    node._receive(keys.robot_state("r", 3), forged, 1_000.0 - 0.345, clock)
    assert node.counters.out_of_window == 1 and 3 not in node.states
