"""The supervisor: starts the run when every robot is live, measures the formation from the
plant's poses, stops the run, and reports.

* Waits until the plant and every robot hold their liveliness tokens, then publishes the
  start command (the leader does not move before).
* Computes ``e_f`` (Eq. 32) against the true slots from every tick's poses and the path
  leader's command (PFC: each robot's radius and angle error), with the same functions as
  ``gcf-mesh sim``, and the convergence time.
* Stops the run at ``time.duration``, or ``convergence.hold`` seconds after convergence.
* Notices a robot whose liveliness token disappears and reports it at once; one whose
  states stop while its token lives is ``robot_silent``, and after ``SILENT_LOST_TICKS``
  (40) ticks of silence treated as lost and planned around, until it is heard again.
* Holds the run's membership (:class:`~gcf_mesh.nodes.members.Members`): under the
  realtime clock it admits robots that ask to join, re-plans when a robot leaves or is
  lost, and publishes the roster every node builds its topology from. Joins and leaves go
  to the events, the live table and ``/membership``. A lost path leader is replaced by an
  elected successor (``leader_lost``, ``leader_elected``; ``failovers`` in the summary).
* Switches formations: the scenario's ``schedule`` (realtime: through the roster, at the
  schedule's ticks; lockstep: every node applies it, the meter here too) and, in realtime,
  ``gcf-mesh formation`` requests (checked, rate-limited, answered on
  ``gcf/<run>/formation-answer/<nonce>``). Each switch goes to the events, ``/formation``
  and the summary's ``switches``, with the time the robots it moved took to form again.
* Writes JSON lines to stdout (``status`` twice a second, ``event``, and one ``summary``
  at the end), which ``gcf-mesh up`` reads; the summary also goes to ``--summary FILE``.

Run as ``python -m gcf_mesh.nodes.supervisor --scenario FILE --run NAME --connect EP``.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from collections import deque
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from gcf_mesh import keys
from gcf_mesh.analysis.pace import Pace
from gcf_mesh.errors import EXIT_CONVERGED, EXIT_NOT_CONVERGED, EXIT_RUNTIME
from gcf_mesh.laws import formation, law_of
from gcf_mesh.limits import MAX_ROBOTS
from gcf_mesh.messages import (
    Control,
    FormationAnswer,
    FormationRequest,
    JoinRequest,
    LinkReport,
    PlantPose,
    Progress,
    RobotState,
    VelocityCommand,
    encode,
)
from gcf_mesh.netem import LinkStats
from gcf_mesh.nodes.members import Members
from gcf_mesh.nodes.runtime import (
    PROGRESS_EVERY,
    Counters,
    Inbox,
    StopFlag,
    die_with_parent,
    emit,
    message_window,
)
from gcf_mesh.recording.background import BackgroundRecorder
from gcf_mesh.recording.live import LiveView, parse_address
from gcf_mesh.recording.recorder import Recorder
from gcf_mesh.scenario import RunSpec
from gcf_mesh.transport import MemoryBus, MemoryTransport, Transport

__all__ = ["Supervisor", "main", "unstarted_run"]

STATUS_PERIOD = 0.5  # s wall
START_LEAD = 0.3  # s wall between the start command and the run's time zero (realtime)
OVERRUN = 2.0  # s wall past the run's duration after which a realtime run stops regardless
EXTRA_MEMBERS = 20  # default --max-robots: the scenario's robots and this many joined
EVENTS_KEPT = 1000  # events the summary lists (the newest)
SILENT_FLOOR = 0.5  # s wall: the shortest silence reported as robot_silent
SILENT_LOST_TICKS = 40  # ticks of the run's clock a silent robot keeps its slot (issue 27)
# s wall, at least, before a silent robot is planned around: a robot starved of the CPU for
# over a second on a busy machine is not frozen (seen at twice real time, where 40 ticks are
# 1 s: robots 4 and 5 of a join drill planned out; docs/testing.md). Zenoh's lease is 10 s.
SILENT_LOST_FLOOR = 3.0
LAST_REPORTS_WAIT = 1.5  # s wall, at most, for the nodes' last link reports after the stop
# s wall a node's last report may trail its token's loss: 90 ms seen on a quiet machine, and
# in a lockstep run on a busy one every node's report came later than 0.3 s (none recorded;
# docs/testing.md). Within LAST_REPORTS_WAIT, so the summary keeps its time.
LAST_REPORT_AFTER_GONE = 1.0
# (seen: by 90 ms on a quiet machine)


def _node_of(token: str) -> str:
    """The node name of a liveliness token's name: ``robot/3`` is ``robot-3``."""
    return token.replace("/", "-")


