"""``gcf-mesh view RUN --connect EP``: serve a running mesh live to the Foxglove app, from
any machine that reaches its router, with no change to the running supervisor.

The viewer is a Zenoh client of the mesh's router (with the credentials a robot or an
operator has on a ``--users`` mesh: they may read everything under ``gcf/``; it publishes
nothing). It takes the run's scenario and membership from the supervisor's roster (re-sent
every second, so a viewer may come at any time; a description not re-sent for
``FIRST_SPAN`` is not believed: :class:`FirstRoster`) and follows later rosters as the robots do
(:class:`~gcf_mesh.nodes.runtime.RosterFollower`: an absurd version is believed only while it
is re-sent, an effective tick too far ahead is dropped and counted, each change is measured
from its effective tick), subscribes to the plant's poses, the
robots' states and commands, the link statistics and the liveliness tokens, and measures
the formation with the supervisor's own meter (the law's :attr:`~gcf_mesh.laws.base.Law.meter`)
from the tick it first sees on. A :class:`~gcf_mesh.recording.recorder.Recorder` without a
file turns all of it into the recording's topics on a
:class:`~gcf_mesh.recording.live.LiveView`: the same ``/tf``, ``/scene``, per-robot pose,
state, cmd and ``e_f``, ``/links``, ``/nodes``, ``/events`` and ``/rosout``, measured here.

What it cannot see it does not invent: ``/events`` has what a viewer observes (tokens coming
and going, the start and stop, membership versions, convergence as measured here), not the
supervisor's own decisions (a failover's election, refused joins), which only the recording
holds. Its status line (every ``STATUS_PERIOD`` seconds, and the last one) counts what it
dropped: ``malformed`` messages, rosters ``out of window``, and ``inadmissible`` poses,
commands and states (a key that is not the sender's, a tick from the future, a robot that
is not a member) and link statistics (not on the node's own key, or of a node that is not
the plant or a member).

It runs until the run ends (the supervisor's stop heard, then its token gone), the run is
gone (no roster and no stop for ``RUN_SILENCE`` seconds, ``LOCKSTEP_SILENCE`` for a
lockstep run whose supervisor's token is alive, or ``TOKEN_SILENCE`` once the supervisor's
token went: the supervisor or the router died, or the way to them broke), or
Ctrl-C. It never decides on a token alone: a token of the supervisor's name that goes
while rosters keep coming (the supervisor's session lapsed and came back) ends nothing.
A Ctrl-C or SIGTERM that comes once the supervisor's stop was heard finds the run ended: it
says so, and exits 0 (``up --ros2`` sends its bridge SIGTERM if the bridge has not seen the
supervisor's token go within ``BRIDGE_GRACE`` of the supervisor's exit).

Exit codes: 0 the run ended, 3 no such run answered within ``--timeout`` (no roster, none
of at most ``--max-robots`` robots, or no supervisor alive), the router refused
the session, the live view could not listen, or the run went away without its stop, 130
interrupted (Ctrl-C, SIGTERM).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol

from gcf_mesh import keys
from gcf_mesh.errors import EXIT_CONVERGED, EXIT_INTERRUPTED, EXIT_RUNTIME
from gcf_mesh.laws import formation, law_of, parse_scenario
from gcf_mesh.limits import VIEW_MAX_ROBOTS
from gcf_mesh.measurement import TickRow
from gcf_mesh.membership import decode_members, encode_members
from gcf_mesh.messages import Control, LinkReport, PlantPose, RobotState, Roster, VelocityCommand
from gcf_mesh.nodes.formation_client import client_session
from gcf_mesh.nodes.runtime import Counters, Inbox, RosterFollower, StopFlag, message_window
from gcf_mesh.recording.live import Address, LiveView
from gcf_mesh.recording.logclock import LogClock
from gcf_mesh.recording.recorder import Recorder
from gcf_mesh.scenario import RunSpec, Scenario, formations_in_force
from gcf_mesh.transport import Transport

__all__ = ["FirstRoster", "Outlet", "Sink", "Viewer", "view_session", "watch_session"]

STATUS_PERIOD = 5.0  # s wall between the viewer's status lines

FIRST_SPAN = 0.8
"""s wall a run's description must have been heard for before a viewer starts from it
(:class:`FirstRoster`; the supervisor re-sends its roster every second)."""

RUN_SILENCE = 5.0
"""s wall without a roster (the supervisor re-sends its own every second, ``ROSTER_PERIOD``)
after which the run is taken for gone: five re-sends missed, more than
:data:`~gcf_mesh.nodes.runtime.ROSTER_FORGET` (after which nodes stop believing a version)."""

LOCKSTEP_SILENCE = 60.0
"""s wall without a roster after which a lockstep run whose supervisor's token is alive is
taken for gone. A lockstep run has no deadline: it runs as fast as the CPU allows, its
supervisor at nice 19 and every node waiting for it, so on a busy machine it pauses, and
5 s without a roster is a busy machine, not a lost run (seen in CI: both bridges of a run
took it for gone at t = 5.2 s, and the run went on to its end)."""

TOKEN_SILENCE = 2.0
"""s wall without a roster after the supervisor's liveliness token went (and no stop came)
after which the run is taken for gone: two re-sends missed. Zenoh holds a key's token while
any session holds it, so a forger can add a token of the supervisor's name but not take the
supervisor's away; it goes when the supervisor's session or the way to it ends."""


class Sink(Protocol):
    """Where a :class:`Viewer` puts what it sees and measures: a
    :class:`~gcf_mesh.recording.recorder.Recorder` (the Foxglove view), or the ROS 2 bridge
    (:mod:`gcf_mesh.ros2.bridge`). ``wall`` is the arrival's wall time [s]."""

    def pose(self, msg: PlantPose, wall: float) -> None: ...

    def cmd(self, msg: VelocityCommand, wall: float) -> None: ...

    def state(self, msg: RobotState, wall: float) -> None: ...

    def tick(self, row: TickRow, wall: float) -> None: ...

    def link_report(self, report: LinkReport, wall: float) -> None: ...

    def event(
        self,
        kind: str,
        wall: float,
        t: float | None = None,
        robot_id: int | None = None,
        detail: dict[str, Any] | None = None,
    ) -> None: ...

    def membership(
        self,
        kind: str,
        robot_id: int,
        tick: int,
        version: int,
        members: dict[str, Any],
        wall: float,
        group: str | None = None,
        slot: tuple[float, float] | None = None,
    ) -> None: ...

    def flush_if_due(self) -> None: ...


