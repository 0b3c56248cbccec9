"""One robot as one OS process.

It hears its own pose from the plant and the states of its topology neighbours, nothing
else; runs its law's controller (:attr:`gcf_mesh.laws.base.Law.controller`) once per
control tick; publishes its command to the plant and its state for its neighbours;
holds a liveliness token.

* **realtime**: ticks on the run's clock (``k * dt`` after the supervisor's start).
* **lockstep**: tick ``k`` runs when the plant's pose for tick ``k`` has arrived and every live
  neighbour's state for tick ``k - 1`` has, so the outcome does not depend on timing. It runs
  in the transport thread that brought the last of them
  (:class:`~gcf_mesh.nodes.runtime.LockstepGate`): no hand-off to the main thread on the
  plant -> robot -> plant loop. A lockstep tick puts its command before its state (the plant
  waits for the command; neighbours need the state only for their next tick).

In a realtime GCF run the robot follows the supervisor's roster: when robots join or leave,
or a formation switches, it switches to the new topology and slot at the roster's effective
tick (subscribing to new neighbours); when the path leader was lost and this robot is its
successor, it drives the path from then on, from the path state the roster carries
(``path_index``), and publishes that state in its own states. A robot started by
``gcf-mesh robot --connect`` joins that way (:mod:`gcf_mesh.nodes.join`). A roster that
drops it stops it (its liveliness lapsed), unless it lists it as ``suspended``: planned
around while it was silent (hung, stopped), it then waits, braked, publishing its states,
until the supervisor, hearing it, plans it in again (:mod:`gcf_mesh.nodes.members`). In lockstep (no
rosters: the membership is fixed) it applies the scenario's ``schedule`` itself, at each
switch's tick (:func:`~gcf_mesh.scenario.formations_in_force`).

With a receive capacity (``network.receiver``, ``network.receivers``), the states its links
deliver are served by its :class:`~gcf_mesh.nodes.runtime.Receiver` first (a queue of
limited rate and length: a state may wait, or be dropped), realtime and lockstep alike; the
plant's pose link is the robot's own bus, not its radio, and never queues.

Stale data is handled explicitly: a neighbour state older than ``controller.max_age`` is not
used (and counted in the published ``stale_neighbours``); a follower with no fresh
neighbour (a PFC robot missing either ring neighbour), or any robot without a fresh pose,
brakes (commands zero) until data returns.

Nothing received is trusted: a pose or state whose id is not its key's is malformed; one
whose tick or stamp is outside the window around the robot's clock
(:func:`~gcf_mesh.nodes.runtime.message_window`) is dropped and counted (``out_of_window``)
before it reaches the link emulation, so no message can pin a neighbour's state or the
robot's pose. What it publishes is kept inside the wire's bounds (a control law that
returns a non-finite value brakes instead). When a neighbour leaves the membership, the
robot closes the subscription and liveliness watch it opened for it and forgets its link
(its statistics stay reported, a bounded number of them).

What a tick costs: a GCF or Kanayama robot computes its tick in plain floats
(:mod:`gcf_mesh.core.scalar`, equal to the numpy core to rounding), and a realtime robot
decodes its pose and its neighbours' states in its loop rather than in the transport's
callback threads (:class:`_RobotInbox`); its Zenoh runtime has one thread per pool
(:data:`ZENOH_RUNTIME`, set by :func:`main`, the process ``gcf-mesh up`` starts, unless
the environment sets ``ZENOH_RUNTIME``).
``tools/bench_robot_cost.py`` measures a robot process's CPU per tick beside a bare
zenoh-python client doing the same publish/subscribe.

Run as ``python -m gcf_mesh.nodes.robot --scenario FILE --id N --run NAME --connect EP``.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import threading
import time
from collections import deque
from collections.abc import Callable, Iterator, Sequence
from typing import Any

from gcf_mesh import keys
from gcf_mesh.core.scalar import clip, rk4_pose
from gcf_mesh.laws import formation, law_of
from gcf_mesh.laws.base import Inputs, Pose
from gcf_mesh.limits import MAX_ANGLE, MAX_COORDINATE, MAX_SPEED, MAX_TURN_RATE
from gcf_mesh.messages import (
    Control,
    Message,
    PlantPose,
    RobotState,
    Roster,
    VelocityCommand,
    WireError,
    decode,
    encode,
)
from gcf_mesh.netem import link_name
from gcf_mesh.nodes.runtime import (
    INBOX_LIMIT,
    Counters,
    Inbox,
    LinkIn,
    LockstepGate,
    LostRobots,
    Receiver,
    Reporter,
    RosterFollower,
    RunClock,
    StopFlag,
    die_with_parent,
    message_window,
)
from gcf_mesh.scenario import PLANT, RunSpec, Scenario, formations_in_force
from gcf_mesh.transport import Transport
from gcf_mesh.transport.base import Subscription

__all__ = ["ZENOH_RUNTIME", "RobotNode", "main"]

ZENOH_RUNTIME = (
    "(app:(worker_threads:1),acc:(worker_threads:1),tx:(max_blocking_threads:1),"
    "rx:(worker_threads:1),net:(worker_threads:1))"
)
"""Zenoh's runtime pools for a robot process, one thread each (``ZENOH_RUNTIME``): a robot
puts two small messages and gets a handful per tick, which one thread per pool serves.
Measured (``tools/bench_robot_cost.py``, 10 robots, three runs each way): a robot process
costs about 4 % less CPU per tick than with Zenoh's defaults, and has one thread fewer."""

