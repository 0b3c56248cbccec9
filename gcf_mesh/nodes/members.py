"""The supervisor's membership of a run: who is in which group and slot now, and how that
changes.

A law whose formation can be re-planned (:func:`gcf_mesh.laws.formation`), under the
realtime clock: :class:`Members` admits robots that ask to join (``gcf-mesh robot
--connect``; :mod:`gcf_mesh.membership` plans the id, group and slot), re-plans when a robot
leaves or is lost, and publishes the :class:`~gcf_mesh.messages.Roster` (once a second and
on every change, effective :func:`~gcf_mesh.nodes.runtime.roster_lead` ticks later) that
every node builds its topology from. It answers join requests through the roster, limits
their rate (a token bucket), and tells the meter, the recorder (``/membership``) and the
events of every change. When the path leader is lost it elects a successor
(:func:`~gcf_mesh.membership.plan_failover`, which continues the path from the lost
leader's last published path state), says so (``leader_lost``, ``leader_elected`` or
``no_successor``) and measures the failover (:mod:`gcf_mesh.analysis.failover`). Any other
run's membership is its scenario, and stays so.

**A joiner that never shows up costs the formation nothing.** An admission is *pending*
until its robot's liveliness token (``gcf/<run>/alive/robot/<id>``) appears: the roster's
answer gives the id (``join_pending``) but lists no new member, so no slot, group or
topology changes and the meter measures nothing new. Only when the token is seen is the
robot planned in (:func:`~gcf_mesh.membership.plan_join` against the membership in force
then, with what it asked for and the id it was given; ``robot_joined``), or refused then
(``join_refused``: the run filled up, the slot became infeasible). A pending admission whose
token does not appear within :data:`JOIN_TOKEN_TIMEOUT` is dropped (``join_abandoned``,
counted in the summary's ``joins_abandoned``), its answer withdrawn and its id not given
again. Pending admissions hold an id and a few hundred bytes each; the join rate limit
bounds them to ``JOIN_BURST + JOIN_RATE * JOIN_TOKEN_TIMEOUT`` (14) at once. On a mesh
with ``--users`` a robot may declare only its own id's token, so a flood from one robot's
credentials (every admission a new id) never gets past pending.

**A silent robot is planned around.** A robot whose states stopped while its token lives
(hung, SIGSTOPped, or its token held by another client) is reported ``robot_silent`` by the
supervisor; once it has been silent for ``SILENT_LOST_TICKS`` (40) ticks of the run's clock
(and at least ``SILENT_LOST_FLOOR``, 3 s, of wall time: a loaded machine delays states),
the supervisor treats it as lost (``robot_lost`` with ``cause: silent``): :meth:`silent`
plans it out as any loss, and the roster lists it as ``suspended``, so that the robot, should
it wake, does not stop (as a robot the roster drops does) but waits, braked, publishing its
states. When it is heard again (``robot_heard``) :meth:`heard_again` plans it in as a joiner
would (:func:`~gcf_mesh.membership.plan_join`: its id, its group, where it stands, its
limits; ``robot_joined`` with ``rejoined: true``), or refuses it (``join_refused``; it then
stops, as a dropped robot does). Its token's loss forgets it.

**Losses that arrive together are one change.** A robot's loss (its token gone) is not
planned at once: every loss seen within :data:`LOSS_WINDOW` (0.4 s wall) of the first is
gathered, and all are planned out together (:func:`~gcf_mesh.membership.plan_losses`),
effective at one tick: one ``replanned`` event, one roster version. While another member has
gone quiet since the first loss (no state since, one shortly before: it is likely lost too,
its token's loss on its way) the window stays open, up to :data:`LOSS_WINDOW_MAX` (1 s
wall). (Two robots SIGKILLed in the same instant were seen 0.14 s, and 0.66 s, apart on a
machine at load 40; the later one had gone quiet with the first.) The
window is part of the change's lead: it takes effect the roster lead after the first loss
was seen, and at least ``ROSTER_LEAD_TICKS`` after it is decided, so a failover is not
later by the whole window. The path leader's
successor is elected among the robots left, so a robot whose token is gone (seen before
the plan is made) is never elected; ``leader_lost`` is said when the loss is seen.

Formation switches (the scenario's ``schedule``, and ``gcf-mesh formation`` requests) are
changes of the membership like joins: in a realtime run the supervisor applies each to the
membership in force (:func:`~gcf_mesh.scenario.switch_formation`) and the roster carries the
result, effective at the schedule's tick (published :func:`~gcf_mesh.nodes.runtime.
roster_lead` ticks ahead, and more), so a robot that joins later is planned into the
switched formation and no node applies a switch twice. A lockstep run has no rosters: every
node applies the schedule itself at its ticks (:func:`~gcf_mesh.scenario.
formations_in_force`), the meter here too. Either way each switch goes to ``/formation``
and the events.
"""