class Supervisor:
    """Measures and steers one run over any :class:`~gcf_mesh.transport.Transport`."""

    def __init__(
        self,
        scenario: RunSpec,
        transport: Transport,
        run: str,
        stop: StopFlag,
        out: Callable[[dict[str, Any]], None] = lambda line: emit(json.dumps(line)),
        startup_timeout: float = 60.0,
        recorder: BackgroundRecorder | None = None,
        max_robots: int | None = None,
    ) -> None:
        self.s, self.t, self.run, self.stop, self.out = scenario, transport, run, stop, out
        self.startup_timeout = startup_timeout
        self.counters = Counters()
        self.inbox = Inbox(self.counters)
        self.ids = scenario.ids
        # Memory must not grow with the run: no per-tick history.
        self.meter = law_of(scenario).meter(scenario, False)
        self.recorder = recorder
        self.pace = Pace(scenario.dt, scenario.clock.time_scale, scenario.clock.mode == "realtime")
        self.overload_said = False  # the "overloaded" event goes out once
        self.converged_at: float | None = None
        self.reports: dict[str, LinkReport] = {}
        self.rates = {"pose": 0, "state": 0, "cmd": 0}
        # Dropped, not measured: what no node of this run could have sent (ticks outside the
        # window around the run's clock, ids that are not members, unknown stats senders).
        self.rejected = {"out_of_window": 0, "not_member": 0, "unknown_node": 0}
        self.window = message_window(scenario)
        self.nodes = {"plant", *(f"robot-{i}" for i in self.ids)}  # every member, ever
        self.heard: dict[int, float] = {}  # wall time each robot's latest state came
        self.silent: set[int] = set()
        self.rate_window = dict(self.rates)
        self.stale = {i: 0 for i in self.ids}
        self.alive: set[str] = set()
        self.gone_seen: dict[str, float] = {}  # a member's token -> wall its loss was handled
        self.lost: list[int] = []
        # The summary keeps the newest events (every one is printed and recorded).
        self.events: deque[dict[str, Any]] = deque(maxlen=EVENTS_KEPT)
        self.stopping = False  # once the stop is sent, vanishing tokens are expected
        self.start_wall: float | None = None
        # When a stop came on the run's control key that this supervisor did not send: the
        # plant and robots obey any stop (on a mesh without --users anyone may send one),
        # so the run ends, and the summary must say why rather than blame the plant.
        self.stop_requested: float | None = None

        transport.subscribe(
            keys.plant_all_poses(run), self.inbox.callback(PlantPose, self._saw_pose)
        )
        transport.subscribe(keys.robot_all_cmds(run), self.inbox.callback(VelocityCommand))
        transport.subscribe(
            keys.robot_all_states(run), self.inbox.callback(RobotState, self._saw_state)
        )
        transport.subscribe(keys.link_stats_all(run), self.inbox.callback(LinkReport))
        transport.subscribe(keys.join_all(run), self.inbox.callback(JoinRequest))
        transport.subscribe(keys.formation_all(run), self.inbox.callback(FormationRequest))
        transport.subscribe(keys.control(run), self.inbox.callback(Control, self._saw_control))
        transport.watch_liveliness(keys.alive_all(run), self._on_alive)
        self.control = transport.publisher(keys.control(run), command=True)
        # Lockstep: how far the measurement has come, so the plant does not outrun it.
        self.progress = (
            transport.publisher(keys.progress(run), command=True)
            if scenario.clock.mode == "lockstep"
            else None
        )
        self.progress_sent = -1
        self.members = Members(
            scenario,
            max_robots
            if max_robots is not None
            else min(len(self.ids) + EXTRA_MEMBERS, MAX_ROBOTS),
            self.meter,
            transport.publisher(keys.roster(run), command=True),
            self._event,
            self._tick_now,
            self._admitted,
            recorder,
            self._clock_tick,
            lambda rid: self.heard.get(rid),
        )
        transport.declare_token(keys.alive_supervisor(run))

    def _saw_pose(self, msg: PlantPose, wall: float) -> None:
        """A plant pose arrived (on the transport's thread, before the loop handles it: the
        pace counts what the plant published, not what the loop has got to). Only the
        plant's own keys and ticks the run's clock allows move it (see :class:`Pace`)."""
        if self.start_wall is None:
            return
        realtime = self.s.clock.mode == "realtime"
        self.pace.saw_pose(msg.tick, wall, self._clock_tick() + 1 if realtime else self.s.steps)

    def _saw_control(self, msg: Control, wall: float) -> None:
        """A control command arrived (the transport's thread: known before the plant's token
        goes, which the same stop makes it drop). Only a stop this supervisor did not send
        (it sends its own once ``stopping``) counts, the first one."""
        if msg.command == "stop" and not self.stopping and self.stop_requested is None:
            self.stop_requested = wall

    def _saw_state(self, msg: RobotState, wall: float) -> None:
        """A robot's state arrived (the transport's thread): it is heard now, however far
        behind the loop is (a backlog must not make every robot look silent). Only robots
        already known (their token seen) are tracked, so forged ids take no memory."""
        if msg.robot_id in self.heard:
            self.heard[msg.robot_id] = wall

    # --- liveliness -------------------------------------------------------------------------

    def _on_alive(self, key: str, alive: bool) -> None:
        # Runs on a transport thread: record, and let the main loop report.
        self.inbox.push(key, _Liveliness(alive))

    def _handle_alive(self, key: str, alive: bool, wall: float) -> None:
        name = key.split("/alive/", 1)[-1]
        if self.recorder is not None:
            self.recorder.event(
                "alive" if alive else "gone",
                wall,
                self.meter.last_t,
                keys.parse_robot_id(key),
                {"token": name},
            )
        if alive:
            self.alive.add(name)
            rid = keys.parse_robot_id(key)
            if rid is not None:  # silent from now on, not since the start (a newcomer)
                self.heard[rid] = max(self.heard.get(rid, wall), wall)
            return
        self.alive.discard(name)
        if _node_of(name) in self.nodes:  # members only: made-up tokens take no memory
            # When it is handled, not when it came: a supervisor behind handles the token's
            # loss late, and the node's last report, queued behind it, later still.
            self.gone_seen[name] = time.time()
        if self.stopping or self.stop.is_set() or self.stop_requested is not None:
            # A stop reaches every process at once (SIGTERM to the whole group, a stop on
            # the control key, Ctrl-C to nodes started by hand): tokens vanish because the
            # run ends, and re-planning for each would only delay the summary past the
            # launcher's grace.
            return
        rid = keys.parse_robot_id(key)
        if rid is not None and rid in self.members.current.ids:
            if rid not in self.lost:
                self.lost.append(rid)
            self._event("robot_lost", robot=rid, detected_wall=wall, cause="token")
            self.members.leave(rid, wall)
        elif rid is not None:
            self.members.forget(rid)  # planned around while silent: it is not coming back
        elif name == "plant":
            self._event("plant_lost", detected_wall=wall)

    def _event(self, kind: str, robot: int | None = None, **fields: Any) -> None:
        wall = time.time()
        ev = {"type": "event", "event": kind, "wall": wall, "t": self.meter.last_t, **fields}
        if robot is not None:
            ev["robot"] = robot
        self.events.append(ev)
        self.out(ev)
        if self.recorder is not None:
            detail = {k: v for k, v in fields.items() if isinstance(v, (int, float, str, list))}
            self.recorder.event(kind, wall, self.meter.last_t, robot, detail)

    # --- membership (gcf_mesh.nodes.members) ---------------------------------------------------

    def _admitted(self, rid: int) -> None:
        """Robot ``rid`` was admitted: its node is one of the run's, and an id that left may
        come back."""
        self.nodes.add(f"robot-{rid}")
        self.lost = [i for i in self.lost if i != rid]
        # Silent from its planning in on: its node starts once the roster lists it.
        self.heard[rid] = time.time()

    def _clock_tick(self) -> int:
        """The control tick of the run's clock (realtime; 0 before the start)."""
        if self.start_wall is None:
            return 0
        return int(max(0.0, time.time() - self.start_wall) * self.s.clock.time_scale / self.s.dt)

    def _tick_now(self) -> int:
        """The control tick the run's clock is at (realtime), never behind the meter."""
        return max(self._clock_tick(), self.meter.next_tick)

    def _check_silent(self) -> None:
        """Report a robot whose states stopped for ``max_age`` while its token lives (hung,
        frozen, its sends blocked); the plant brakes it, its commands being as old. Once it
        has been silent for :data:`SILENT_LOST_TICKS` ticks of the run's clock (and at
        least :data:`SILENT_LOST_FLOOR` s of wall time) it is treated as lost
        (``robot_lost``, ``cause: silent``) and planned around; heard again, it is planned
        in as a joiner (:meth:`~gcf_mesh.nodes.members.Members.silent`,
        :meth:`~gcf_mesh.nodes.members.Members.heard_again`)."""
        if self.s.clock.mode != "realtime" or self.start_wall is None:
            return
        now = time.time()
        # Not less than SILENT_FLOOR of wall time: a loaded machine delays states that much.
        limit = max(self.s.max_age / self.s.clock.time_scale, SILENT_FLOOR)
        if now - self.start_wall < limit:
            return
        per_tick = self.s.dt / self.s.clock.time_scale  # s wall
        for rid in self.members.current.ids:
            last = self.heard.get(rid, self.start_wall)
            if f"robot/{rid}" not in self.alive:
                continue
            if rid not in self.silent and now - last > limit:
                self.silent.add(rid)
                self._event("robot_silent", robot=rid, silent_for=now - last)
            elif (
                rid in self.silent
                and rid not in self.members.losses
                and now - last >= max(SILENT_LOST_TICKS * per_tick, SILENT_LOST_FLOOR)
            ):
                if rid not in self.lost:
                    self.lost.append(rid)
                self._event(
                    "robot_lost",
                    robot=rid,
                    detected_wall=now,
                    cause="silent",
                    silent_ticks=int((now - last) / per_tick),
                )
                self.members.silent(rid, now)
        for rid, info in list(self.members.suspended.items()):
            if self.heard.get(rid, 0.0) > info["since_wall"] and f"robot/{rid}" in self.alive:
                if rid in self.silent:
                    self.silent.discard(rid)
                    self._event("robot_heard", robot=rid)
                self.members.heard_again(rid)

    @property
    def expected(self) -> set[str]:
        return {"plant"} | {f"robot/{i}" for i in self.ids}

    # --- measuring --------------------------------------------------------------------------

    def _in_window(self, tick: int) -> bool:
        """Whether a pose, command or state of ``tick`` can be this run's: not beyond the
        run's last tick (lockstep), not further ahead of the run's clock than every node's
        window allows (realtime, :func:`~gcf_mesh.nodes.runtime.message_window`). Older
        ticks are harmless (the meter ignores ticks it has measured), but a far-future one
        would make the meter skip every tick up to it."""
        if self.s.clock.mode != "realtime":
            return tick <= self.s.steps  # the plant publishes none beyond
        # The clock alone, not the meter's tick: what the meter accepted must not move the
        # window on (one forgery after another would walk it into the future).
        return tick <= self._clock_tick() + self.window.ahead

    def _is_member(self, rid: int) -> bool:
        """A member now, or in the membership being measured (one that just left)."""
        return rid in self.members.current.ids or self.meter.expects(rid)

    def _admissible(self, key: str, msg: PlantPose | VelocityCommand | RobotState) -> bool:
        """Count and refuse what no node of this run could have sent."""
        if keys.parse_robot_id(key) != msg.robot_id:
            # A robot may publish only on its own keys; the id inside must be that one too.
            self.inbox.count_malformed()
            return False
        if not self._in_window(msg.tick):
            self.rejected["out_of_window"] += 1
            return False
        if not self._is_member(msg.robot_id):
            self.rejected["not_member"] += 1
            return False
        return True

    def _handle(self, key: str, msg: object, wall: float) -> None:
        rec = self.recorder
        if isinstance(msg, _Liveliness):
            self._handle_alive(key, msg.alive, wall)
        elif isinstance(msg, (PlantPose, VelocityCommand, RobotState)) and not self._admissible(
            key, msg
        ):
            return
        elif isinstance(msg, PlantPose):
            self.rates["pose"] += 1
            self.meter.add_pose(msg.tick, msg.robot_id, msg.pose)
            if rec is not None:
                rec.pose(msg, wall)
        elif isinstance(msg, VelocityCommand):
            self.rates["cmd"] += 1
            # The leader of that tick's membership (a failover changes it from some tick on).
            if msg.robot_id == self.meter.leader_at(msg.tick):
                self.meter.add_leader_cmd(msg.tick, msg.v, msg.omega)
            if rec is not None:
                rec.cmd(msg, wall)
        elif isinstance(msg, RobotState):
            self.rates["state"] += 1
            self.stale[msg.robot_id] = msg.stale_neighbours
            self.heard[msg.robot_id] = max(self.heard.get(msg.robot_id, wall), wall)
            if msg.robot_id in self.silent:
                self.silent.discard(msg.robot_id)
                self._event("robot_heard", robot=msg.robot_id)
            self.members.saw_state(msg)
            if rec is not None:
                rec.state(msg, wall)
        elif isinstance(msg, JoinRequest):
            if key.rsplit("/", 1)[-1] != msg.nonce:
                self.inbox.count_malformed()
            else:
                self.members.join(msg, wall)
        elif isinstance(msg, FormationRequest):
            if key.rsplit("/", 1)[-1] != msg.nonce:
                self.inbox.count_malformed()
            else:
                self._answer_formation(msg)
        elif isinstance(msg, LinkReport):
            if msg.node != key.rsplit("/", 1)[-1] or msg.node not in self.nodes:
                self.rejected["unknown_node"] += 1  # made up: not in the summary's nodes
                return
            self.reports[msg.node] = msg
            if rec is not None:
                rec.link_report(msg, wall)

    def _answer_formation(self, msg: FormationRequest) -> None:
        """Decide a formation request (:meth:`~gcf_mesh.nodes.members.Members.request`) and
        answer it on its own key."""
        answer = self.members.request(msg)
        if answer is None:
            return
        accepted, tick, reason = answer
        # One publisher per answer, closed at once: a request's key is its own.
        pub = self.t.publisher(keys.formation_answer(self.run, msg.nonce), command=True)
        try:
            pub.put(
                encode(
                    FormationAnswer(
                        nonce=msg.nonce,
                        wall=time.time(),
                        accepted=accepted,
                        tick=tick,
                        reason=reason,
                    )
                )
            )
        finally:
            pub.close()

    def _measure_ready_ticks(self) -> str | None:
        """Measure ready ticks one by one; stop at the first after which the run is done
        (so that the end does not depend on how messages were batched) and say why."""
        # Until a stop: a supervisor far behind has many ticks ready, and Ctrl-C must not wait.
        while not self.stop.is_set():
            # The leader of the tick to measure (a failover changes it from some tick on).
            leader_alive = f"robot/{self.meter.leader_at(self.meter.next_tick)}" in self.alive
            row = self.meter.pop_next(leader_alive)
            if row is None:
                break
            self.pace.measured(row.tick)
            if self.recorder is not None:
                self.recorder.tick(row, time.time())
            self.members.check_newcomers(self._t())
            if self.members.switches:
                self.members.measured(row)
            _, overall = self.meter.convergence()
            self.members.failovers.measured(row.tick, overall)
            if overall != self.converged_at:
                self.converged_at = overall
                kind = "converged" if overall is not None else "formation_lost"
                self._event(kind, convergence_time=overall)
            done = self._done()
            if done:
                return done
        return None

    def _send_progress(self) -> None:
        """Lockstep: tell the plant the newest tick measured, every ``PROGRESS_EVERY``
        ticks (it stays within ``MEASURE_LEAD`` ticks of it)."""
        measured = self.meter.next_tick - 1
        if self.progress is not None and measured >= self.progress_sent + PROGRESS_EVERY:
            self.progress.put(encode(Progress(tick=measured, wall=time.time())))
            self.progress_sent = measured

    def convergence(self) -> tuple[dict[int, float | None], float | None]:
        """Per-follower and formation convergence time [s] over the ticks measured so far."""
        return self.meter.convergence()

    # --- the run ----------------------------------------------------------------------------

    def _wait_until_live(self) -> bool:
        began = time.time()
        while not self.stop.is_set() and self.stop_requested is None:
            for key, msg, wall in self.inbox.drain():
                self._handle(key, msg, wall)
            if self.expected <= self.alive:
                self._event("all_live", seconds=time.time() - began)
                return True
            if time.time() - began > self.startup_timeout:
                missing = sorted(self.expected - self.alive)
                self._event("startup_timeout", missing=missing)
                return False
            self.inbox.wait(0.05)
        return False

    def run_loop(self) -> dict[str, Any]:
        """The whole run; returns the summary (also written to ``out``)."""
        stopped_by = "interrupt"
        if self.recorder is not None and self.recorder.live is not None:
            self._event("live_view", url=self.recorder.live.address.url)
        if not self._wait_until_live():
            if self.stop.is_set():
                return self._finish(stopped_by)
            return self._finish(self._stop_request() or "startup_timeout")
        # Declarations propagate asynchronously: give the last subscribers a moment.
        time.sleep(0.3)
        lead = START_LEAD if self.s.clock.mode == "realtime" else 0.0
        start_wall = time.time() + lead
        self.control.put(encode(Control(command="start", stamp=0.0, wall=start_wall)))
        self._event("started", start_wall=start_wall, mode=self.s.clock.mode)
        self.start_wall = start_wall
        self.pace.start(start_wall)
        self.members.start(start_wall)
        last_status = 0.0
        while not self.stop.is_set():
            for key, msg, wall in self.inbox.drain():
                self._handle(key, msg, wall)
                if self.stop.is_set():  # a backlog must not keep a Ctrl-C waiting
                    break
            done = self._measure_ready_ticks()
            self._send_progress()
            self.members.tick(self.alive)
            self._check_silent()
            if (
                self.s.clock.mode == "realtime"
                and time.time() - start_wall > self.s.duration / self.s.clock.time_scale + OVERRUN
            ):
                stopped_by = "duration"  # the clock ran out even if measuring fell behind
                break
            if time.time() - last_status >= STATUS_PERIOD:
                self.out(self._status(time.time() - last_status))
                last_status = time.time()
            if done:
                stopped_by = done
                break
            if (requested := self._stop_request()) is not None:
                stopped_by = requested
                break
            if "plant" not in self.alive:
                # A signal to the whole group reaches every process at once: the plant may
                # go first.
                stopped_by = "interrupt" if self.stop.wait(0.2) else "plant_lost"
                break
            self.inbox.wait(0.02)
        self.stopping = self.members.stopping = True
        self.control.put(encode(Control(command="stop", stamp=self._t(), wall=time.time())))
        self._collect_last_reports()
        return self._finish(stopped_by)

    def _collect_last_reports(self) -> None:
        """Collect (and record) what the nodes send as they stop, until every member has
        sent its last link report (``final``) and its token has gone (the ``gone`` event
        of each node is in the recording), or its token has been gone for
        :data:`LAST_REPORT_AFTER_GONE` (killed: it never will), for at most
        :data:`LAST_REPORTS_WAIT`: an overloaded supervisor's backlog must not hold the
        summary past the launcher's grace (measured at 50 robots when it waited a fixed
        half second: the summary was lost). A fixed wait was also too short on a loaded
        machine, where nodes' last reports came after it and their counts were lost."""
        until = time.time() + LAST_REPORTS_WAIT

        def waiting() -> bool:
            now = time.time()
            for name in self.alive | self.gone_seen.keys():
                if _node_of(name) not in self.nodes:
                    continue
                report = self.reports.get(_node_of(name))
                if report is not None and report.final:
                    if name in self.alive:  # its token goes next: its departure is recorded
                        return True
                    continue
                # A token's loss can overtake the node's last report (seen: by 90 ms), and
                # a lockstep run's nodes stop on their own as the supervisor, behind, is
                # still measuring: a node gone a moment ago may still be heard from.
                if now - self.gone_seen.get(name, math.inf) > LAST_REPORT_AFTER_GONE:
                    continue  # killed, or gone for good
                return True
            return False

        while True:  # what has come first: reports may be queued behind their tokens
            for key, msg, wall in self.inbox.drain():
                self._handle(key, msg, wall)
                if time.time() >= until:
                    break
            if not waiting() or time.time() >= until:
                return
            self.inbox.wait(0.02)

    def _t(self) -> float:
        return self.meter.last_t

    def _stop_request(self) -> str | None:
        """``stop_request`` (said once as the event ``stop_requested``, with the wall time it
        came) if a stop this supervisor did not send came on the run's control key. Who sent
        it the message does not say: on a mesh with ``--users`` only the mesh's own
        processes may publish there (robots are denied at the router)."""
        if self.stop_requested is None:
            return None
        self._event("stop_requested", requested_wall=self.stop_requested)  # the run ends now
        return "stop_request"

    def _done(self) -> str | None:
        if not self.meter.times:
            return None
        if self._t() >= self.s.duration - 1e-9:
            return "duration"
        if self.s.hold is not None:
            _, overall = self.convergence()
            if overall is not None and self._t() - overall >= self.s.hold:
                return "hold"
        return None

    def _status(self, window: float) -> dict[str, Any]:
        per, overall = self.convergence()
        m = self.meter
        current = formation(self.members.current)
        rates = {k: (self.rates[k] - self.rate_window[k]) / max(window, 1e-9) for k in self.rates}
        self.rate_window = dict(self.rates)
        dropped = sum(
            int(st.get("dropped", 0)) for r in self.reports.values() for st in r.links.values()
        )
        return {
            "type": "status",
            "t": self._t(),
            "tick": self.meter.next_tick,
            "convergence_time": overall,
            "robots": {
                str(i): {
                    "e_f": m.last_errors.get(i),
                    "converged": per[i] is not None,
                    "stale": self.stale.get(i, 0),
                    "alive": f"robot/{i}" in self.alive,
                    "group": current.group_of(i).name if current and i in current.ids else None,
                    "joined": i in self.members.joins,
                }
                for i in m.robots
                if i in m.followers
            },
            "membership": list(self.members.log),
            "rates": rates,
            "dropped": dropped,
            "malformed": self._malformed(),
            "overflow": self.counters.overflow,
            **self._pace_status(),
        }

    def _pace_status(self) -> dict[str, Any]:
        """The live table's pace: the factor over the last status window, the lag now, the
        deadlines so far; says once, as an event, that the run is overloaded."""
        report = self.pace.report(self._node_counts(), self.counters.overflow, self._rec_dropped())
        if report["overload_reasons"] and not self.overload_said:
            self.overload_said = True
            self._event("overloaded", reasons=report["overload_reasons"])
        lag = max(0, self.pace.newest.tick - (self.meter.next_tick - 1))
        return {
            "realtime_factor": self.pace.window_factor(),
            "lag_ticks": lag if self.meter.times else None,
            "deadlines_met": report["deadlines_met"],
            "overloaded": report["overloaded"],
        }

    def _node_counts(self) -> dict[str, dict[str, int]]:
        """Every node's latest counters, by name."""
        return {
            name: {
                "ticks": r.ticks,
                "missed": r.missed,
                "skipped": r.skipped,
                "malformed": r.malformed,
                "out_of_window": r.out_of_window,
                "overflow": r.overflow,
            }
            for name, r in sorted(self.reports.items())
        }

    def _rec_dropped(self) -> int:
        return 0 if self.recorder is None else sum(self.recorder.dropped.values())

    def _malformed(self) -> int:
        return self.counters.malformed + sum(r.malformed for r in self.reports.values())

    def _finish(self, stopped_by: str) -> dict[str, Any]:
        _, overall = self.convergence()
        m = self.meter
        links: dict[str, dict[str, float | int]] = {}
        for report in self.reports.values():
            for name, st in report.links.items():
                links[name] = LinkStats.from_dict(st).as_dict()
        summary = {
            "type": "summary",
            "run": self.run,
            "scenario": self.s.name,
            "law": self.s.law,
            "mode": self.s.clock.mode,
            "seed": self.s.seed,
            "stopped_by": stopped_by,
            # The run's time zero (wall clock): also in the "started" event, which a long
            # run's newest EVENTS_KEPT events may no longer hold.
            "start_wall": self.start_wall,
            "converged": overall is not None,
            "convergence_time": overall,
            "ticks": len(m.times),
            "last_tick": m.next_tick - 1,
            "skipped_ticks": m.skipped,
            # The ticks skipped and those measured without their leader command, which a
            # replay of the recording (analyze), holding the late messages, must skip too.
            "replay": m.replay_notes(),
            "t_end": self._t(),
            "tolerance": self.s.tolerance,
            "robots": m.robot_report(),
            "links": links,
            "nodes": self._node_counts(),
            "malformed": self._malformed(),
            "rejected": dict(self.rejected),
            # Messages the supervisor itself had no time for (its inbox full: it fell behind).
            "overflow": self.counters.overflow,
            "joins_rate_limited": self.members.joins_rate_limited,
            # Admissions whose robot never showed its token (they never were members).
            "joins_abandoned": self.members.joins_abandoned,
            **(
                {
                    "formations_refused": self.members.formations_refused,
                    "formations_rate_limited": self.members.formations_rate_limited,
                }
                if self.members.answers or self.members.formations_rate_limited
                else {}
            ),
            "lost": self.lost,
            "joins": {str(rid): info for rid, info in self.members.joins.items()},
            # Path-leader failovers (gcf_mesh.analysis.failover): loss to leader, to converged.
            "failovers": self.members.failovers.report(self.start_wall),
            "members": list(self.members.current.ids),
            **({"switches": self.members.switch_summary()} if self.members.switches else {}),
            # What validation let run under `feasibility: warn` (a slot beyond its limits).
            **({"warnings": list(self.s.warnings)} if self.s.warnings else {}),
            "events": list(self.events),
            "pose_digest": m.digest,
            "final_poses": {str(i): list(p) for i, p in m.final.items()},
            # Whether the run kept real time (gcf_mesh.analysis.pace), and the recorder's counts.
            **self.pace.report(
                self._node_counts(),
                self.counters.overflow,
                self._rec_dropped(),
                # A run that ran its course was measured to its end, or the figures are short.
                (self._t(), self.s.duration) if stopped_by == "duration" else None,
            ),
        }
        if self.recorder is not None:
            if self.recorder.path is not None:
                summary["recording"] = str(self.recorder.path)
            summary["recorder"] = self.recorder.stats()
            self.recorder.summary(summary, time.time())
        self.out(summary)
        return summary


