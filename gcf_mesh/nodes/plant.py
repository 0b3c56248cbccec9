"""The plant emulator: the only place physics happens.

One process integrates every robot's kinematics (Eq. 19, RK4 at ``time.physics_dt``) from
the commands the robots send, each held until the next takes over (zero-order hold), and
publishes every robot's pose once per control tick on ``gcf/<run>/plant/<id>/pose``. A robot
whose commands stop (older than ``controller.max_age``, or whose liveliness token is gone)
is braked: its input is zero. Link emulation of the robot -> plant links is applied here,
where commands are received. Robots that join a running GCF mesh enter the physics at their
roster's effective tick, at the start pose the roster gives; robots that leave stop being
integrated and published, and the plant lets go of what it held for them (link, last
command; their pose publishers are kept, a bounded number, for robots back with the id).

A robot whose body moves outside the plant (a ROS 2 base that joined with ``robot --ros2``,
marked ``external`` in the roster: :attr:`~gcf_mesh.scenario.Robot.external`) is not
integrated: its commands drive its own body, and its robot process reports where that body
is (:class:`~gcf_mesh.messages.BodyPose` on ``gcf/<run>/robot/<id>/body``, a key only that
robot's user may publish). At each tick the plant publishes, as that robot's pose, the newest
body pose carried to the tick's time by the body's own measured velocity (one RK4 step of at
most ``max_age``; an older one as it was measured: a body that stopped reporting is taken
to stand where it was last seen). So the robots, the supervisor, the recording and
``analyze`` see the body's real poses on the keys they always read. A body pose is checked
like a command (its key's id, a member that is external, its tick and stamp inside the
window, else dropped and counted); its velocity is saturated to the robot's limits and a
pose carried outside the wire's bounds is not taken (counted ``held``).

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

* **realtime**: a command takes effect at its delivery time on the run's clock: its arrival
  (stamped by the transport callback) plus its link's emulated delay. Between deliveries a
  robot's input is constant; a physics step ``[j, j+1] * physics_dt`` in which a delivery
  changes a robot's latest command is split there, for that robot only, each piece one RK4
  step with the newest command delivered by the piece's start (braked if older than
  ``max_age`` at that start, or if the robot's token was gone at the last tick). The plant
  wakes once per control tick ``k``, takes what has arrived, integrates lazily up to
  ``k * dt`` and publishes pose ``k``; everything delivered by ``k * dt`` has arrived by
  then (a delivery is never earlier than an arrival), so no command's effect depends on
  whether the plant or the robot woke first, and a plant that wakes late still applies
  every command from its own time. (Only a command stamped in a callback in the
  microseconds between the plant's taking what came and its integrating takes effect
  where the integration has got to.)
* **lockstep**: pose ``k`` goes out, then the plant waits for every live robot's command for
  tick ``k`` before integrating to tick ``k + 1``, every physics step with the commands of
  tick ``k`` (unchanged: it reproduces ``gcf-mesh sim``). The tick is integrated, and pose
  ``k + 1`` published, in the transport thread that brought the last command
  (:class:`~gcf_mesh.nodes.runtime.LockstepGate`), not by waking the plant's main thread.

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
from gcf_mesh.core.scalar import rk4_pose
from gcf_mesh.laws import formation
from gcf_mesh.limits import MAX_COORDINATE
from gcf_mesh.messages import (
    BodyPose,
    Control,
    PlantPose,
    Progress,
    Roster,
    VelocityCommand,
    encode,
)
from gcf_mesh.netem import link_name
from gcf_mesh.nodes.runtime import (
    MEASURE_LEAD,
    Counters,
    Inbox,
    LinkIn,
    LockstepGate,
    LostRobots,
    Reporter,
    RosterFollower,
    RunClock,
    StopFlag,
    die_with_parent,
    message_window,
)
from gcf_mesh.scenario import PLANT, RunSpec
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
        self.external = self._external(scenario)
        # The newest body pose of each external robot (realtime joins only).
        self.bodies: dict[int, BodyPose] = {}
        self.counters = Counters()
        self.inbox = Inbox(self.counters)
        self.window = message_window(scenario)
        self.tick = 0  # the tick the plant is at (lockstep, and before the start)
        self.step = 0  # realtime: physics steps integrated (the physics is at step * physics_dt)
        net, seed, dt = scenario.network, scenario.seed, scenario.dt
        self.links: dict[int, LinkIn[VelocityCommand]] = {
            i: LinkIn.create(link_name(i, PLANT), net.link(i, PLANT), seed, dt) for i in self.ids
        }
        self.latest: dict[int, VelocityCommand] = {}
        self.heard: dict[int, int] = dict.fromkeys(self.ids, -1)
        self.lost = LostRobots()
        # Lockstep: a tick is integrated (and the next poses published) in the callback that
        # brings its last command.
        self.gate: LockstepGate | None = None
        if self.lockstep:
            self.gate = LockstepGate.of(self, stop, LOCKSTEP_TIMEOUT)
        callback = self.inbox.callback if self.gate is None else self.gate.callback
        transport.subscribe(keys.robot_all_cmds(run), callback(VelocityCommand))
        transport.subscribe(keys.control(run), callback(Control))
        transport.watch_liveliness(keys.alive_robots(run), self._on_liveliness)
        # Lockstep: the newest tick the supervisor has measured, while its token is held
        # (a plant without a supervisor, as in unit tests, is not held back).
        self.measured = -1
        self.supervisor_alive = False
        if self.lockstep:
            transport.subscribe(keys.progress(run), callback(Progress))
            transport.watch_liveliness(keys.alive_supervisor(run), self._on_supervisor)
        self.roster: RosterFollower | None = None
        planned = formation(scenario)
        if planned is not None and not self.lockstep:
            self.roster = RosterFollower(planned, self.counters)
            transport.subscribe(keys.roster(run), self.inbox.callback(Roster))
            transport.subscribe(keys.robot_all_bodies(run), self.inbox.callback(BodyPose))
        self.pubs: dict[int, Publisher] = {
            i: transport.publisher(keys.plant_pose(run, i), command=self.lockstep) for i in self.ids
        }
        self.spare_pubs: dict[int, Publisher] = {}  # of robots that left, the newest
        self.reporter = Reporter(
            # Never dropped under load (one a second): the last is the node's count.
            transport.publisher(keys.link_stats(run, "plant"), command=True),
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

    def _on_liveliness(self, key: str, alive: bool) -> None:
        """A robot's token came or went; in lockstep a lost one may be all a tick was
        waiting for."""
        self.lost.on_liveliness(key, alive)
        if self.gate is not None:
            self.gate.poke()

    def _on_supervisor(self, key: str, alive: bool) -> None:
        """The supervisor's token came or went: a lockstep plant waits for its measurement
        only while it is there."""
        self.supervisor_alive = alive
        if self.gate is not None:
            self.gate.poke()

    @staticmethod
    def _external(s: RunSpec) -> frozenset[int]:
        """The robots of ``s`` whose bodies move outside the plant."""
        return frozenset(r.id for r in s.robots if r.external)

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
        if isinstance(msg, Progress):
            # Never beyond the plant's own tick: a progress from the future (forged, or of
            # an earlier run of the same name) cannot unleash the plant for long.
            self.measured = max(self.measured, min(msg.tick, self.tick))
            return
        if isinstance(msg, Roster):
            if self.roster is not None:
                # Before the start the run's clock is not known: no tick check.
                now_tick = self._now(wall, clock)[0] if clock is not None else None
                self.roster.offer(msg, now_tick, wall)
            return
        if isinstance(msg, BodyPose):
            self._receive_body(key, msg, wall, clock)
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

    def _receive_body(self, key: str, msg: BodyPose, wall: float, clock: RunClock | None) -> None:
        """Keep an external robot's body pose if it is its own, in the window, and newer
        (by its measurement's stamp) than the one held."""
        rid = msg.robot_id
        if keys.parse_robot_id(key) != rid:
            self.inbox.count_malformed()
            return
        if rid not in self.external or clock is None:
            return  # not (yet, or any more) a member whose body is its own
        now_tick, now = self._now(wall, clock)
        if not (self.window.tick(msg.tick, now_tick) and self.window.stamp(msg.stamp, now)):
            self.inbox.count_out_of_window()
            return
        old = self.bodies.get(rid)
        if old is None or msg.stamp > old.stamp:
            self.bodies[rid] = msg

    def _place_bodies(self, now: float) -> None:
        """Put every external robot where its newest body pose says it is at ``now`` [s]
        (module docstring)."""
        max_age, d = self.s.max_age, self.s.d
        for n, rid in enumerate(self.ids):
            body = self.bodies.get(rid)
            if body is None:
                continue  # none yet: where the roster admitted it
            x, y, theta = body.pose
            age = now - body.stamp
            if age <= max_age:
                v_max, w_max = np.abs(self.limits[:, n])
                v = min(max(body.inputs[0], -v_max), v_max)
                w = min(max(body.inputs[1], -w_max), w_max)
                x, y, theta = rk4_pose(x, y, theta, float(v), float(w), d, age)
            if all(map(math.isfinite, (x, y, theta))) and max(abs(x), abs(y)) <= MAX_COORDINATE:
                self.poses[:, n] = (x, y, theta)
            else:
                self.counters.held += 1

    def _take(self, rid: int, cmd: VelocityCommand) -> bool:
        """Make ``cmd`` robot ``rid``'s latest command if it is newer (by tick) than the one
        held; True if it was."""
        old = self.latest.get(rid)
        if old is None or cmd.tick > old.tick:
            self.latest[rid] = cmd
            return True
        return False

    def _held(self, now: float | np.ndarray, lost: set[int] | frozenset[int]) -> np.ndarray:
        """Inputs ``(2, N)`` from the commands held at ``now`` [s] (one time, or one per
        robot): zero for a robot without one, in ``lost``, or whose command is older than
        ``max_age``; saturated to every robot's limits."""
        at = np.broadcast_to(np.asarray(now, dtype=float), (len(self.ids),))
        u = np.zeros((2, len(self.ids)))
        for n, rid in enumerate(self.ids):
            if rid in self.external:
                continue  # its commands drive its own body: the plant does not integrate it
            held = self.latest.get(rid)
            if held is not None and rid not in lost and (at[n] - held.stamp <= self.s.max_age):
                u[0, n], u[1, n] = held.v, held.omega
        # Saturated as a motor controller would: whatever the command, the robot's own limits.
        # abs: a limit is a magnitude (a negative one would drive the robot, not bound it).
        return np.clip(u, -np.abs(self.limits), np.abs(self.limits))

    def _inputs(self, now: float, due: float) -> np.ndarray:
        """Held inputs ``(2, N)`` at ``now`` [s]; ``due`` is what the delay lines release."""
        for rid in self.ids:
            for cmd in self.links[rid].due(due):
                self._take(rid, cmd)
        return self._held(now, self.lost)

    def _step(self, u: np.ndarray, dt: float | np.ndarray) -> None:
        """Integrate every pose by ``dt`` [s] (one step, or one per robot: a robot whose step
        is 0 is left as it is); a robot whose step would leave the bounds (or not be finite)
        keeps its pose."""
        with np.errstate(invalid="ignore", over="ignore"):  # such a step is caught below
            # rk4_step broadcasts its step as it does the inputs: an (N,) array of steps
            # gives each robot its own (tests/unit/test_plant_timing.py checks it).
            new = rk4_step(self.poses, u, self.s.d, dt)  # type: ignore[arg-type]
        ok = np.isfinite(new).all(axis=0) & (np.abs(new[:2]) <= MAX_COORDINATE).all(axis=0)
        if isinstance(dt, np.ndarray):
            idle = dt == 0.0
            new[:, idle] = self.poses[:, idle]
            ok |= idle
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

    def _integrate_to(self, step: int, lost: frozenset[int]) -> None:
        """Realtime: integrate the physics from where it is (``self.step``) to physics step
        ``step``, i.e. to ``step * physics_dt`` [s] (see :meth:`_substep`)."""
        pdt = self.s.physics_dt
        while self.step < step:
            self._substep(self.step * pdt, (self.step + 1) * pdt, lost)
            self.step += 1

    def _substep(self, t_a: float, t_b: float, lost: frozenset[int]) -> None:
        """Realtime: integrate physics step ``[t_a, t_b]`` [s] with every command taking
        effect at its delivery time (arrival plus the link's delay).

        Over ``[t_a, t_b]`` a robot's input is piecewise constant: the step is split at each
        delivery inside ``(t_a, t_b)`` that changes the robot's latest command, and every
        piece ``[s, e]`` is one RK4 step with the latest command delivered by ``s``
        (braked if older than ``max_age`` at ``s``, or if the robot is in ``lost``). A
        robot's pieces depend only on its own deliveries; all robots' i-th pieces are one
        vectorised step."""
        if not self.ids:
            return
        starts: list[list[float]] = []  # per robot: the times its pieces start (t_a first)
        switches: list[list[VelocityCommand]] = []  # the command taking effect at each
        for rid in self.ids:
            line = self.links[rid].line
            for cmd in line.pop_due(t_a):
                self._take(rid, cmd)
            times: list[float] = [t_a]
            cmds: list[VelocityCommand] = []
            newest = self.latest.get(rid)
            while (at := line.next_due()) is not None and at < t_b:
                for cmd in line.pop_due(at):
                    if newest is None or cmd.tick > newest.tick:
                        if times[-1] == at:  # two at once: the newer one
                            cmds[-1] = cmd
                        else:
                            times.append(at)
                            cmds.append(cmd)
                        newest = cmd
            starts.append(times)
            switches.append(cmds)
        for piece in range(max(len(t) for t in starts)):
            now = np.array([t[min(piece, len(t) - 1)] for t in starts])
            end = np.array([t[piece + 1] if piece + 1 < len(t) else t_b for t in starts])
            h = np.where([piece < len(t) for t in starts], end - now, 0.0)
            self._step(self._held(now, lost), h)
            for rid, taking in zip(self.ids, switches, strict=True):
                if piece < len(taking):
                    self.latest[rid] = taking[piece]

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
        dt, sub = self.s.dt, self.s.substeps
        tick = 0
        lost: frozenset[int] = frozenset()  # robots braked as lost, as of the last tick
        while not self.stop.is_set():
            t_k = tick * dt
            # Sleep to the tick, then take what came: arrival times are stamped in the
            # callbacks, so waking for every message would only burn CPU; and the physics
            # is integrated only now, up to t_k, so that every command delivered by t_k
            # takes effect at its own delivery time.
            if self.stop.wait(clock.wall_at(t_k) - time.time()):
                break
            for key, msg, wall in self.inbox.drain():
                self._receive(key, msg, wall, clock)
            self._integrate_to(tick * sub, lost)
            self.tick = tick
            self._follow_roster(tick)
            lost = frozenset(self.lost)
            if self.external:
                self._place_bodies(t_k)
            if tick >= int(clock.now() / dt):
                self._publish_poses(tick, t_k)
            else:
                # Late by a whole control tick: integrate on (the physics must not fall
                # behind) but shed the poses nobody can use any more, or a lagging plant
                # stays late and its queues grow. Counted as skipped.
                self.counters.skipped += 1
            # Counted in physics steps, a control tick's worth per tick handled (its steps
            # are integrated when the next tick comes), as when the plant stepped ahead.
            self.counters.ticks += sub
            if time.time() > clock.wall_at(t_k + dt):
                self.counters.missed += sub
            tick += 1
            self.reporter.tick()
        self.reporter.last()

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
                    link_name(r.id, PLANT), net.link(r.id, PLANT), seed, dt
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
        self.external = self._external(s)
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
        self.bodies.pop(rid, None)
        self.heard.pop(rid, None)
        for sent in [k for k in self.loop_sent if k[1] == rid]:
            del self.loop_sent[sent]

    def _lockstep(self) -> None:
        """Publish pose ``k``, wait for every live robot's command of tick ``k``, integrate to
        ``k + 1``, publish pose ``k + 1``...: the waiting and integrating done in the transport
        thread that brought the tick's last command
        (:class:`~gcf_mesh.nodes.runtime.LockstepGate`), this thread only watching the stop
        flag and the timeout."""
        assert self.gate is not None
        self.tick = 0
        self.gate.run(first=lambda: self._publish_poses(0, 0.0))
        self.reporter.last()

    def _lockstep_ended(self) -> bool:
        """Whether the poses of the run's last tick are out: tick ``steps``, at t =
        ``duration``. A run samples t = 0 .. duration, ``steps + 1`` ticks, as ``sim`` does;
        poses beyond would be recorded (and commands answering them) though no tick of the
        run is there, and the supervisor stops the run on that last tick's measurement."""
        return self.tick >= self.s.steps

    def _lockstep_ready(self) -> bool:
        """Every live robot's command of this tick is in, and the next poses would not put
        the plant more than :data:`MEASURE_LEAD` ticks ahead of the supervisor's measurement
        (while there is a supervisor), nor past the run's last tick."""
        tick = self.tick
        if self._lockstep_ended():
            return False
        if self.supervisor_alive and tick + 1 - self.measured > MEASURE_LEAD:
            return False
        return all(self.heard[r] >= tick or r in self.lost for r in self.ids)

    def _lockstep_timed_out(self) -> None:
        if not self._lockstep_ended():  # past the end, waiting for the stop is no miss
            self.counters.missed += 1  # braking the robots whose commands did not come

    def _lockstep_tick(self) -> None:
        if self._lockstep_ended():  # the gate ticks on a timeout: not past the end
            return
        dt, tick = self.s.dt, self.tick
        u = self._inputs(tick * dt, float(tick))
        for _ in range(self.s.substeps):
            self._step(u, self.s.physics_dt)
        self.counters.ticks += 1
        self.tick = tick = tick + 1
        self.reporter.tick()
        if not self.stop.is_set():
            self._publish_poses(tick, tick * dt)


def main(argv: Sequence[str] | None = None) -> int:
    """Process entry point; returns the exit code."""
    from gcf_mesh.nodes.cli_args import node_parser, open_transport, scenario_or_exit

    args = node_parser("gcf-mesh plant emulator", argparse.ArgumentParser).parse_args(argv)
    scenario = scenario_or_exit(args.scenario)
    die_with_parent()
    stop = StopFlag()
    if stop.is_set():  # stopped while it started (a SIGTERM held until now): no run to take part in
        return 0
    transport = open_transport(args)
    try:
        PlantNode(scenario, transport, args.run, stop).run_loop()
    finally:
        transport.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