from __future__ import annotations

import math
import time
from collections import deque
from collections.abc import Callable
from typing import Any

from gcf_mesh.analysis.failover import Failovers
from gcf_mesh.errors import ScenarioError
from gcf_mesh.laws import formation
from gcf_mesh.measurement import TickMeter, TickRow
from gcf_mesh.membership import (
    JoinPlan,
    decode_members,
    encode_members,
    external_body_problem,
    parse_want,
    plan_join,
    plan_losses,
    topology_join_problem,
)
from gcf_mesh.messages import (
    FormationRequest,
    JoinRequest,
    RobotState,
    Roster,
    encode,
    short_reason,
)
from gcf_mesh.nodes.runtime import ROSTER_LEAD, ROSTER_LEAD_TICKS, roster_lead
from gcf_mesh.recording.background import BackgroundRecorder
from gcf_mesh.scenario import RunSpec, Switch, moved_by, switch_formation
from gcf_mesh.transport.base import Publisher

__all__ = ["Members", "join_problem"]

ROSTER_PERIOD = 1.0  # s wall between roster re-sends
ROSTER_MIN_GAP = 0.2  # s wall: repeated join requests re-send the roster at most this often
JOIN_LEAD = ROSTER_LEAD  # s wall (and some ticks) between deciding a change and applying it
JOIN_TOKEN_TIMEOUT = 5.0  # s wall for a pending admission's liveliness token to appear
LOSS_WINDOW = 0.4  # s wall: losses seen within this of the first are one change (issue 27) ...
LOSS_WINDOW_MAX = 1.0  # ... or this, while another member went quiet as they came
IN_FORMATION_HOLD = 1.0  # s a newcomer stays inside the tolerance before it counts as in formation
REPLIES_KEPT = 64  # join answers the roster carries (the newest)
REPLIES_REMEMBERED = 1024  # join answers kept to recognise repeats (the newest)
JOIN_RATE = 2.0  # joins admitted per second at most, on average ...
JOIN_BURST = 4.0  # ... and at most this many at once
FORMATION_RATE = 1.0  # formation requests decided per second at most, on average ...
FORMATION_BURST = 3.0  # ... and at most this many at once
ANSWERS_REMEMBERED = 256  # formation answers kept to answer repeats (the newest)

Event = Callable[..., None]
"""``event(kind, robot=None, **fields)``: the supervisor's event (printed, kept, recorded)."""


class _TokenBucket:
    """At most ``burst`` decisions at once and ``rate`` a second on average, so that a flood
    of requests (joins, formation changes) cannot flood the membership."""

    def __init__(self, burst: float, rate: float) -> None:
        self.burst, self.rate = burst, rate
        self.tokens, self.refill = burst, time.time()

    def take(self) -> bool:
        """One decision now, if the bucket allows it."""
        now = time.time()
        self.tokens = min(self.burst, self.tokens + (now - self.refill) * self.rate)
        self.refill = now
        if self.tokens < 1.0:
            return False
        self.tokens -= 1.0
        return True


def join_problem(spec: RunSpec) -> str | None:
    """Why no robot can join a run of ``spec``, whatever it asks and whenever, or None:
    its law has no groups, its clock is lockstep, or its topology takes no newcomer
    (:func:`~gcf_mesh.membership.topology_join_problem`). The supervisor refuses every
    join with it, and ``gcf-mesh up`` says it rather than where robots could join."""
    planned = formation(spec)
    if planned is None:
        return f"robots cannot join {spec.law} runs (the law has no groups to join)"
    if spec.clock.mode != "realtime":
        return "robots can join realtime runs only (a lockstep run waits for a fixed set)"
    return topology_join_problem(planned)


