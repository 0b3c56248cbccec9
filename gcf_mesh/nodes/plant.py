"""The plant emulator: the only place physics happens.

One process integrates every robot's kinematics (Eq. 19, RK4 at ``time.physics_dt``) from
the latest command each robot sent (zero-order hold) and publishes every robot's pose once
per control tick on ``gcf/<run>/plant/<id>/pose``. A robot whose commands stop (older than
``controller.max_age``, or whose liveliness token is gone) is braked: its input is zero.
Link emulation of the robot -> plant links is applied here, where commands are received.
Robots that join a running GCF mesh enter the physics at their roster's effective tick, at
the start pose the roster gives; robots that leave stop being integrated and published.

* **realtime**: physics step ``j`` covers ``[j, j+1] * physics_dt`` and runs on the run's
  clock with the commands that have arrived by its start; poses go out at ``k * dt``.
* **lockstep**: pose ``k`` goes out, then the plant waits for every live robot's command for
  tick ``k`` before integrating to tick ``k + 1``.

Run as ``python -m gcf_mesh.nodes.plant --scenario FILE --run NAME --connect EP``.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from gcf_mesh import keys
from gcf_mesh.core.kinematics import rk4_step
from gcf_mesh.messages import Control, PlantPose, Roster, VelocityCommand, encode
from gcf_mesh.nodes.runtime import (
    Counters,
    Inbox,
    LinkIn,
    LostRobots,
    Reporter,
    RosterFollower,
    RunClock,
    StopFlag,
    die_with_parent,
)
from gcf_mesh.scenario import RunSpec, Scenario
from gcf_mesh.transport import Transport

__all__ = ["PlantNode", "main"]

REPORT_PERIOD = 1.0  # s wall
LOOP_STATS_ENV = "GCF_MESH_LOOP_STATS"
"""If set, the plant writes every pose -> command loop latency [s] to this JSON file on exit
(``tools/bench_runtime.py loop`` uses it)."""
LOCKSTEP_TIMEOUT = 10.0  # s wall to wait for a tick's commands before braking the missing


class PlantNode:
    """The plant's loop over any :class:`~gcf_mesh.transport.Transport`."""

    def __init__(self, scenario: RunSpec, transport: Transport, run: str, stop: StopFlag) -> None:
        self.s, self.t, self.run, self.stop = scenario, transport, run, stop
        self.lockstep = scenario.clock.mode == "lockstep"
        self.ids = scenario.ids
        self.poses = scenario.start_poses()
        self.counters = Counters()
        self.inbox = Inbox(self.counters)
        net, seed, dt = scenario.network, scenario.seed, scenario.dt
        self.links: dict[int, LinkIn[VelocityCommand]] = {
            i: LinkIn.create(f"robot/{i}->plant", net.link(i, "plant"), seed, dt) for i in self.ids
        }
        self.latest: dict[int, VelocityCommand] = {}
        self.heard: dict[int, int] = dict.fromkeys(self.ids, -1)
        self.lost = LostRobots()
        transport.subscribe(keys.robot_all_cmds(run), self.inbox.callback(VelocityCommand))
        transport.subscribe(keys.control(run), self.inbox.callback(Control))
        transport.watch_liveliness(keys.alive_robots(run), self.lost.on_liveliness)
        self.roster: RosterFollower | None = None
        if isinstance(scenario, Scenario) and not self.lockstep:
            self.roster = RosterFollower(scenario, self.counters)
            transport.subscribe(keys.roster(run), self.inbox.callback(Roster))
        self.pubs = {
            i: transport.publisher(keys.plant_pose(run, i), command=self.lockstep) for i in self.ids
        }
        self.reporter = Reporter(
            transport.publisher(keys.link_stats(run, "plant")),
            "plant",
            list(self.links.values()),
            self.counters,
            REPORT_PERIOD,
        )
        self.seq = 0
        self.loop_file = os.environ.get(LOOP_STATS_ENV)
        self.loop_sent: dict[tuple[int, int], float] = {}
        self.loop_latency: list[float] = []
        transport.declare_token(keys.alive_plant(run))

    def _receive(self, key: str, msg: object, wall: float, clock: RunClock | None) -> None:
        if isinstance(msg, Control):
            if msg.command == "stop":
                self.stop.set()
            return
        if isinstance(msg, Roster):
            if self.roster is not None:
                self.roster.offer(msg)
            return
        if not isinstance(msg, VelocityCommand):
            return
        rid = msg.robot_id
        if keys.parse_robot_id(key) != rid:
            self.inbox.count_malformed()
            return
        if rid not in self.ids:
            return  # a robot that is not (yet, or any more) a member
        self.heard[rid] = max(self.heard[rid], msg.tick)
        if self.loop_file is not None:
            sent = self.loop_sent.pop((msg.tick, rid), None)
            if sent is not None:
                self.loop_latency.append(wall - sent)
        if clock is None:
            self.links[rid].offer_at_tick(msg, msg.tick, min_ticks=0)
        else:
            self.links[rid].offer_at_time(msg, (wall - clock.start_wall) * clock.time_scale)

    def _inputs(self, now: float, due: float) -> np.ndarray:
        """Held inputs ``(2, N)`` at ``now`` [s]; ``due`` is what the delay lines release."""
        u = np.zeros((2, len(self.ids)))
        for n, rid in enumerate(self.ids):
            for cmd in self.links[rid].due(due):
                old = self.latest.get(rid)
                if old is None or cmd.tick > old.tick:
                    self.latest[rid] = cmd
            held = self.latest.get(rid)
            if held is not None and rid not in self.lost and (now - held.stamp <= self.s.max_age):
                u[0, n], u[1, n] = held.v, held.omega
        return u

    def _publish_poses(self, tick: int, now: float) -> None:
        wall = time.time()
        self.seq += 1
        for n, rid in enumerate(self.ids):
            x, y, th = (float(v) for v in self.poses[:, n])
            pose = PlantPose(
                robot_id=rid, seq=self.seq, tick=tick, stamp=now, wall=wall, pose=(x, y, th)
            )
            self.pubs[rid].put(encode(pose))
            if self.loop_file is not None:
                self.loop_sent[(tick, rid)] = time.time()

    def run_loop(self) -> None:
        start = None
        while start is None and not self.stop.is_set():
            for key, msg, wall in self.inbox.drain():
                if isinstance(msg, Control):
                    if msg.command == "start":
                        start = msg
                    else:
                        self.stop.set()
                else:
                    self._receive(key, msg, wall, None)
            if start is None:
                self.inbox.wait(0.05)
        if start is None:
            return
        if self.lockstep:
            self._lockstep()
        else:
            self._realtime(RunClock(start.wall, self.s.clock.time_scale))
        if self.loop_file is not None:
            Path(self.loop_file).write_text(json.dumps(self.loop_latency))

    def _realtime(self, clock: RunClock) -> None:
        pdt, sub = self.s.physics_dt, self.s.substeps
        step = 0
        while not self.stop.is_set():
            t_j = step * pdt
            # Sleep to the tick, then take what came: arrival times are stamped in the
            # callbacks, so waking for every message would only burn CPU.
            if self.stop.wait(clock.wall_at(t_j) - time.time()):
                break
            for key, msg, wall in self.inbox.drain():
                self._receive(key, msg, wall, clock)
            if step % sub == 0:
                self._follow_roster(step // sub)
                self._publish_poses(step // sub, t_j)
            self.poses = rk4_step(self.poses, self._inputs(t_j, t_j), self.s.d, pdt)
            self.counters.ticks += 1
            if time.time() > clock.wall_at(t_j + pdt):
                self.counters.missed += 1
            step += 1
            self.reporter.tick()
        self.reporter.tick(force=True)

    def _follow_roster(self, tick: int) -> None:
        """Switch to a new membership when its tick has come: newcomers start at the
        roster's start pose, robots that left are dropped."""
        if self.roster is None or (s := self.roster.due(tick)) is None:
            return
        held = {rid: self.poses[:, n] for n, rid in enumerate(self.ids)}
        net, seed, dt, run = s.network, s.seed, s.dt, self.run
        for r in s.robots:
            if r.id not in held:
                held[r.id] = np.array(r.pose, dtype=float)
            if r.id not in self.links:
                link: LinkIn[VelocityCommand] = LinkIn.create(
                    f"robot/{r.id}->plant", net.link(r.id, "plant"), seed, dt
                )
                self.links[r.id] = link
                self.reporter.add(link)
                self.heard[r.id] = -1
                self.pubs[r.id] = self.t.publisher(keys.plant_pose(run, r.id))
        for rid in set(self.ids) - set(s.ids):
            # Its link and publisher stay (statistics; a robot may rejoin with its id);
            # its last command must not drive it if it does.
            self.latest.pop(rid, None)
        self.s, self.ids = s, s.ids
        self.poses = np.array([held[i] for i in self.ids], dtype=float).T

    def _lockstep(self) -> None:
        dt, pdt = self.s.dt, self.s.physics_dt
        tick = 0
        while not self.stop.is_set():
            self._publish_poses(tick, tick * dt)
            deadline = time.time() + LOCKSTEP_TIMEOUT
            while not self.stop.is_set():
                for key, msg, wall in self.inbox.drain():
                    self._receive(key, msg, wall, None)
                if all(self.heard[r] >= tick or r in self.lost for r in self.ids):
                    break
                if time.time() > deadline:
                    self.counters.missed += 1
                    break
                self.inbox.wait(0.05)
            if self.stop.is_set():
                break
            u = self._inputs(tick * dt, float(tick))
            for _ in range(self.s.substeps):
                self.poses = rk4_step(self.poses, u, self.s.d, pdt)
            self.counters.ticks += 1
            tick += 1
            self.reporter.tick()
        self.reporter.tick(force=True)


def main(argv: Sequence[str] | None = None) -> int:
    """Process entry point; returns the exit code."""
    from gcf_mesh.nodes.cli_args import node_parser, open_transport, scenario_or_exit

    args = node_parser("gcf-mesh plant emulator", argparse.ArgumentParser).parse_args(argv)
    scenario = scenario_or_exit(args.scenario)
    die_with_parent()
    stop = StopFlag()
    transport = open_transport(args)
    try:
        PlantNode(scenario, transport, args.run, stop).run_loop()
    finally:
        transport.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