class _Liveliness:
    def __init__(self, alive: bool) -> None:
        self.alive = alive


def spec_of(roster: Roster, run: str) -> RunSpec:
    """The run's scenario and membership from its roster (raises ``ValueError``)."""
    base = parse_scenario(roster.scenario, f"<roster of {run}>")
    planned = formation(base)
    if roster.members and planned is not None:
        return decode_members(planned, roster.members)
    return base


class Viewer:
    """Measures a running mesh from what it publishes and writes it to ``recorder`` (a
    :class:`Sink`)."""

    def __init__(
        self,
        transport: Transport,
        run: str,
        roster: Roster,
        recorder: Sink,
        wall: float | None = None,
        max_robots: int = VIEW_MAX_ROBOTS,
        served: Callable[[], str] | None = None,
    ) -> None:
        """Measure run ``run`` from its ``roster`` (which arrived at ``wall`` [s]), and
        follow no later roster of more than ``max_robots`` members; ``served`` says, in
        the status line, what the sink served (default: a recorder's live view)."""
        wall = time.time() if wall is None else wall
        self.t, self.run, self.rec = transport, run, recorder
        self.max_robots = max_robots
        self.served = served
        self.s = spec_of(roster, run)
        self.start_wall, self.time_scale = roster.start_wall, roster.time_scale
        self.meter = law_of(self.s).meter(self.s, False)
        self.members = formation(self.s)
        planned = formation(self.s)
        if planned is not None and self.s.clock.mode == "lockstep":  # every node applies it
            for tick, scenario in formations_in_force(planned)[1:]:
                self.meter.change(tick, scenario)
        self.window = message_window(self.s)
        self.counters = Counters()
        self.inbox = Inbox(self.counters)
        # Later rosters, followed as a robot follows them (realtime: a lockstep run's
        # membership is fixed, it has no changes to follow).
        self.follower: RosterFollower | None = None
        base = formation(parse_scenario(roster.scenario, f"<roster of {run}>"))
        if base is not None and self.s.clock.mode == "realtime":
            self.follower = RosterFollower(base, self.counters)
            self.follower.start_at(roster.version, wall)
        self.version = roster.version  # of the membership measured now
        self.last_roster = wall  # wall time the newest roster arrived
        self.newest = 0  # the newest tick of an admissible pose
        self.nodes = {"plant", *(f"robot-{i}" for i in self.s.ids)}  # every member, ever
        self.alive: set[str] = set()
        self.seen_supervisor = False  # its token was seen
        self.first_tick: int | None = None
        self.converged_at: float | None = None
        self.stopped = False
        self.rejected = 0
        subscribe = transport.subscribe
        subscribe(keys.plant_all_poses(run), self.inbox.callback(PlantPose))
        subscribe(keys.robot_all_cmds(run), self.inbox.callback(VelocityCommand))
        subscribe(keys.robot_all_states(run), self.inbox.callback(RobotState))
        subscribe(keys.link_stats_all(run), self.inbox.callback(LinkReport))
        subscribe(keys.roster(run), self.inbox.callback(Roster, self._heard))
        subscribe(keys.control(run), self.inbox.callback(Control))
        transport.watch_liveliness(
            keys.alive_all(run), lambda key, alive: self.inbox.push(key, _Liveliness(alive))
        )

    def _heard(self, msg: Roster, wall: float) -> None:
        """A roster arrived at ``wall``: called on the transport's thread too, so that a
        viewer whose loop fell behind its inbox does not take the run for silent."""
        self.last_roster = max(self.last_roster, wall)

    def _clock_tick(self, wall: float | None = None) -> int:
        """The run's control tick at ``wall`` [s] (default: now), 0 before the start."""
        wall = time.time() if wall is None else wall
        return math.floor(max(0.0, wall - self.start_wall) * self.time_scale / self.s.dt)

    def _admissible(self, key: str, msg: PlantPose | VelocityCommand | RobotState) -> bool:
        """What a node of this run could have sent (as the supervisor checks it): on its
        own key, of a tick the run can be at, of a member (now or in a change to come; else
        a forger could give the live view a channel for every id there is)."""
        rid = msg.robot_id
        if keys.parse_robot_id(key) != rid:
            return False
        if self.s.clock.mode == "realtime":
            if msg.tick > self._clock_tick() + self.window.ahead:
                return False
        elif msg.tick > self.s.steps + 1:
            return False
        return self.meter.expects(rid) or (self.follower is not None and self.follower.expects(rid))

    def handle(self, key: str, msg: object, wall: float) -> None:
        """One message or liveliness change, arrived at ``wall``."""
        rec = self.rec
        if isinstance(msg, _Liveliness):
            name = key.split("/alive/", 1)[-1]
            (self.alive.add if msg.alive else self.alive.discard)(name)
            kind = "alive" if msg.alive else "gone"
            rec.event(kind, wall, self.meter.last_t, keys.parse_robot_id(key), {"token": name})
        elif isinstance(msg, (PlantPose, VelocityCommand, RobotState)):
            if not self._admissible(key, msg):
                self.rejected += 1
            elif isinstance(msg, PlantPose):
                if self.first_tick is None:  # measure from the first tick seen
                    self.first_tick = self.meter.next_tick = max(self.meter.next_tick, msg.tick)
                self.newest = max(self.newest, msg.tick)
                self.meter.add_pose(msg.tick, msg.robot_id, msg.pose)
                rec.pose(msg, wall)
            elif isinstance(msg, VelocityCommand):
                if msg.robot_id == self.meter.leader_at(msg.tick):
                    self.meter.add_leader_cmd(msg.tick, msg.v, msg.omega)
                rec.cmd(msg, wall)
            else:
                rec.state(msg, wall)
        elif isinstance(msg, LinkReport):
            # On its own key, from the plant or a member (ever), as the supervisor takes them.
            if msg.node == key.rsplit("/", 1)[-1] and msg.node in self.nodes:
                rec.link_report(msg, wall)
            else:
                self.rejected += 1
        elif isinstance(msg, Roster):
            self._heard(msg, wall)
            robots = msg.members.get("robots", ())
            if isinstance(robots, (list, tuple)) and len(robots) > self.max_robots:
                self.rejected += 1  # what it names the viewer would hold (--max-robots)
            elif self.follower is not None:
                self.follower.offer(msg, self._clock_tick(wall), wall)
        elif isinstance(msg, Control):
            self.stopped = self.stopped or msg.command == "stop"
            rec.event("started" if msg.command == "start" else "stopped", wall, self.meter.last_t)

    def follow(self, tick: int, wall: float | None = None) -> None:
        """Measure each membership change whose tick has come by ``tick`` from its own
        effective tick (call before measuring, with a tick no earlier than any pose taken);
        joins and leaves go to the recording."""
        if self.follower is None:
            return
        wall = time.time() if wall is None else wall
        for at, version, after in self.follower.due_changes(tick):
            self._become(at, version, after, wall)

    def _become(self, at: int, version: int, after: Scenario, wall: float) -> None:
        before = self.members
        self.version = version
        if before is not None and encode_members(before) == encode_members(after):
            return  # the same membership again (a re-send after a forgotten version)
        self.meter.change(at, after)
        self.members = after
        self.nodes.update(f"robot-{i}" for i in after.ids)
        if before is None:
            return
        members = encode_members(after)
        for kind, rid, s in [("join", r, after) for r in after.ids] + [
            ("leave", r, before) for r in before.ids
        ]:
            if (rid in before.ids) != (rid in after.ids):
                group = s.group_of(rid).name
                self.rec.membership(kind, rid, at, version, members, wall, group)

    def measure(self) -> None:
        """Measure every tick that is ready; convergence changes go to the events."""
        while True:
            leader = self.meter.leader_at(self.meter.next_tick)
            row = self.meter.pop_next(f"robot/{leader}" in self.alive)
            if row is None:
                return
            self.rec.tick(row, time.time())
            _, overall = self.meter.convergence()
            if overall != self.converged_at:
                self.converged_at = overall
                kind = "converged" if overall is not None else "formation_lost"
                self.rec.event(kind, time.time(), row.t, None, {"convergence_time": overall})

    def run_until_done(self, stop: StopFlag, status: Callable[[str], None]) -> str | None:
        """Until the run ends or is gone, or ``stop``: None if it ended or ``stop`` was
        set, else why the run is taken for gone (module docstring)."""
        last_status = time.time()
        while not stop.is_set():
            for key, msg, wall in self.inbox.drain():
                self.handle(key, msg, wall)
            # Poses taken so far are of ticks up to the clock's (or, from a host whose
            # clock is ahead, the newest admissible one): changes due by then come first.
            self.follow(max(self._clock_tick(), self.newest))
            self.measure()
            self.rec.flush_if_due()
            over, gone = self.over(time.time())
            if over:
                return gone
            if time.time() - last_status >= STATUS_PERIOD:
                status(self.status())
                last_status = time.time()
            self.inbox.wait(0.05)
        for key, msg, wall in self.inbox.drain():  # a stop already here is the run's end
            self.handle(key, msg, wall)
        return None

    def over(self, now: float) -> tuple[bool, str | None]:
        """Whether the run is over at wall time ``now`` [s], and if it is gone rather than
        ended, why (see the module docstring)."""
        self.seen_supervisor = self.seen_supervisor or "supervisor" in self.alive
        token_gone = self.seen_supervisor and "supervisor" not in self.alive
        if self.stopped and token_gone:
            return True, None  # the run ended
        if token_gone:
            silence = TOKEN_SILENCE
        elif self.s.clock.mode == "lockstep" and "supervisor" in self.alive:
            silence = LOCKSTEP_SILENCE  # paused by a busy machine, its supervisor alive
        else:
            silence = RUN_SILENCE
        if now - self.last_roster <= silence:
            return False, None  # a token that went while rosters come was not the supervisor's
        if self.stopped:
            return True, None  # it ended; its supervisor is slow to go
        token = "its supervisor's token went, " if token_gone else ""
        return True, (
            f"run {self.run} is gone: {token}no roster for {silence:g} s and no stop "
            "(its supervisor or the router died, or the way to them broke)"
        )

    def status(self) -> str:
        if self.served is not None:
            served = self.served()
        else:
            view = getattr(self.rec, "live", None)
            live = view.stats() if view is not None else {}
            served = (
                f"{live.get('clients', 0)} Foxglove clients, {live.get('logged', 0)} "
                "messages served"
            )
        measured, c = len(self.meter.times), self.counters
        return (
            f"run {self.run}: t {self.meter.last_t:.2f} s, {measured} ticks measured here, "
            f"{served}; dropped {c.malformed} malformed, {c.out_of_window} out of window, "
            f"{self.rejected} inadmissible"
        )