REPORT_PERIOD = 1.0  # s wall, between link reports
LOCKSTEP_TIMEOUT = 10.0  # s wall to wait for a tick's messages before going on without them
Estimate = tuple[float, tuple[float, float, float], tuple[float, float]]
"""``(stamp [s], formation frame (theta_F, v_F, omega_F), reference point [m])``."""


def _clip_pose(p: Sequence[float]) -> tuple[float, float, float]:
    """A pose inside the wire's bounds (what a state may carry)."""
    return clip(p[0], MAX_COORDINATE), clip(p[1], MAX_COORDINATE), clip(p[2], MAX_ANGLE)


def _clip_inputs(u: Sequence[float]) -> tuple[float, float]:
    """``(v, omega)`` inside the wire's bounds."""
    return clip(u[0], MAX_SPEED), clip(u[1], MAX_TURN_RATE)


def _clip_point(p: Sequence[float]) -> tuple[float, float]:
    """A point (or slot) inside the wire's bounds."""
    return clip(p[0], MAX_COORDINATE), clip(p[1], MAX_COORDINATE)


def _clip_frame(f: Sequence[float]) -> tuple[float, float, float]:
    """A formation frame inside the wire's bounds."""
    return clip(f[0], MAX_ANGLE), clip(f[1], MAX_SPEED), clip(f[2], MAX_TURN_RATE)


def _finite(*values: float) -> bool:
    return all(map(math.isfinite, values))


class _RobotInbox(Inbox):
    """The robot's :class:`~gcf_mesh.nodes.runtime.Inbox`, which also takes payloads
    undecoded (:meth:`raw_callback`) and decodes them when drained, in the main loop.

    A realtime robot's per-tick traffic (its pose, its neighbours' states) comes that way:
    its callbacks only append, so each transport thread holds the interpreter for a moment
    rather than for a decode, and the loop decodes a tick's messages one after another.
    Measured (``tools/bench_robot_cost.py``, 10 robots), that costs a robot process about a
    fifth less CPU per tick than decoding in the callbacks. Raw items do not wake :meth:`wait`
    (the realtime loop sleeps to its tick, not to its messages); they are drained after the
    decoded ones, a malformed one is counted when drained, and at most ``limit`` of them
    wait (the oldest go first, counted in ``overflow``), as in the decoded queue.
    """

    def __init__(self, counters: Counters, limit: int = INBOX_LIMIT) -> None:
        super().__init__(counters, limit)
        self._raw: deque[tuple[str, bytes, float, type[Message]]] = deque(maxlen=limit)
        self._raw_counters = counters
        self._raw_lock = threading.Lock()

    def raw_callback(self, expected: type[Message]) -> Callable[[str, bytes], None]:
        """A transport callback that queues payloads (of class ``expected``) undecoded."""
        queue, clock = self._raw, time.time

        def on_sample(key: str, payload: bytes) -> None:
            if len(queue) == queue.maxlen:
                with self._raw_lock:
                    self._raw_counters.overflow += 1
            queue.append((key, payload, clock(), expected))

        return on_sample

    def drain(self) -> Iterator[tuple[str, Any, float]]:
        yield from super().drain()
        queue = self._raw
        for _ in range(len(queue)):
            try:
                key, payload, wall, expected = queue.popleft()
            except IndexError:  # dropped by overflow meanwhile
                return
            try:
                msg = decode(payload, expected)
            except WireError:
                self.count_malformed()
                continue
            yield key, msg, wall


