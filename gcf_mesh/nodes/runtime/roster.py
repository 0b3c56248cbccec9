"""Following the run's roster: who is a member from which tick, and which robots'
tokens are gone.
"""

from __future__ import annotations

import math
import time

from gcf_mesh.keys import parse_robot_id
from gcf_mesh.membership import decode_members, decode_suspended
from gcf_mesh.messages import Roster
from gcf_mesh.nodes.runtime.clock import (
    ROSTER_FORGET,
    ROSTER_PENDING,
    ROSTER_SLACK,
    message_window,
    roster_lead,
)
from gcf_mesh.nodes.runtime.inbox import Counters
from gcf_mesh.scenario import Scenario


class LostRobots(set[int]):
    """Ids of robots whose liveliness token vanished (and did not come back).

    Nodes track "lost" rather than "alive": a token not seen yet (liveliness is still
    propagating at start-up) must not look like a robot that is gone. :meth:`on_liveliness`
    is the transport callback.
    """

    def on_liveliness(self, key: str, alive: bool) -> None:
        rid = parse_robot_id(key)
        if rid is not None:
            (self.discard if alive else self.add)(rid)


class RosterFollower:
    """Follows the supervisor's :class:`~gcf_mesh.messages.Roster`: keeps the newest
    membership and hands it out once its effective tick comes.

    ``offer`` a roster as it arrives; ``due(tick)`` returns the scenario to switch to at
    ``tick`` (the newest of those whose tick has come, once), else None (``due_changes``:
    each of them with its tick and version, for ``gcf-mesh view``'s meter). Rosters wait in
    version order, so a change that follows another before the first applied takes effect
    after it, as at the supervisor. A roster that does not decode counts as malformed.

    Rules against a roster that would lock the real supervisor's out (one with an absurd
    version or effective tick):

    * **Effective tick**: one more than ``roster_lead + ROSTER_SLACK`` (as ticks) plus the
      message window's ``ahead`` beyond the node's own tick is dropped and counted
      (``out_of_window``): the supervisor never schedules a change further ahead. Past
      ticks are fine (the supervisor re-sends its current roster every second).
    * **Version**: a newer version wins, as before; but a version is believed only while it
      is re-sent. If the version this node holds has not arrived again for
      ``ROSTER_FORGET`` seconds while a lower one arrives, the held one was not the
      supervisor's (it re-sends its current roster every second): it is forgotten, with
      every change it brought that is still waiting, and the lower one is taken.
    * A change that is not later than one still waiting supersedes it, and at most
      ``ROSTER_PENDING`` changes wait, so a flood of rosters holds bounded memory.
    """

    def __init__(self, base: Scenario, counters: Counters, version: int = 0) -> None:
        self.base, self._counters = base, counters
        self.version = version
        self._seen = time.time()  # wall time the held version last arrived
        self._pending: list[tuple[int, int, Scenario]] = []  # (tick, version, scenario)
        # The newest roster's robots planned around while silent (they stay, see robot.py).
        self.suspended: frozenset[int] = frozenset()
        window = message_window(base)
        self.ahead = (
            roster_lead(base)
            + math.ceil(ROSTER_SLACK * base.clock.time_scale / base.dt)
            + window.ahead
        )

    def start_at(self, version: int, wall: float | None = None) -> None:
        """Hold ``version`` as seen at ``wall`` (a robot that joined with that roster)."""
        self.version = version
        self._seen = time.time() if wall is None else wall

    def offer(self, msg: Roster, now_tick: int | None = None, wall: float | None = None) -> None:
        """Take ``msg`` (arrived at ``wall`` [s], the node at ``now_tick``; None: the clock
        is not known yet, its tick is not checked)."""
        wall = time.time() if wall is None else wall
        if now_tick is not None and msg.effective_tick > now_tick + self.ahead:
            self._counters.out_of_window += 1
            return
        if not msg.members:
            return
        if msg.version == self.version:
            self._seen = wall
            return
        if msg.version < self.version and wall - self._seen <= ROSTER_FORGET:
            return
        try:
            scenario = decode_members(self.base, msg.members)
            suspended = decode_suspended(msg.members)
        except ValueError:
            self._counters.malformed += 1
            return
        if msg.version < self.version:
            # The held version was not re-sent: forget it and whatever it queued.
            self._pending = [p for p in self._pending if p[1] < msg.version]
        self.version, self._seen = msg.version, wall
        self.suspended = suspended
        self._pending = [p for p in self._pending if p[0] < msg.effective_tick]
        self._pending.append((msg.effective_tick, msg.version, scenario))
        del self._pending[:-ROSTER_PENDING]

    def expects(self, robot_id: int) -> bool:
        """Whether a change still waiting has ``robot_id`` among its members."""
        return any(robot_id in s.ids for _, _, s in self._pending)

    def due(self, tick: int) -> Scenario | None:
        ready = self.due_changes(tick)
        return ready[-1][2] if ready else None

    def due_changes(self, tick: int) -> list[tuple[int, int, Scenario]]:
        """Every change whose tick has come by ``tick``, once, in tick order, as
        ``(effective tick, version, scenario)``: for a meter, which applies each at its own
        tick however late it asks (a node that asks every tick needs only :meth:`due`)."""
        ready = [p for p in self._pending if p[0] <= tick]
        if ready:
            self._pending = [p for p in self._pending if p[0] > tick]
        return ready
