"""Lockstep ticks run where their last input arrives (:class:`LockstepGate`): which thread
ticks, what waits for the gate to open, malformed input, timeouts, errors; and a whole
lockstep mesh on an in-memory bus still equals the simulator and repeats itself exactly."""

from __future__ import annotations

import dataclasses
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from gcf_mesh import keys
from gcf_mesh.laws import load_scenario
from gcf_mesh.laws.gcf.simulate import simulate
from gcf_mesh.messages import Control, PlantPose, Progress, encode
from gcf_mesh.netem import LinkConfig
from gcf_mesh.nodes.plant import PlantNode
from gcf_mesh.nodes.robot import RobotNode
from gcf_mesh.nodes.runtime import MEASURE_LEAD, Counters, Inbox, LockstepGate, StopFlag
from gcf_mesh.scenario import ClockSpec, NetworkSpec
from gcf_mesh.transport import MemoryBus, MemoryTransport

FIG8 = Path(__file__).resolve().parents[2] / "configs" / "fig08_triangle_column.yaml"


def _pose(tick: int) -> bytes:
    return encode(PlantPose(robot_id=1, seq=tick, tick=tick, stamp=0.0, wall=1.0, pose=(0, 0, 0)))


class Node:
    """A fake lockstep node: tick ``k`` needs pose ``k`` on key ``a`` and on key ``b``."""

    def __init__(self, timeout: float = 10.0, fail_at: int | None = None) -> None:
        self.counters = Counters()
        self.inbox = Inbox(self.counters)
        self.stop = StopFlag(install=False)
        self.tick = 0
        self.heard: dict[str, set[int]] = {"a": set(), "b": set()}
        self.ticks: list[tuple[int, int]] = []  # (tick, thread ident)
        self.timeouts = 0
        self.fail_at = fail_at
        self.gate = LockstepGate(
            self.inbox,
            self.counters,
            self.stop,
            self.receive,
            self.ready,
            self.step,
            timeout,
            self.timed_out,
        )
        self.on_a = self.gate.callback(PlantPose)
        self.on_b = self.gate.callback(PlantPose)

    def receive(self, key: str, msg: Any, wall: float) -> None:
        self.heard[key].add(msg.tick)

    def ready(self) -> bool:
        return all(self.tick in got for got in self.heard.values())

    def step(self) -> None:
        if self.tick == self.fail_at:
            raise RuntimeError("a tick failed")
        self.ticks.append((self.tick, threading.get_ident()))
        self.tick += 1

    def timed_out(self) -> None:
        self.timeouts += 1

    def start(self) -> threading.Thread:
        loop = threading.Thread(target=self.gate.run, daemon=True)
        loop.start()
        return loop

    def wait_for(self, ticks: int) -> None:
        deadline = time.time() + 5.0
        while len(self.ticks) < ticks and time.time() < deadline:
            time.sleep(0.001)


def _in_thread(fn: Any, *args: Any) -> int:
    """Call ``fn(*args)`` in a new thread; that thread's ident."""
    t = threading.Thread(target=fn, args=args)
    t.start()
    t.join()
    return t.ident or 0


def test_the_tick_runs_in_the_thread_of_its_last_input_not_the_loop() -> None:
    node = Node()
    loop = node.start()
    time.sleep(0.02)
    _in_thread(node.on_a, "a", _pose(0))
    assert node.ticks == []  # one input of two: not ready
    last = _in_thread(node.on_b, "b", _pose(0))
    assert node.ticks == [(0, last)]  # ticked in that callback, before it returned
    # The next tick's last input comes on the other key: it ticks there.
    _in_thread(node.on_b, "b", _pose(1))
    last = _in_thread(node.on_a, "a", _pose(1))
    assert node.ticks[1] == (1, last)
    assert loop.ident not in {ident for _, ident in node.ticks}
    node.stop.set()
    loop.join(2.0)
    assert not loop.is_alive()


