"""The plant emulator: the only place physics happens.

One process integrates every robot's kinematics (Eq. 19, RK4 at ``time.physics_dt``) from
the latest command each robot sent (zero-order hold) and publishes every robot's pose once
per control tick on ``gcf/<run>/plant/<id>/pose``. A robot whose commands stop (older than
``controller.max_age``, or whose liveliness token is gone) is braked: its input is zero.
Link emulation of the robot -> plant links is applied here, where commands are received.
Robots that join a running GCF mesh enter the physics at their roster's effective tick, at
the start pose the roster gives; robots that leave stop being integrated and published, and
the plant lets go of what it held for them (link, last command; their pose publishers are
kept, a bounded number, for robots back with the id).

Nothing received is trusted, as a motor controller would not trust its bus:

* a command whose id is not its key's is malformed; one whose tick or stamp is outside the
  window around the plant's clock (:func:`~gcf_mesh.nodes.runtime.message_window`) is
  dropped and counted (``out_of_window``) before the link emulation, so it can neither
  become the robot's latest command nor hold it for long;
* every command is saturated to that robot's own ``v_max`` and ``omega_max`` (the
  membership's, for a robot that joined);
* a physics step that would make a pose non-finite or leave the wire's bounds
  (``|x|, |y| <= MAX_COORDINATE``) keeps that robot's pose instead, and is counted
  (``held``, in the plant's log).

* **realtime**: physics step ``j`` covers ``[j, j+1] * physics_dt`` and runs on the run's
  clock with the commands that have arrived by its start; poses go out at ``k * dt``.
* **lockstep**: pose ``k`` goes out, then the plant waits for every live robot's command for
  tick ``k`` before integrating to tick ``k + 1``.

Run as ``python -m gcf_mesh.nodes.plant --scenario FILE --run NAME --connect EP``.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from gcf_mesh import keys
from gcf_mesh.core.kinematics import rk4_step
from gcf_mesh.limits import MAX_COORDINATE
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
    message_window,
)
from gcf_mesh.scenario import RunSpec, Scenario
from gcf_mesh.transport import Transport
from gcf_mesh.transport.base import Publisher

__all__ = ["PlantNode", "main"]

REPORT_PERIOD = 1.0  # s wall
LOOP_STATS_ENV = "GCF_MESH_LOOP_STATS"
"""If set, the plant writes every pose -> command loop latency [s] to this JSON file on exit
(``tools/bench_runtime.py loop`` uses it)."""
LOCKSTEP_TIMEOUT = 10.0  # s wall to wait for a tick's commands before braking the missing
SPARE_PUBLISHERS = 64  # pose publishers of robots that left, kept for robots back with the id


class PlantNode:
    """The plant's loop over any :class:`~gcf_mesh.transport.Transport`."""

    def __init__(self, scenario: RunSpec, transport: Transport, run: str, stop: StopFlag) -> None:
        self.s, self.t, self.run, self.stop = scenario, transport, run, stop
        self.lockstep = scenario.clock.mode == "lockstep"
        self.ids = scenario.ids
        self.poses = scenario.start_poses()
        self.limits = self._limits(scenario)
        self.counters = Counters()
        self.inbox = Inbox(self.counters)
        self.window = message_window(scenario)
        self.tick = 0  # the tick the plant is at (lockstep, and before the start)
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
        self.pubs: dict[int, Publisher] = {
            i: transport.publisher(keys.plant_pose(run, i), command=self.lockstep) for i in self.ids
        }
        self.spare_pubs: dict[int, Publisher] = {}  # of robots that left, the newest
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

    @staticmethod
    def _limits(s: RunSpec) -> np.ndarray:
        """Every robot's ``(v_max [m/s], omega_max [rad/s])``, ``(2, N)`` in index order."""
        return np.array([[r.v_max for r in s.robots], [r.omega_max for r in s.robots]])

    def _now(self, wall: float, clock: RunClock | None) -> tuple[int, float]:
        """The plant's tick and simulation time [s] when a message arrived at ``wall``: on
        the run's clock (realtime), else the tick it is at."""
        if clock is None:
            return self.tick, self.tick * self.s.dt
        now = clock.at(wall)
        return math.floor(now / self.s.dt), now

    def _receive(self, key: str, msg: object, wall: float, clock: RunClock | None) -> None:
        if isinstance(msg, Control):
            if msg.command == "stop":
                self.stop.set()
            return
        if isinstance(msg, Roster):
            if self.roster is not None:
                # Before the start the run's clock is not known: no tick check.
                now_tick = self._now(wall, clock)[0] if clock is not None else None
                self.roster.offer(msg, now_tick, wall)
            return
        if not isinstance(msg, VelocityCommand):
            return
        rid = msg.robot_id
        if keys.parse_robot_id(key) != rid:
            self.inbox.count_malformed()
            return
        if rid not in self.ids:
            return  # a robot that is not (yet, or any more) a member
        now_tick, now = self._now(wall, clock)
        if not (self.window.tick(msg.tick, now_tick) and self.window.stamp(msg.stamp, now)):
            self.inbox.count_out_of_window()
            return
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
        # Saturated as a motor controller would: whatever the command, the robot's own limits.
        # abs: a limit is a magnitude (a negative one would drive the robot, not bound it).
        return np.clip(u, -np.abs(self.limits), np.abs(self.limits))

    def _step(self, u: np.ndarray, dt: float) -> None:
        """Integrate every pose by ``dt`` [s]; a robot whose step would leave the bounds (or
        not be finite) keeps its pose."""
        with np.errstate(invalid="ignore", over="ignore"):  # such a step is caught below
            new = rk4_step(self.poses, u, self.s.d, dt)
        ok = np.isfinite(new).all(axis=0) & (np.abs(new[:2]) <= MAX_COORDINATE).all(axis=0)
        if not ok.all():
            kept = [self.ids[n] for n in np.flatnonzero(~ok)]
            if not self.counters.held:
                print(
                    f"gcf-mesh plant: robot(s) {kept}: a step would leave the bounds "
                    f"(|x|, |y| <= {MAX_COORDINATE:g} m, finite); their poses are kept",
                    file=sys.stderr,
                    flush=True,
                )
            self.counters.held += len(kept)
            new[:, ~ok] = self.poses[:, ~ok]
        self.poses = new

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
                self.tick = step // sub
                self._follow_roster(self.tick)
                if self.tick >= int(clock.now() / self.s.dt):
                    self._publish_poses(self.tick, t_j)
                else:
                    # Late by a whole control tick: integrate on (the physics must not
                    # fall behind) but shed the poses nobody can use any more, or a lagging
                    # plant stays late and its queues grow. Counted as skipped.
                    self.counters.skipped += 1
            self._step(self._inputs(t_j, t_j), pdt)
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
        for rid in set(self.ids) - set(s.ids):
            self._forget(rid)
        for r in s.robots:
            if r.id not in held:
                held[r.id] = np.array(r.pose, dtype=float)
            if r.id not in self.links:
                link: LinkIn[VelocityCommand] = LinkIn.create(
                    f"robot/{r.id}->plant", net.link(r.id, "plant"), seed, dt
                )
                self.links[r.id] = link
                self.reporter.add(link)  # a robot back with its id: its statistics go on
                self.heard[r.id] = -1
                spare = self.spare_pubs.pop(r.id, None)
                if spare is None:
                    spare = self.t.publisher(keys.plant_pose(run, r.id))
                self.pubs[r.id] = spare
        self.s, self.ids = s, s.ids
        self.limits = self._limits(s)
        self.window = message_window(s)
        self.lost.intersection_update(self.ids)
        self.poses = np.array([held[i] for i in self.ids], dtype=float).T

    def _forget(self, rid: int) -> None:
        """Let go of what the plant holds for robot ``rid``, which left: its link (its
        statistics stay reported, a bounded number), last command and pose publisher (kept
        among the newest ``SPARE_PUBLISHERS``), so that robots coming and going (or admitted
        and abandoned) cannot grow the plant."""
        link = self.links.pop(rid, None)
        if link is not None:
            self.reporter.retire(link)
        pub = self.pubs.pop(rid, None)
        if pub is not None:
            # Kept for a while: the supervisor gives the id of an admission that never came
            # to the next newcomer, so phantoms come and go under a few ids. The transport
            # holds a publisher until it is closed or the session ends.
            self.spare_pubs[rid] = pub
            while len(self.spare_pubs) > SPARE_PUBLISHERS:
                self.spare_pubs.pop(next(iter(self.spare_pubs))).close()
        self.latest.pop(rid, None)  # it must not drive it if it comes back
        self.heard.pop(rid, None)
        for sent in [k for k in self.loop_sent if k[1] == rid]:
            del self.loop_sent[sent]

    def _lockstep(self) -> None:
        dt, pdt = self.s.dt, self.s.physics_dt
        tick = 0
        while not self.stop.is_set():
            self.tick = tick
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
                self._step(u, pdt)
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