class FirstRoster:
    """Picks the roster a viewer starts from: the first that describes a run (its scenario
    parses) whose description (scenario, start, time scale) has been heard for
    :data:`FIRST_SPAN`. The supervisor re-sends its roster every second; a burst of forged
    rosters that stops is never attached to (one that goes on is, as by every node: on a
    mesh without ``--users`` anyone may speak for the run). Its version is then followed as
    any roster's (a version that is not re-sent is forgotten)."""

    KEPT = 16  # descriptions remembered at most (a flood of them holds bounded memory)

    def __init__(self, run: str, max_robots: int = VIEW_MAX_ROBOTS) -> None:
        self.run, self.max_robots = run, max_robots
        self._first: dict[tuple[float, float, str], float | None] = {}  # None: not a run
        self.too_many = 0  # the most robots a roster refused for max_robots named

    def offer(self, msg: Roster, wall: float) -> Roster | None:
        """``msg``, arrived at ``wall`` [s], if it is the one to start from, else None."""
        key = (msg.start_wall, msg.time_scale, msg.scenario)
        if key not in self._first:
            try:
                robots = len(spec_of(msg, self.run).ids)
                self._first[key] = wall if robots <= self.max_robots else None
                if robots > self.max_robots:
                    self.too_many = max(self.too_many, robots)
            except ValueError:
                self._first[key] = None  # not a roster of a run (a forgery)
            while len(self._first) > self.KEPT:
                del self._first[next(iter(self._first))]  # the oldest (dicts keep order)
        first = self._first.get(key)
        return msg if first is not None and wall - first >= FIRST_SPAN else None