def test_input_before_the_gate_opens_waits_in_the_inbox_and_ticks_on_opening() -> None:
    node = Node()
    node.on_a("a", _pose(0))
    node.on_b("b", _pose(0))
    assert node.ticks == [] and node.heard == {"a": set(), "b": set()}
    loop = node.start()
    node.wait_for(1)
    assert node.ticks[0] == (0, loop.ident)  # drained and ticked by the opening
    node.stop.set()
    loop.join(2.0)
    # Shut: input queues again and nothing ticks.
    node.on_a("a", _pose(1))
    node.on_b("b", _pose(1))
    assert len(node.ticks) == 1 and len(list(node.inbox.drain())) == 2


def test_a_malformed_payload_is_counted_and_never_raised() -> None:
    node = Node()
    loop = node.start()
    node.on_a("a", b"\xff not msgpack")
    node.on_a("a", encode(Control(command="stop", stamp=0.0, wall=1.0)))  # the wrong type
    assert node.counters.malformed == 2
    node.on_a("a", _pose(0))
    node.on_b("b", _pose(0))
    assert [t for t, _ in node.ticks] == [0]
    node.stop.set()
    loop.join(2.0)


def test_no_tick_once_stopped() -> None:
    node = Node()
    loop = node.start()
    node.stop.set()
    loop.join(2.0)
    node.on_a("a", _pose(0))
    node.on_b("b", _pose(0))
    assert node.ticks == []


def test_a_silent_input_times_out_and_the_node_goes_on() -> None:
    node = Node(timeout=0.1)
    loop = node.start()
    node.on_a("a", _pose(0))  # "b" never comes
    node.wait_for(1)
    assert node.timeouts >= 1 and node.ticks[0] == (0, loop.ident)
    node.stop.set()
    loop.join(2.0)


def test_a_poke_ticks_a_node_whose_wait_ended_outside_a_sample() -> None:
    node = Node()
    loop = node.start()
    node.on_a("a", _pose(0))
    node.heard["b"].add(0)  # as a lost neighbour would be: no sample brings it
    last = _in_thread(node.gate.poke)
    assert node.ticks == [(0, last)]
    node.stop.set()
    loop.join(2.0)


def test_an_error_in_a_tick_stops_the_node_and_is_raised_by_run() -> None:
    node = Node(fail_at=0)
    errors: list[BaseException] = []

    def run() -> None:
        try:
            node.gate.run()
        except RuntimeError as exc:
            errors.append(exc)

    loop = threading.Thread(target=run)
    loop.start()
    node.on_a("a", _pose(0))
    node.on_b("b", _pose(0))  # the failing tick, in this thread: not raised here
    loop.join(2.0)
    assert not loop.is_alive() and node.stop.is_set()
    assert [str(e) for e in errors] == ["a tick failed"]


# --- A whole lockstep mesh on an in-memory bus -------------------------------------------


class StoppingPlant(PlantNode):
    """A plant that stops the run once it has integrated ``until`` ticks (exactly: the
    gate checks the stop flag before every tick)."""

    until = 0

    def _lockstep_tick(self) -> None:
        super()._lockstep_tick()
        if self.tick >= self.until:
            self.stop.set()


def _mesh(ticks: int, network: NetworkSpec | None = None, seed: int = 1) -> dict[str, Any]:
    """Plant and every robot of Fig. 8 in lockstep on a threaded in-memory bus (delivered
    on the bus's thread, as Zenoh does), until the plant has integrated ``ticks`` ticks."""
    s = dataclasses.replace(load_scenario(FIG8), clock=ClockSpec("lockstep", 1.0), seed=seed)
    if network is not None:
        s = dataclasses.replace(s, network=network)
    bus = MemoryBus(threaded=True)
    stop = StopFlag(install=False)
    plant = StoppingPlant(s, MemoryTransport(bus), "r", stop)
    plant.until = ticks
    robots = [RobotNode(s, rid, MemoryTransport(bus), "r", stop) for rid in s.ids]
    loops = [threading.Thread(target=n.run_loop) for n in (plant, *robots)]
    for t in loops:
        t.start()
    feed = MemoryTransport(bus)
    time.sleep(0.05)
    feed.put(keys.control("r"), encode(Control(command="start", stamp=0.0, wall=time.time())))
    stop.wait(60.0)
    stop.set()
    bus_thread = bus._thread.ident if bus._thread is not None else None
    for t in loops:
        t.join(10.0)
    bus.stop()
    assert not any(t.is_alive() for t in loops)
    return {
        "scenario": s,
        "tick": plant.tick,
        "poses": plant.poses.copy(),
        "ids": plant.ids,
        "missed": plant.counters.missed + sum(r.counters.missed for r in robots),
        # Every robot ticked in the bus's thread, where its input arrived (its loop ticks
        # only what came before its gate opened).
        "in_bus": all(r.gate is not None and bus_thread in r.gate.ticked_in for r in robots),
        "robot_ticks": [r.counters.ticks for r in robots],
    }