class Members:
    """The membership of one run (see the module docstring).

    ``tick_now()`` is the control tick the run's clock is at; ``admitted(rid)`` is called
    when robot ``rid`` is admitted (the supervisor expects its node from then on).
    """

    def __init__(
        self,
        scenario: RunSpec,
        max_robots: int,
        meter: TickMeter,
        roster_pub: Publisher,
        event: Event,
        tick_now: Callable[[], int],
        admitted: Callable[[int], None],
        recorder: BackgroundRecorder | None = None,
        clock_tick: Callable[[], int] | None = None,
        last_heard: Callable[[int], float | None] | None = None,
    ) -> None:
        self.s = scenario
        # When each robot's latest state came (wall), for the loss window; the supervisor's.
        self.last_heard = last_heard if last_heard is not None else (lambda rid: None)
        # The run clock's tick (when a loss is seen); the supervisor's, else tick_now.
        self.clock_tick = clock_tick if clock_tick is not None else tick_now
        self.failovers = Failovers(scenario.dt, scenario.clock.time_scale)
        self.path_tick, self.path_index = -1, 0  # the path leader's newest path state
        self.max_robots = max_robots
        self.meter, self.roster_pub, self.recorder = meter, roster_pub, recorder
        self.event, self.tick_now, self.admitted = event, tick_now, admitted
        self.current = scenario
        self.version = 0
        self.effective_tick = 0
        self.replies: dict[str, object] = {}
        self.joins: dict[int, dict[str, Any]] = {}
        # Admitted, not planned in: their token has not been seen (module docstring).
        self.pending: dict[int, dict[str, Any]] = {}
        self.joins_abandoned = 0
        self.gone_ids: set[int] = set()
        # Losses seen and not yet planned out: robot -> (wall seen, clock tick seen).
        self.losses: dict[int, tuple[float, int]] = {}
        self.losses_since = 0.0  # wall time the first of them was seen
        # Planned around while silent, token alive: robot -> what it is planned in with again.
        self.suspended: dict[int, dict[str, Any]] = {}
        self.log: deque[str] = deque(maxlen=5)  # the live table's latest changes
        self.start_wall: float | None = None
        self.stopping = False
        self.last_roster = 0.0
        self.join_bucket = _TokenBucket(JOIN_BURST, JOIN_RATE)
        self.joins_rate_limited = 0
        self.switches: list[dict[str, Any]] = []  # every switch made, for the summary
        self._watch = 0  # switches before this one have had their re-forming window
        self.answers: dict[str, tuple[bool, int, str]] = {}  # formation requests answered
        self.answered_at: dict[str, float] = {}  # wall time each was last answered
        self.formation_bucket = _TokenBucket(FORMATION_BURST, FORMATION_RATE)
        self.formations_refused = 0
        self.formations_rate_limited = 0
        planned = formation(scenario)
        self.schedule: list[Switch] = list(planned.schedule) if planned is not None else []
        if planned is not None and scenario.clock.mode != "realtime":
            self._lockstep_schedule()

    def _lockstep_schedule(self) -> None:
        """Lockstep: the meter measures each scheduled formation from its tick on (every
        robot applies it itself); recorded at the start."""
        current = formation(self.s)
        assert current is not None
        for sw in self.schedule:
            after = switch_formation(current, sw.group, sw.formation, sw.where)
            self.meter.change(sw.tick, after)
            self._add_switch(
                {
                    "tick": sw.tick,
                    "group": sw.group,
                    "formation": dict(sw.formation),
                    "robots": list(moved_by(current, after)),
                    "source": "schedule",
                    "members": encode_members(after),
                }
            )
            current = after
        self.schedule = []

    def start(self, start_wall: float) -> None:
        """The run started at ``start_wall``: the first roster goes out (and, in lockstep,
        the schedule's switches to the recording and the events)."""
        self.start_wall = start_wall
        for sw in self.switches:
            self._switched(sw, time.time())
        self.publish()

    def tick(self, alive: set[str]) -> None:
        """Once a loop: make the schedule's switches that are due; plan out the losses
        gathered (once their window has passed); plan in the pending
        admissions whose token has come, drop those whose token is overdue (``alive``: the
        tokens held now); re-send the roster when due."""
        self._scheduled()
        for rid, info in self.suspended.items():
            # Where the plant left it: its last pose measured before its leave took effect.
            if rid in self.meter.final:
                info["pose"] = self.meter.final[rid]
        self._settle_losses()
        self._settle_pending(alive)
        if time.time() - self.last_roster >= ROSTER_PERIOD:
            self.publish()

    def _add_switch(self, info: dict[str, Any]) -> None:
        """Keep a switch (ticks never decrease: changes apply in the order they are made);
        it ends the window of every earlier switch of an earlier tick still open."""
        for sw in self.switches[self._watch :]:
            if sw["tick"] < info["tick"] and sw.get("_end") is None:
                sw["_end"] = info["tick"]
        self.switches.append(info)

    def measured(self, row: TickRow) -> None:
        """A tick was measured: follow each switch's re-forming (the robots it moved all
        inside the tolerance since some tick, within the ticks before the next switch's)."""
        switches = self.switches
        # Windows close in tick order: those before _watch are over for good.
        while self._watch < len(switches) and row.tick >= switches[self._watch].get(
            "_end", math.inf
        ):
            self._watch += 1
        errors: dict[int, float] | None = None
        for sw in switches[self._watch :]:
            if row.tick < sw["tick"]:
                break  # and so are all after it
            if row.tick >= sw.get("_end", math.inf):
                continue
            if errors is None:
                errors = dict(zip(row.followers, row.e_f.tolist(), strict=True))
            inside = all(abs(errors.get(r, 0.0)) < self.s.tolerance for r in sw["robots"])
            if not inside:
                sw["_entered"] = None
            elif sw.get("_entered") is None:
                sw["_entered"] = row.tick

    def switch_summary(self) -> list[dict[str, Any]]:
        """Every switch made, with its re-forming time [s] as the meter saw it live (the
        figure ``analyze`` and ``sim`` report: :func:`gcf_mesh.laws.slots.switch_report`)."""
        out = []
        for sw in self.switches:
            entered = sw.get("_entered")
            took = None if entered is None else round((entered - sw["tick"]) * self.s.dt, 6)
            out.append(
                {
                    **{k: v for k, v in sw.items() if not k.startswith("_") and k != "members"},
                    "t": round(sw["tick"] * self.s.dt, 6),
                    "reformed": took is not None,
                    "reform_time": took,
                }
            )
        return out

    def request(self, msg: FormationRequest) -> tuple[bool, int, str] | None:
        """Decide a formation request (``gcf-mesh formation``, its key already checked to be
        its nonce's): ``(accepted, tick, reason)``, the same again for a repeat; None when it
        goes unanswered (before the start, or over the rate: the client asks again)."""
        if msg.nonce in self.answers:
            # A repeat (the answer was lost, or a flood): answered again, not too often.
            if time.time() - self.answered_at.get(msg.nonce, 0.0) < ROSTER_MIN_GAP:
                return None
            self.answered_at[msg.nonce] = time.time()
            return self.answers[msg.nonce]
        if self.start_wall is None:
            return None
        if not self.formation_bucket.take():
            self.formations_rate_limited += 1
            return None
        data = dict(msg.formation)
        current = formation(self.current)
        if "spacing" not in data and current is not None:
            # Without a spacing, a shaped group keeps its own.
            own = next((g for g in current.groups if g.name == msg.group), None)
            if own is not None and own.shape is not None:
                data["spacing"] = own.spacing
        result = self.switch(msg.group, data, "request", where="request")
        if isinstance(result, str):
            self.formations_refused += 1
            answer = (False, 0, short_reason(result))
        else:
            answer = (
                True,
                result,
                f"{msg.group} switches at tick {result} (t = {result * self.s.dt:.2f} s)",
            )
        self.answers[msg.nonce] = answer
        self.answered_at[msg.nonce] = time.time()
        while len(self.answers) > ANSWERS_REMEMBERED:
            oldest = next(iter(self.answers))
            del self.answers[oldest]
            self.answered_at.pop(oldest, None)
        return answer

    def _scheduled(self) -> None:
        """Realtime: a scheduled switch is decided twice the roster lead before its tick, so
        its roster is everywhere by then and it takes effect at that tick."""
        if self.start_wall is None or not self.schedule:
            return
        horizon = self.tick_now() + 2 * roster_lead(self.s)
        while self.schedule and self.schedule[0].tick <= horizon:
            sw = self.schedule.pop(0)
            self.switch(sw.group, dict(sw.formation), "schedule", at=sw.tick, where=sw.where)

    def switch(
        self,
        group: str,
        data: dict[str, Any],
        source: str,
        *,
        at: int | None = None,
        where: str = "formation",
    ) -> int | str:
        """Switch ``group``'s formation (or the leaders', ``"leaders"``) to ``data`` from tick
        ``at`` on (or as soon as a roster can carry it): the tick it takes effect, or why it
        cannot (nothing changes then)."""
        current = formation(self.current)
        if current is None:
            return f"{self.current.law} runs have no formation to switch"
        if self.s.clock.mode != "realtime":
            return "formations switch on demand in realtime runs only (lockstep: schedule:)"
        if self.stopping:
            return "the run is ending"
        try:
            after = switch_formation(current, group, data, where)
            decode_members(current, encode_members(after))  # what every node will rebuild
        except ValueError as exc:
            # A scenario error names the run's file, which is the supervisor's, not the asker's.
            why = f"{exc.field}: {exc.message}" if isinstance(exc, ScenarioError) else str(exc)
            self.event("switch_refused", group=group, source=source, reason=why)
            return why
        tick = self._change(after, at)
        info = {
            "tick": tick,
            "group": group,
            "formation": data,
            "robots": list(moved_by(current, after)),
            "source": source,
            "members": encode_members(after),
        }
        self._add_switch(info)
        self._switched(info, time.time())
        return tick

    def _switched(self, info: dict[str, Any], wall: float) -> None:
        """Tell the live table, the recording and the events of a switch."""
        tick, group = info["tick"], info["group"]
        self.log.append(f"t {tick * self.s.dt:.2f} s: formation of {group} switched")
        if self.recorder is not None:
            self.recorder.formation_switch(
                tick, group, info["source"], self.version, info["formation"], info["members"], wall
            )
        self.event(
            "formation_switched",
            group=group,
            tick=tick,
            source=info["source"],
            formation=info["formation"],
            robots=info["robots"],
        )

    def join(self, msg: JoinRequest, wall: float) -> None:
        """Answer a join request (its key already checked to be its nonce's): refused, or
        admitted as pending (an id in the roster's answers, no member yet: it is planned in
        when its token appears, see the module docstring)."""
        if msg.nonce in self.replies:  # a repeat: the roster answers it again (not too often)
            if time.time() - self.last_roster >= ROSTER_MIN_GAP:
                self.publish()
            return
        if self.start_wall is None:
            return  # before the start: it asks again
        if not self.join_bucket.take():
            self.joins_rate_limited += 1
            return  # unanswered: a real robot asks again in 0.5 s
        plan = self._admit(msg.want)
        if isinstance(plan, str):
            self.reply(msg.nonce, plan)
            self.event("join_refused", nonce=msg.nonce, reason=plan)
            self.publish()
            return
        rid = plan.robot_id
        self.reply(msg.nonce, rid)
        self.pending[rid] = {
            "nonce": msg.nonce,
            "want": dict(msg.want),
            "started_wall": msg.started,
            "request_wall": msg.wall,
            "admitted_wall": time.time(),
        }
        self.event("join_pending", robot=rid, nonce=msg.nonce)
        self.publish()  # the answer; the membership (and its version) is unchanged

    def _settle_pending(self, alive: set[str]) -> None:
        """Plan in each pending admission whose token is held now; drop those whose token
        has not come within :data:`JOIN_TOKEN_TIMEOUT` (they never were members)."""
        for rid, info in list(self.pending.items()):
            if f"robot/{rid}" in alive:
                del self.pending[rid]
                self._plan_in(rid, info)
            elif time.time() - info["admitted_wall"] > JOIN_TOKEN_TIMEOUT:
                del self.pending[rid]
                self.joins_abandoned += 1
                self.gone_ids.add(rid)  # not given again: a slow robot may still hold it
                # Should it still ask, it is told so; should it come anyway, it is not listed.
                self.reply(info["nonce"], "admission expired: no liveliness token in time")
                self.event("join_abandoned", robot=rid, reason="no liveliness token")

    def _plan_in(self, rid: int, info: dict[str, Any]) -> None:
        """A pending robot's token came: plan it into the membership in force now."""
        plan = self._admit(info["want"], rid)
        if isinstance(plan, str):
            self.gone_ids.add(rid)
            self.reply(info["nonce"], plan)
            self.event("join_refused", robot=rid, nonce=info["nonce"], reason=plan)
            self.publish()
            return
        self.admitted(rid)
        tick = self._change(plan.scenario)
        new = plan.scenario
        group, slot = new.group_of(rid).name, new.slots[rid]
        self.joins[rid] = {
            "group": group,
            "slot": list(slot),
            "tick": tick,
            "started_wall": info["started_wall"],
            "request_wall": info["request_wall"],
            "in_formation_t": None,
            "connect_to_formation_s": None,
            "admitted_wall": info["admitted_wall"],
        }
        self._record("join", rid, tick, time.time(), group, slot)
        self.event("robot_joined", robot=rid, group=group, slot=list(slot), tick=tick)

    def leave(self, rid: int, wall: float) -> None:
        """Robot ``rid`` left or was lost (its token went at ``wall``): planned out with
        every other loss seen within :data:`LOSS_WINDOW` of the first, as one change
        (:meth:`tick`, :func:`~gcf_mesh.membership.plan_losses`); its id is not given again
        (a robot that was slow to come could still start with it). The path leader's loss
        is said at once (``leader_lost``), its successor elected with the others' losses."""
        current = formation(self.current)
        if current is None or self.s.clock.mode != "realtime":
            return
        if rid not in current.ids or rid in self.losses:
            return
        if not self.losses:
            self.losses_since = time.time()
        loss_tick = self.clock_tick()
        self.losses[rid] = (wall, loss_tick)
        if rid == current.path_leader:
            self.failovers.lost(rid, loss_tick, wall)
            self.event(
                "leader_lost",
                robot=rid,
                loss_tick=loss_tick,
                loss_wall=wall,
                path_index=self.path_index,
                group=current.group_of(rid).name,
            )

    def silent(self, rid: int, wall: float) -> None:
        """Robot ``rid`` has been silent too long (its token lives): plan it out as a loss,
        and keep what it is planned in with again when it is heard (module docstring)."""
        current = formation(self.current)
        if current is None or rid not in current.ids or rid in self.suspended:
            return
        robot = current.robots[current.index(rid)]
        want: dict[str, Any] = {
            "group": current.group_of(rid).name,
            "v_max": robot.v_max,
            "omega_max": robot.omega_max,
        }
        if robot.external:
            want["external"] = True
        self.suspended[rid] = {"want": want, "since_wall": wall}
        self.leave(rid, wall)

    def heard_again(self, rid: int) -> None:
        """A suspended robot was heard: plan it in again, where it stands (the pose the
        meter last measured), or refuse it (then it is no longer suspended, and stops)."""
        info = self.suspended.pop(rid, None)
        if info is None or rid in self.losses:
            if info is not None:
                self.suspended[rid] = info  # its loss is not planned yet: heard once it is
            return
        want = dict(info["want"])
        pose = self.meter.final.get(rid, info.get("pose"))
        if pose is not None:
            want["pose"] = [float(v) for v in pose]
        plan = self._admit(want, rid)
        if isinstance(plan, str):
            self.event("join_refused", robot=rid, reason=plan, rejoin=True)
            self.publish()
            return
        self.admitted(rid)
        tick = self._change(plan.scenario)
        group, slot = plan.scenario.group_of(rid).name, plan.scenario.slots[rid]
        self._record("join", rid, tick, time.time(), group, slot)
        self.event(
            "robot_joined", robot=rid, group=group, slot=list(slot), tick=tick, rejoined=True
        )

    def forget(self, rid: int) -> None:
        """Robot ``rid``'s token went: a suspended robot is not coming back."""
        if self.suspended.pop(rid, None) is not None:
            self.publish()

    def saw_state(self, msg: RobotState) -> None:
        """An admissible state arrived: the path leader's carries its path state, which a
        successor takes over should it be lost."""
        current = formation(self.current)
        if (
            current is not None
            and msg.robot_id == current.path_leader
            and msg.tick >= max(self.path_tick, 0)
        ):
            self.path_tick, self.path_index = msg.tick, msg.path_index

    def _going_quiet(self) -> bool:
        """Whether another member has not been heard since the first loss of the window
        was seen, having been heard shortly before: likely lost with it, its token's loss
        still on its way (on a loaded machine it trailed the other's by 0.66 s)."""
        for rid in self.current.ids:
            last = self.last_heard(rid)
            if (
                rid not in self.losses
                and last is not None
                and self.losses_since - LOSS_WINDOW_MAX <= last <= self.losses_since
            ):
                return True
        return False

    def _settle_losses(self) -> None:
        """Plan out the losses gathered once :data:`LOSS_WINDOW` has passed since the first:
        one change, effective at one tick for every node (``replanned``, once), the path
        leader's successor elected among the robots left, or said that nobody can be."""
        if not self.losses:
            return
        waited = time.time() - self.losses_since
        if waited < LOSS_WINDOW or (waited < LOSS_WINDOW_MAX and self._going_quiet()):
            return
        losses, self.losses = self.losses, {}
        current = formation(self.current)
        if current is None or self.stopping:
            return
        lead = current.path_leader
        try:
            plan = plan_losses(current, list(losses), self.path_index)
            base = formation(self.s)
            assert base is not None
            decode_members(base, encode_members(plan.scenario))  # what every node rebuilds
        except ValueError as exc:
            for rid in losses:
                if rid == lead:
                    self.failovers.none(rid, str(exc))
                    self.event("no_successor", robot=rid, reason=str(exc))
                else:
                    self.event("no_replan", robot=rid, reason=str(exc))
            return
        if plan.problem is not None:
            self.failovers.none(lead, plan.problem)
            self.event("no_successor", robot=lead, reason=plan.problem)
        if not plan.lost:
            return
        self.gone_ids.update(plan.lost)
        after = plan.scenario
        tick = self._change(after, since=min(t for _, t in losses.values()))
        self.event(
            "replanned",
            lost=list(plan.lost),
            tick=tick,
            version=self.version,
            window_s=LOSS_WINDOW,
            elected=None if plan.election is None else plan.election.robot,
        )
        election = plan.election
        if election is not None:
            wall, loss_tick = losses[lead]
            # The successor's states count from the tick it leads on (before, it is a
            # follower and publishes 0).
            self.path_tick, self.path_index = tick, after.path_index
            self.failovers.elected(lead, election.robot, tick, election.why, after.path_index)
            self.log.append(f"t {tick * self.s.dt:.2f} s: robot {election.robot} leads the path")
            self.event(
                "leader_elected",
                robot=election.robot,
                lost=lead,
                why=election.why,
                out_degree=election.out_degree,
                tick=tick,
                loss_tick=loss_tick,
                path_index=after.path_index,
                decided_s=time.time() - wall,
            )
        for rid in plan.lost:
            group = current.group_of(rid).name
            self._record("leave", rid, tick, losses[rid][0], group, None)
            self.event("robot_left", robot=rid, group=group, tick=tick)

    def check_newcomers(self, t: float) -> None:
        """Report each joined robot once it has stayed in the tolerance for a while (``t``:
        the newest measured time [s])."""
        for rid, info in self.joins.items():
            if info["in_formation_t"] is not None or self.start_wall is None:
                continue
            entered = self.meter.robot_convergence(rid)
            if entered is None or t - entered < IN_FORMATION_HOLD:
                continue
            entered_wall = self.start_wall + entered / self.s.clock.time_scale
            info["in_formation_t"] = entered
            info["connect_to_formation_s"] = entered_wall - info["started_wall"]
            self.event(
                "robot_in_formation",
                robot=rid,
                in_formation_t=entered,
                connect_to_formation_s=info["connect_to_formation_s"],
            )

    def reply(self, nonce: str, answer: int | str) -> None:
        """Keep the answer to join request ``nonce`` (the roster carries the newest)."""
        # A reason quotes the request (an unknown group lists the groups): cut to what a
        # roster can carry, or building the roster would refuse it.
        self.replies[nonce] = short_reason(answer) if isinstance(answer, str) else answer
        while len(self.replies) > REPLIES_REMEMBERED:
            del self.replies[next(iter(self.replies))]  # the oldest (dicts keep order)

    def publish(self) -> None:
        """Send the roster (after the start only)."""
        if self.start_wall is None:
            return
        current = formation(self.current)
        members = encode_members(current) if current is not None else {}
        if self.suspended:  # absent when there is none, so older readers never see it
            members["suspended"] = sorted(self.suspended)
        self.roster_pub.put(
            encode(
                Roster(
                    version=self.version,
                    effective_tick=self.effective_tick,
                    start_wall=self.start_wall,
                    time_scale=self.s.clock.time_scale,
                    scenario=self.s.text,
                    members=members,
                    replies=dict(list(self.replies.items())[-REPLIES_KEPT:]),
                )
            )
        )
        self.last_roster = time.time()

    # --- inside -----------------------------------------------------------------------------

    def _admit(self, want: dict[str, object], rid: int | None = None) -> JoinPlan | str:
        """The plan that admits a robot asking for ``want`` (as robot ``rid``, a pending
        admission planned in), or why it cannot be admitted."""
        problem, current = join_problem(self.current), formation(self.current)
        if want.get("external") is True and current is not None:
            # A ROS 2 base: the reason that concerns it first (a lockstep run, the clock).
            problem = external_body_problem(current) or problem
        if problem is not None or current is None:  # (never None without a problem)
            return problem or f"robots cannot join {self.current.law} runs"
        if self.stopping:
            return "the run is ending"
        if len(current.ids) >= self.max_robots:
            return f"the run is full: {self.max_robots} robots (gcf-mesh up --max-robots)"
        try:
            asked = parse_want(want)
            if rid is not None:
                asked["robot_id"] = rid
            elif asked.get("robot_id") in self.pending or asked.get("robot_id") in self.suspended:
                # Pending, or planned around while silent (it comes back when heard).
                return f"robot id {asked['robot_id']} is in use"
            plan = plan_join(
                current,
                used_ids=sorted(self.gone_ids | set(self.pending)),
                leader_pose=self.meter.final.get(current.path_leader),
                **asked,  # type: ignore[arg-type]
            )
            # What every node will rebuild from the roster must be what they can rebuild:
            # a plan that would not survive the wire is refused here, not there.
            decode_members(current, encode_members(plan.scenario))
        except ValueError as exc:
            return str(exc)
        return plan

    def _change(self, scenario: RunSpec, at: int | None = None, since: int | None = None) -> int:
        """Make ``scenario`` the membership from a few ticks on (from tick ``at`` if that is
        later); returns that tick. ``since``: the clock tick the change's cause was seen
        (a loss), from which its roster lead counts, though never less than
        ``ROSTER_LEAD_TICKS`` from now."""
        self.current = scenario
        self.version += 1
        lead = roster_lead(self.s)
        soonest = self.tick_now() + lead
        if since is not None:
            soonest = max(self.tick_now() + ROSTER_LEAD_TICKS, since + lead)
        # Never earlier than the last change: changes apply in the order they were made.
        self.effective_tick = max(soonest, self.effective_tick, at or 0)
        self.meter.change(self.effective_tick, scenario)
        self.publish()
        return self.effective_tick

    def _record(self, kind: str, rid: int, tick: int, wall: float, group: str, slot: Any) -> None:
        words = "joined" if kind == "join" else "left"
        self.log.append(f"t {tick * self.s.dt:.2f} s: robot {rid} {words} group {group}")
        current = formation(self.current)
        if self.recorder is not None and current is not None:
            self.recorder.membership(
                kind, rid, tick, self.version, encode_members(current), wall, group, slot
            )