def _first_roster(
    transport: Transport,
    run: str,
    stop: StopFlag,
    timeout: float,
    max_robots: int = VIEW_MAX_ROBOTS,
) -> tuple[Roster, float] | str:
    """The run's roster to start from (:class:`FirstRoster`) and when it arrived, or why
    there is none within ``timeout`` [s]. Only while the run's supervisor holds its
    liveliness token, as a joining robot needs it to answer: rosters alone, which anyone
    may publish on a mesh without ``--users``, do not make a run (the viewer attached to
    a made-up one, and stayed while the forgeries came)."""
    inbox = Inbox(Counters())
    sub = transport.subscribe(keys.roster(run), inbox.callback(Roster))
    supervisor: list[bool] = []  # its token's latest state (a transport thread sets it)
    token = transport.watch_liveliness(
        keys.alive_supervisor(run), lambda key, alive: supervisor.append(alive)
    )
    picker = FirstRoster(run, max_robots)
    deadline = time.time() + timeout
    picked: tuple[Roster, float] | None = None
    try:
        while not stop.is_set() and time.time() < deadline:
            for _, msg, wall in inbox.drain():
                if picker.offer(msg, wall) is not None:
                    picked = msg, wall
            if picked is not None and supervisor[-1:] == [True]:
                return picked
            inbox.wait(0.1)
    finally:
        sub.close()
        token.close()
    if picked is None and picker.too_many:
        return (
            f"run {run!r}'s roster names {picker.too_many} robots, more than --max-robots "
            f"{max_robots} (give --max-robots {picker.too_many} to view it)"
        )
    if picked is not None:
        return (
            f"rosters of run {run!r} come, but its supervisor is not alive (no liveliness "
            f"token within {timeout:g} s): not a run to view (forged rosters?)"
        )
    return (
        f"no roster from run {run!r} within {timeout:g} s (no such run, it has not started, "
        "or this user may not read it)"
    )