class RobotNode:
    """The robot's control loop over any :class:`~gcf_mesh.transport.Transport`."""

    def __init__(
        self, scenario: RunSpec, robot_id: int, transport: Transport, run: str, stop: StopFlag
    ) -> None:
        self.s, self.id, self.t, self.run, self.stop = scenario, robot_id, transport, run, stop
        self.lockstep = scenario.clock.mode == "lockstep"
        self.counters = Counters()
        self.inbox = _RobotInbox(self.counters)
        self.window = message_window(scenario)
        self.tick = 0  # the tick the loop is at (lockstep, and before the start)
        self.neighbours = scenario.neighbours(robot_id)
        self.law = law_of(scenario)
        self.controller = self.law.controller(scenario, robot_id, None)
        self._set_slot(self.controller.slot)
        robot = scenario.robots[scenario.index(robot_id)]
        net, seed, dt = scenario.network, scenario.seed, scenario.dt
        self.pose_link: LinkIn[PlantPose] = LinkIn.create(
            link_name(PLANT, robot_id), net.link(PLANT, robot_id), seed, dt
        )
        self.state_links: dict[int, LinkIn[RobotState]] = {
            j: self._state_link(j) for j in self.neighbours
        }
        # A receive capacity over the state links (None: unlimited).
        rx = net.receiver_of(robot_id)
        self.receiver: Receiver[RobotState] | None = Receiver(rx, dt) if rx is not None else None
        # Latest delivered data.
        self.pose: PlantPose | None = None
        self.states: dict[int, RobotState] = {}
        # Lockstep bookkeeping: last tick physically received per source; lost neighbours.
        self.pose_ticks: set[int] = set()
        self.heard: dict[int, int] = dict.fromkeys(self.neighbours, -2)
        self.lost = LostRobots()
        self.cmd: Inputs = (0.0, 0.0)
        self.seq = 0
        self.removed = False  # the roster dropped this robot
        self.suspended = False  # the roster planned around it (it was silent), for now
        self.clock_warned = False
        x0, y0, theta0 = (float(v) for v in robot.pose)
        self.start_pose: Pose = (x0, y0, theta0)
        # The last estimate (stamp [s], formation frame, reference point) this robot made:
        # at first what its start announcement says.
        self.estimate: Estimate = (-scenario.dt, (theta0, 0.0, 0.0), (x0, y0))
        # Which neighbour a state key belongs to (saves parsing every state's key).
        self.state_keys: dict[str, int] = {}
        # Lockstep: ticks run in the callback that brings a tick's last input.
        self.gate: LockstepGate | None = None
        if self.lockstep:
            self.gate = LockstepGate.of(self, stop, LOCKSTEP_TIMEOUT)

        t = transport
        t.subscribe(keys.plant_pose(run, robot_id), self._callback(PlantPose))
        # Per neighbour: the subscription to its states and the watch of its token.
        self.listening: dict[int, tuple[Subscription, Subscription]] = {}
        for j in self.neighbours:
            self._listen_to(j)
        t.subscribe(
            keys.control(run),
            self.gate.callback(Control) if self.gate else self.inbox.callback(Control),
        )
        self.roster: RosterFollower | None = None
        planned = formation(scenario)
        # Lockstep: the schedule's formations by tick, applied here (realtime: by rosters).
        self.switches: dict[int, Scenario] = (
            dict(formations_in_force(planned)[1:])
            if planned is not None and self.lockstep and planned.schedule
            else {}
        )
        if planned is not None and not self.lockstep:
            self.roster = RosterFollower(planned, self.counters)
            t.subscribe(keys.roster(run), self.inbox.callback(Roster))
        self.state_pub = t.publisher(keys.robot_state(run, robot_id), command=self.lockstep)
        self.cmd_pub = t.publisher(keys.robot_cmd(run, robot_id), command=True)
        self.reporter = Reporter(
            # Never dropped under load (one a second): the last is the node's count.
            t.publisher(keys.link_stats(run, f"robot-{robot_id}"), command=True),
            f"robot-{robot_id}",
            [self.pose_link, *self.state_links.values()],
            self.counters,
            REPORT_PERIOD,
        )
        t.declare_token(keys.alive_robot(run, robot_id))

    # --- membership -------------------------------------------------------------------------

    def _state_link(self, j: int) -> LinkIn[RobotState]:
        s = self.s
        return LinkIn.create(link_name(j, self.id), s.network.link(j, self.id), s.seed, s.dt)

    def _callback(self, expected: type[Message]) -> Callable[[str, bytes], None]:
        """The callback for a pose or a state: decoded by the loop in a realtime run; in
        lockstep decoded in the callback, which runs the tick if this was its last input
        (:class:`~gcf_mesh.nodes.runtime.LockstepGate`)."""
        if self.gate is not None:
            return self.gate.callback(expected)
        return self.inbox.raw_callback(expected)

    def _on_liveliness(self, key: str, alive: bool) -> None:
        """A neighbour's token came or went; in lockstep a lost one may be all a tick was
        waiting for."""
        self.lost.on_liveliness(key, alive)
        if self.gate is not None:
            self.gate.poke()

    def _set_slot(self, slot: tuple[float, float]) -> None:
        self.slot = slot
        self.slot_wire = _clip_point(slot)  # as published: inside the wire's bounds

    def _listen_to(self, j: int) -> None:
        if j not in self.listening:
            key = keys.robot_state(self.run, j)
            self.state_keys[key] = j
            on_state = self._callback(RobotState)

            def on_sample(key: str, payload: bytes) -> None:
                # A former neighbour's states may still be in flight after the subscription
                # closes: drop them before decoding.
                if j in self.state_links:
                    on_state(key, payload)

            self.listening[j] = (
                self.t.subscribe(key, on_sample),
                self.t.watch_liveliness(keys.alive_robot(self.run, j), self._on_liveliness),
            )

    def _stop_listening_to(self, j: int) -> None:
        """Release everything held for neighbour ``j`` (it left, or is no neighbour now):
        its subscription and watch (each a Zenoh thread), its link and its data."""
        for handle in self.listening.pop(j, ()):
            handle.close()
        self.state_keys.pop(keys.robot_state(self.run, j), None)
        link = self.state_links.pop(j, None)
        if link is not None:
            self.reporter.retire(link)
        self.states.pop(j, None)
        self.heard.pop(j, None)
        self.lost.discard(j)

    def _follow_roster(self, tick: int) -> None:
        """Switch topology, slot and controller when a new membership's tick has come."""
        if self.roster is None or (s := self.roster.due(tick)) is None:
            return
        if self.id not in s.ids and (
            self.id in self.roster.suspended or self.roster.expects(self.id)
        ):
            # Planned around while it was silent (hung, stopped), its token alive: it stays,
            # braked (the plant no longer moves it), publishing its states, so that the
            # supervisor hears it and plans it in again, as a joiner.
            if not self.suspended:
                print(
                    f"gcf-mesh robot {self.id}: planned around in run {self.run} (it was "
                    "silent); waiting to be planned in again",
                    file=sys.stderr,
                    flush=True,
                )
            self.suspended = True
            return
        if self.id not in s.ids:
            # The supervisor took it for gone (its liveliness lapsed): the formation was
            # re-planned without it, so it must not keep driving. It can join again.
            print(
                f"gcf-mesh robot {self.id}: removed from run {self.run} (its liveliness "
                "lapsed); stopping",
                file=sys.stderr,
                flush=True,
            )
            self.removed = True
            self.stop.set()
            return
        self.suspended = False
        self._become(s)

    def _become(self, s: RunSpec) -> None:
        """Run membership ``s`` from this tick on: its neighbours, its slot, its controller
        (the running one's path law carried over)."""
        self.s = s
        self.window = message_window(s)
        new = s.neighbours(self.id)
        for j in set(self.neighbours) - set(new):
            self._stop_listening_to(j)
        for j in new:
            if j not in self.state_links:
                self.state_links[j] = link = self._state_link(j)
                self.reporter.add(link)
                self.heard[j] = -2
                self._listen_to(j)
        self.neighbours = new
        self.controller = self.law.controller(s, self.id, self.controller)
        self._set_slot(self.controller.slot)

    # --- receiving --------------------------------------------------------------------------

    def _now(self, wall: float, clock: RunClock | None) -> tuple[int, float]:
        """The robot's tick and simulation time [s] when a message arrived at ``wall``: on
        the run's clock (realtime), else the tick its loop is at."""
        if clock is None or self.lockstep:
            return self.tick, self.tick * self.s.dt
        now = clock.at(wall)
        return math.floor(now / self.s.dt), now

    def _receive(self, key: str, msg: object, wall: float, clock: RunClock | None) -> None:
        # The frequent kinds first: a neighbour's state, then the plant's pose.
        if isinstance(msg, RobotState):
            self._receive_state(key, msg, wall, clock)
            return
        if isinstance(msg, PlantPose):
            self._receive_pose(msg, wall, clock)
            return
        if isinstance(msg, Control):
            if msg.command == "stop":
                self.stop.set()
            return
        if isinstance(msg, Roster) and self.roster is not None:
            # Before the start of a realtime run the clock is not known: no tick check.
            known = clock is not None or self.lockstep
            self.roster.offer(msg, self._now(wall, clock)[0] if known else None, wall)

    def _receive_pose(self, msg: PlantPose, wall: float, clock: RunClock | None) -> None:
        now_tick, now = self._now(wall, clock)
        if msg.robot_id != self.id:
            self.inbox.count_malformed()
            return
        if clock is not None and not self.lockstep:
            # Before the window: poses from a clock too far off are dropped by it, and
            # the warning says why.
            self._check_clock(msg, wall)
        if not (self.window.tick(msg.tick, now_tick) and self.window.stamp(msg.stamp, now)):
            self.inbox.count_out_of_window()
            return
        if self.lockstep:
            self.pose_ticks.add(msg.tick)
            self.pose_link.offer_at_tick(msg, msg.tick, min_ticks=0)
        elif clock is not None:
            self.pose_link.offer_at_time(msg, (wall - clock.start_wall) * clock.time_scale)

    def _receive_state(
        self, key: str, msg: RobotState, wall: float, clock: RunClock | None
    ) -> None:
        now_tick, now = self._now(wall, clock)
        j = msg.robot_id
        key_id = self.state_keys.get(key)
        if (key_id if key_id is not None else keys.parse_robot_id(key)) != j:
            self.inbox.count_malformed()
            return
        link = self.state_links.get(j)
        if link is None:
            return  # a robot that was a neighbour before the membership changed
        # A state's stamp is its estimate's, which may be old: only its future is bounded.
        # A start announcement (tick < 0) is of time zero whenever it is sent (re-sent until
        # the run starts), so its stamp is bounded from time zero: judged from the clock, one
        # that arrives in the start's lead (run time still negative, by the supervisor's
        # START_LEAD times the time scale) would look as far ahead as that lead.
        if msg.tick < 0:
            fits = self.window.stamp(msg.stamp, 0.0, oldest=False)
        else:
            fits = self.window.tick(msg.tick, now_tick) and self.window.stamp(
                msg.stamp, now, oldest=False
            )
        if not fits:
            self.inbox.count_out_of_window()
            return
        self.heard[j] = max(self.heard[j], msg.tick)
        if msg.tick < 0:
            # Start announcements are set-up data, re-sent until the run starts: they
            # bypass emulation so that how often they were repeated changes nothing.
            if j not in self.states:
                self.states[j] = msg
            return
        receiver = self.receiver
        if self.lockstep:
            if receiver is not None:
                receiver.offer_at_tick(link, j, msg, msg.tick, min_ticks=1)
            else:
                link.offer_at_tick(msg, msg.tick, min_ticks=1)
        elif clock is not None:
            arrival = (wall - clock.start_wall) * clock.time_scale
            if receiver is not None:
                receiver.offer_at_time(link, j, msg, arrival)
            else:
                link.offer_at_time(msg, arrival)

    def _check_clock(self, msg: PlantPose, wall: float) -> None:
        """Warn once if this host's clock and the plant's disagree by more than half of
        ``max_age`` of run time: the run's time is wall-clock based, so commands would
        arrive stale."""
        skew = wall - msg.wall  # transit latency included: an upper bound on the offset
        # max_age is run time: a wall-clock offset counts time_scale times as much.
        if not self.clock_warned and abs(skew) * self.s.clock.time_scale > self.s.max_age / 2:
            self.clock_warned = True
            print(
                f"gcf-mesh robot {self.id}: warning: this clock and the plant's differ by "
                f"{skew:+.3f} s (more than max_age / 2; beyond max_age their messages are "
                "dropped as out of window); synchronise them (NTP, chrony)",
                file=sys.stderr,
                flush=True,
            )

    def _deliver(self, now: float) -> None:
        if self.receiver is not None:
            self.receiver.serve(now, self.lockstep)
        for p in self.pose_link.due(now):
            if self.pose is None or p.tick > self.pose.tick:
                self.pose = p
        for j, link in self.state_links.items():
            for st in link.due(now):
                old = self.states.get(j)
                if old is None or st.tick > old.tick:
                    self.states[j] = st

    # --- one control tick -------------------------------------------------------------------

    def step(self, tick: int, now: float) -> None:
        """Compute and publish this tick's command and state (``now`` [s] simulation time)."""
        s = self.s
        max_age = s.max_age
        stale = 0
        pose: Pose | None = None
        if self.pose is not None and now - self.pose.stamp <= max_age:
            pose = self.pose.pose
            age = now - self.pose.stamp
            if age > 0:
                x, y, theta = pose
                pose = rk4_pose(x, y, theta, self.cmd[0], self.cmd[1], s.d, age)
        u: Inputs = (0.0, 0.0)
        estimate: Estimate | None = None
        if pose is not None:
            fresh = [st for _, st in sorted(self.states.items()) if now - st.stamp <= max_age]
            stale = len(self.neighbours) - len(fresh)
            result = self.controller.tick(pose, self.cmd, fresh, now)
            # A law that returns a non-finite value (it cannot, from data inside the wire's
            # bounds) brakes rather than publish it.
            if result is not None:
                (v, w), frame, reference = result
                if _finite(v, w, *frame, *reference):
                    u = self._limited(_clip_inputs((v, w)))
                    estimate = (now, frame, reference)
        if estimate is not None:
            self.estimate = estimate
        # Without a new estimate (no pose, or no fresh neighbour) the robot brakes and
        # repeats its last estimate with that estimate's own stamp, so that neighbours age
        # it out after max_age instead of taking it for news.
        stamp, frame, reference = self.estimate
        self.cmd = u
        shown = pose if pose is not None else self.start_pose
        self.seq += 1
        wall = time.time()
        command = encode(
            VelocityCommand(
                robot_id=self.id, seq=self.seq, tick=tick, stamp=now, wall=wall, v=u[0], omega=u[1]
            )
        )
        if self.lockstep:
            # The command first: the plant, and so the whole run, waits for it; neighbours
            # need this state only for their next tick. (Realtime keeps its order.)
            self.cmd_pub.put(command)
        self._put_state(self.seq, tick, stamp, wall, shown, u, reference, frame, stale)
        if not self.lockstep:
            self.cmd_pub.put(command)

    def _limited(self, u: Inputs) -> Inputs:
        """The command a tick publishes, from the law's ``u`` (inside the wire's bounds):
        as it is (the plant saturates it to the robot's limits, as a motor controller
        would); a robot that drives a body of its own saturates it here."""
        return u

    # --- loops ------------------------------------------------------------------------------

    def announce(self) -> None:
        """Publish the start announcement (tick -1): start pose, zero velocity, own heading."""
        pose = self.start_pose
        frame = (pose[2], 0.0, 0.0)
        self._put_state(
            0, -1, -self.s.dt, time.time(), pose, (0.0, 0.0), (pose[0], pose[1]), frame, 0
        )

    def _put_state(
        self,
        seq: int,
        tick: int,
        stamp: float,
        wall: float,
        pose: Sequence[float],
        inputs: Sequence[float],
        reference: Sequence[float],
        frame: Sequence[float],
        stale: int,
    ) -> None:
        """Publish a state: pose ``(x, y, theta)``, inputs ``(v, omega)``, reference point
        ``(x, y)``, frame ``(theta_F, v_F, omega_F)``."""
        self.state_pub.put(
            encode(
                RobotState(
                    robot_id=self.id,
                    seq=seq,
                    tick=tick,
                    stamp=stamp,
                    wall=wall,
                    # Inside the wire's bounds whatever the estimate (a formation far out can
                    # extrapolate beyond them): receivers would refuse the state otherwise.
                    pose=_clip_pose(pose),
                    inputs=_clip_inputs(inputs),
                    reference=_clip_point(reference),
                    formation=_clip_frame(frame),
                    slot=self.slot_wire,
                    stale_neighbours=stale,
                    # The path leader's path state (its next waypoint), for a successor.
                    path_index=self.controller.path_index,
                )
            )
        )

    def run_loop(self) -> None:
        """Announce until the run starts, then tick until stopped."""
        last_announce = 0.0
        start: Control | None = None
        while start is None and not self.stop.is_set():
            if time.time() - last_announce > 0.1:
                self.announce()
                last_announce = time.time()
            start = self._wait_for_start()
        if start is None:
            return
        self.announce()
        if self.lockstep:
            self._lockstep()
        else:
            self._realtime(RunClock(start.wall, self.s.clock.time_scale))

    def _wait_for_start(self) -> Control | None:
        """One short wait for the start command (the caller re-announces in between)."""
        for key, msg, wall in self.inbox.drain():
            if isinstance(msg, Control):
                if msg.command == "start":
                    return msg
                self.stop.set()
                return None
            self._receive(key, msg, wall, None)
        self.inbox.wait(0.05)
        return None

    def run_from(self, clock: RunClock, tick: int) -> None:
        """Tick on ``clock`` from ``tick`` until stopped: a robot that joined a running mesh
        (no start announcement, no start command)."""
        self._realtime(clock, tick)

    def _realtime(self, clock: RunClock, first_tick: int = 0) -> None:
        dt = self.s.dt
        tick = first_tick
        while not self.stop.is_set():
            self.tick = tick
            t_k = tick * dt
            # Sleep to the tick, then take what came: arrival times are stamped in the
            # callbacks, so waking for every message would only burn CPU.
            if self.stop.wait(clock.wall_at(t_k) - time.time()):
                break
            for key, msg, wall in self.inbox.drain():
                self._receive(key, msg, wall, clock)
            late = int((clock.now() - t_k) // dt)
            if late > 0:  # woke more than a tick late: skip to the current tick
                self.counters.missed += late
                self.counters.skipped += late
                tick += late
                t_k = tick * dt
            self._follow_roster(tick)
            self._deliver(t_k)
            self.step(tick, t_k)
            self.counters.ticks += 1
            if time.time() > clock.wall_at(t_k + dt):
                self.counters.missed += 1
            tick += 1
            self.reporter.tick()
        self.reporter.last()

    def _lockstep(self) -> None:
        """Tick ``self.tick`` = 0, 1, ... each once the plant's pose of that tick and every
        live neighbour's state of the one before have arrived: in the transport thread that
        brought the last of them (:class:`~gcf_mesh.nodes.runtime.LockstepGate`), this
        thread only watching the stop flag and the timeout."""
        assert self.gate is not None
        self.gate.run()
        self.reporter.last()

    def _lockstep_ready(self) -> bool:
        tick = self.tick
        return tick in self.pose_ticks and all(
            self.heard[j] >= tick - 1 or j in self.lost for j in self.neighbours
        )

    def _lockstep_timed_out(self) -> None:
        self.counters.missed += 1  # going on without what did not come

    def _lockstep_tick(self) -> None:
        tick = self.tick
        # Ticks up to this one are done (a late pose of an earlier one is no use).
        self.pose_ticks = {k for k in self.pose_ticks if k > tick}
        switched = self.switches.pop(tick, None)
        if switched is not None:
            self._become(switched)
        self._deliver(float(tick))
        self.step(tick, tick * self.s.dt)
        self.counters.ticks += 1
        self.tick = tick + 1
        self.reporter.tick()


def main(argv: Sequence[str] | None = None) -> int:
    """Process entry point; returns the exit code."""
    from gcf_mesh.nodes.cli_args import (
        lower_priority,
        node_parser,
        open_transport,
        scenario_or_exit,
    )

    parser = node_parser("gcf-mesh robot node", argparse.ArgumentParser)
    parser.add_argument("--id", type=int, required=True, help="robot id in the scenario")
    args = parser.parse_args(argv)
    scenario = scenario_or_exit(args.scenario)
    if args.id not in scenario.ids:
        print(f"gcf-mesh robot: error: robot {args.id} is not in {args.scenario}", file=sys.stderr)
        return 2
    die_with_parent()
    lower_priority(args)
    stop = StopFlag()
    if stop.is_set():  # stopped while it started (a SIGTERM held until now): no run to take part in
        return 0
    # Before the session opens (Zenoh reads it when its runtime starts); a user's own wins.
    os.environ.setdefault("ZENOH_RUNTIME", ZENOH_RUNTIME)
    transport = open_transport(args)
    try:
        node = RobotNode(scenario, args.id, transport, args.run, stop)
        node.run_loop()
    finally:
        transport.close()
    return 3 if node.removed else 0


if __name__ == "__main__":
    sys.exit(main())