def unstarted_run(scenario: RunSpec, run: str, record: Path | None) -> dict[str, Any]:
    """The summary (``stopped_by: interrupt``) of a run stopped before it started, also
    written as a finished recording to ``record`` (if any): what ``gcf-mesh up`` leaves
    when it is interrupted while its mesh starts and the supervisor was killed (still
    importing when the launcher's :data:`~gcf_mesh.launch.SHUTDOWN_GRACE` ran out) before
    it could write its own. The very shape of a supervisor's summary (a
    :class:`Supervisor` on a transport to nowhere, stopped), so every reader of summaries
    reads it."""
    recorder = BackgroundRecorder(Recorder(record, scenario, run)) if record else None
    transport = MemoryTransport(MemoryBus())
    stop = StopFlag(install=False)
    stop.set()
    try:
        sup = Supervisor(scenario, transport, run, stop, out=lambda line: None, recorder=recorder)
        return sup.run_loop()  # stopped: it finishes at once, as interrupted
    finally:
        transport.close()
        if recorder is not None:
            recorder.close()


class _Liveliness:
    """A liveliness change queued for the main loop."""

    __slots__ = ("alive",)

    def __init__(self, alive: bool) -> None:
        self.alive = alive


def main(argv: Sequence[str] | None = None) -> int:
    """Process entry point: exit 0 converged, 1 not converged, 3 startup failed."""
    from gcf_mesh.nodes.cli_args import (
        lower_priority,
        node_parser,
        open_transport,
        scenario_or_exit,
    )

    parser = node_parser("gcf-mesh supervisor", argparse.ArgumentParser)
    parser.add_argument("--summary", type=Path, default=None, help="write the summary here")
    parser.add_argument("--startup-timeout", type=float, default=60.0)
    parser.add_argument("--record", type=Path, default=None, help="MCAP file to record to")
    parser.add_argument(
        "--foxglove",
        type=parse_address,
        default=None,
        metavar="[HOST:]PORT",
        help="serve the run live to the Foxglove app (Foxglove WebSocket) there",
    )
    parser.add_argument(
        "--max-robots",
        type=int,
        default=None,
        help=f"most robots the run may hold, joined ones included (default: +{EXTRA_MEMBERS})",
    )
    args = parser.parse_args(argv)
    scenario = scenario_or_exit(args.scenario)
    if formation(scenario) is not None and scenario.clock.mode == "realtime":
        # Re-planning a departure assigns slots with scipy: import it now, not in the
        # middle of the run when the first robot leaves (it takes a noticeable while).
        import scipy.optimize  # noqa: F401
    die_with_parent()
    lower_priority(args)  # before the recorder's thread and the session's start
    stop = StopFlag()
    try:
        live = LiveView(args.foxglove, args.run) if args.foxglove is not None else None
    except OSError as exc:
        print(f"gcf-mesh supervisor: error: {exc}", file=sys.stderr)
        return EXIT_RUNTIME
    try:
        recorder = (
            BackgroundRecorder(Recorder(args.record, scenario, args.run, live=live))
            if args.record or live
            else None
        )
    except OSError as exc:
        if live is not None:
            live.close()
        print(f"gcf-mesh supervisor: error: cannot record to {args.record}: {exc}", file=sys.stderr)
        return EXIT_RUNTIME
    try:
        # Stopped before it connected (Ctrl-C while the mesh starts): a run that never
        # started needs no network, and the router may be gone by now; its summary and
        # recording, saying so, are written all the same.
        transport = MemoryTransport(MemoryBus()) if stop.is_set() else open_transport(args)
    except SystemExit:
        if recorder is not None:
            recorder.close()
        raise
    try:
        sup = Supervisor(
            scenario,
            transport,
            args.run,
            stop,
            startup_timeout=args.startup_timeout,
            recorder=recorder,
            max_robots=args.max_robots,
        )
        summary = sup.run_loop()
    finally:
        transport.close()
        if recorder is not None:
            recorder.close()
    if args.summary is not None:
        args.summary.parent.mkdir(parents=True, exist_ok=True)
        args.summary.write_text(json.dumps(summary, indent=2))
    if summary["stopped_by"] == "startup_timeout":
        return EXIT_RUNTIME
    return EXIT_CONVERGED if summary["converged"] else EXIT_NOT_CONVERGED


if __name__ == "__main__":
    sys.exit(main())