@dataclass
class Outlet:
    """What a watching command serves a run to, once it has the run's description: the
    ``sink`` the :class:`Viewer` writes to, the line that says where to look, what it
    ``served`` so far (for the status line) and how to ``close`` it (every path out)."""

    sink: Sink
    greeting: str
    served: Callable[[], str] | None
    close: Callable[[], None]


def watch_session(
    connect: list[str],
    overrides: dict[str, Any],
    run: str,
    timeout: float,
    echo: Callable[[str], None],
    command: str,
    open_outlet: Callable[[Roster, RunSpec], Outlet | str],
    max_robots: int = VIEW_MAX_ROBOTS,
) -> int:
    """A command that watches a run (``view``, ``ros2``): connect, wait for the run's
    roster (of at most ``max_robots`` robots) and its supervisor, open its outlet
    (``open_outlet(roster, spec)``: an :class:`Outlet`, or why it cannot), serve the run
    there until it ends; report on ``echo`` as ``gcf-mesh COMMAND``; return the exit code
    (module docstring)."""
    stop = StopFlag()
    transport = client_session(connect, overrides, command, echo)
    if transport is None:
        return EXIT_RUNTIME
    try:
        first = _first_roster(transport, run, stop, timeout, max_robots)
        if stop.is_set():
            return EXIT_INTERRUPTED
        if isinstance(first, str):
            echo(f"gcf-mesh {command}: error: {first}")
            return EXIT_RUNTIME
        roster, wall = first
        outlet = open_outlet(roster, spec_of(roster, run))
        if isinstance(outlet, str):
            echo(f"gcf-mesh {command}: error: {outlet}")
            return EXIT_RUNTIME
        try:
            viewer = Viewer(transport, run, roster, outlet.sink, wall, max_robots, outlet.served)
            echo(outlet.greeting.format(robots=len(viewer.s.ids), mode=viewer.s.clock.mode))
            gone = viewer.run_until_done(stop, echo)
            interrupted = stop.is_set() and not viewer.stopped
            if interrupted:
                echo(viewer.status() + " (interrupted)")
            elif gone is not None:
                echo(viewer.status())
                echo(f"gcf-mesh {command}: error: {gone}")
            else:
                echo(viewer.status() + "; the run ended")
        finally:
            outlet.close()
        if interrupted:
            return EXIT_INTERRUPTED
        return EXIT_RUNTIME if gone is not None else EXIT_CONVERGED
    finally:
        transport.close()


def view_session(
    connect: list[str],
    overrides: dict[str, Any],
    run: str,
    address: Address,
    timeout: float,
    echo: Callable[[str], None],
    max_robots: int = VIEW_MAX_ROBOTS,
) -> int:
    """The whole of ``gcf-mesh view``: connect, wait for the run's roster (of at most
    ``max_robots`` robots) and its supervisor, serve it live until it ends; report on
    ``echo``; return the exit code (module docstring)."""

    def open_view(roster: Roster, spec: RunSpec) -> Outlet | str:
        try:
            live = LiveView(address, run)
        except OSError as exc:
            return str(exc)
        # Wall clock even for a lockstep run: a viewer attaches mid-run and shows it as it
        # comes (the recording's simulated origin is the supervisor's, unknown here).
        recorder = Recorder(None, spec, run, live=live, clock=LogClock.wall(spec.dt))
        return Outlet(
            recorder,
            f"viewing run {run} ({{robots}} robots, {{mode}}): open {live.address.url} in "
            "Foxglove (Open connection > Foxglove WebSocket)",
            None,
            recorder.close,
        )

    return watch_session(connect, overrides, run, timeout, echo, "view", open_view, max_robots)