def test_lockstep_on_an_in_memory_bus_equals_the_simulator() -> None:
    run = _mesh(40)
    s = run["scenario"]
    assert run["tick"] == 40 and run["missed"] == 0 and run["in_bus"]
    assert min(run["robot_ticks"]) >= 40
    r = simulate(s)
    for n, rid in enumerate(run["ids"]):
        assert np.allclose(run["poses"][:, n], r.poses[run["tick"], :, s.index(rid)], atol=1e-9)


@pytest.mark.parametrize("seed", [7])
def test_lockstep_over_lossy_links_repeats_itself_exactly(seed: int) -> None:
    lossy = NetworkSpec(LinkConfig(latency=0.05, jitter=0.01, loss=0.1), {})
    a, b = _mesh(30, lossy, seed), _mesh(30, lossy, seed)
    assert a["missed"] == 0 and b["missed"] == 0 and a["tick"] == b["tick"] == 30
    assert np.array_equal(a["poses"], b["poses"])
    # And the loss did something: the ideal network's run ends elsewhere.
    assert not np.allclose(a["poses"], _mesh(30)["poses"], atol=1e-6)


# --- The plant does not outrun the supervisor's measurement --------------------------------


def _wait_for(predicate: Any, timeout: float = 10.0) -> bool:
    deadline = time.time() + timeout
    while time.time() < deadline:
        if predicate():
            return True
        time.sleep(0.005)
    return predicate()


def test_a_lockstep_plant_stays_within_measure_lead_of_the_supervisor() -> None:
    s = dataclasses.replace(load_scenario(FIG8), clock=ClockSpec("lockstep", 1.0))
    bus = MemoryBus(threaded=True)
    stop = StopFlag(install=False)
    plant = PlantNode(s, MemoryTransport(bus), "r", stop)
    robots = [RobotNode(s, rid, MemoryTransport(bus), "r", stop) for rid in s.ids]
    supervisor = MemoryTransport(bus)  # a stand-in: its token, and the progress it sends
    supervisor.declare_token(keys.alive_supervisor("r"))
    loops = [threading.Thread(target=n.run_loop) for n in (plant, *robots)]
    for t in loops:
        t.start()

    def progress(tick: int) -> None:
        supervisor.put(keys.progress("r"), encode(Progress(tick=tick, wall=time.time())))

    try:
        time.sleep(0.05)
        supervisor.put(
            keys.control("r"), encode(Control(command="start", stamp=0.0, wall=time.time()))
        )
        # Nothing measured (-1): the plant publishes the poses of ticks 0 .. MEASURE_LEAD - 1
        # and waits for the measurement, however long.
        assert _wait_for(lambda: plant.tick == MEASURE_LEAD - 1)
        time.sleep(0.3)
        assert plant.tick == MEASURE_LEAD - 1 and plant.counters.missed == 0
        progress(25)
        assert _wait_for(lambda: plant.tick == 25 + MEASURE_LEAD)
        time.sleep(0.2)
        assert plant.tick == 25 + MEASURE_LEAD
        # A progress from far beyond the plant counts as far as the plant has come.
        progress(1_000_000)
        assert _wait_for(lambda: plant.tick == 25 + 2 * MEASURE_LEAD)
        time.sleep(0.2)
        assert plant.measured == 25 + MEASURE_LEAD and plant.tick == 25 + 2 * MEASURE_LEAD
        # The supervisor gone: nothing to wait for, the plant runs on.
        held = plant.tick
        supervisor.close()
        assert _wait_for(lambda: plant.tick > held + 3 * MEASURE_LEAD)
        assert plant.counters.missed == 0
    finally:
        stop.set()
        for t in loops:
            t.join(10.0)
        bus.stop()
    assert not any(t.is_alive() for t in loops)
