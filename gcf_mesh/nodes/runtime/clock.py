"""The run's clock, and the window of ticks a node accepts.

**Windows** (:func:`in_window`, :func:`message_window`). A pose, command or state carries
the tick it belongs to, and receivers keep the newest; without a bound one message with a
far-future tick would win forever. So every receiver drops, and counts
(``out_of_window``), a message whose tick or stamp is outside a window around its own clock
(realtime: the run's clock at the message's arrival; lockstep: the tick the node is at),
before it reaches the link emulation (a forgery must not shift a link's seeded random
stream or its statistics):

* **behind**: ``ceil((max_age + worst link delay) / dt) + WINDOW_MARGIN`` ticks. Nothing is
  used once older than ``max_age`` (states go stale, poses and commands brake), so what is
  dropped here would never have been used; the emulated delay is added after this check,
  but is allowed for anyway, so that the same window also fits a receiver that checks
  after its delay line.
* **ahead**, realtime: ``ceil(max_age / dt) + WINDOW_MARGIN`` ticks. On one host a sender's
  tick is never ahead of the receiver's clock at arrival (it is computed at or after its
  start); across hosts the clocks may differ. Robots warn when theirs and the plant's
  differ by more than ``max_age / 2``, so two hosts the warning does not fire for are at most
  ``max_age`` apart, and data from a clock further ahead is as unusable as data ``max_age``
  old.
* **ahead**, lockstep: ``LOCKSTEP_AHEAD`` (1) tick: a robot computes tick ``k`` only after
  the plant's pose ``k``, and the plant integrates tick ``k`` only after every robot's
  command ``k``, so no two nodes are more than one tick apart.

Stamps are held to the same window in seconds (``ticks * dt``, give or take half a tick
of rounding), except that a state's stamp may be arbitrarily old (a robot without fresh
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

from gcf_mesh.scenario import NetworkSpec, RunSpec


@dataclass
class RunClock:
    """Simulation time of a realtime run: ``(wall - start_wall) * time_scale`` [s]."""

    start_wall: float
    time_scale: float

    def now(self) -> float:
        return (time.time() - self.start_wall) * self.time_scale

    def at(self, wall: float) -> float:
        """Simulation time [s] at wall time ``wall`` [s] (e.g. a message's arrival)."""
        return (wall - self.start_wall) * self.time_scale

    def wall_at(self, t: float) -> float:
        return self.start_wall + t / self.time_scale


# --- Windows ---------------------------------------------------------------------------------

WINDOW_MARGIN = 2
"""ticks added to every window: a message's arrival is rounded down to the receiver's tick,
and a sender computes a tick for a while after it begins."""

LOCKSTEP_AHEAD = 1
"""ticks a lockstep message may be ahead of its receiver (see the module docstring)."""

MEASURE_LEAD = 40
"""ticks a lockstep plant may be ahead of the supervisor's measurement (its
:class:`~gcf_mesh.messages.Progress`): lockstep runs as fast as the CPU allows, and the
supervisor, the instrument, yields the CPU to the loop it measures (``gcf-mesh up`` starts it
at :data:`~gcf_mesh.launch.SUPERVISOR_LOCKSTEP_NICE`), so without a bound the plant would run
on past the run's end and the supervisor's inbox would fill. At most this many ticks of
messages wait for the supervisor (12,000 at 100 robots, below :data:`INBOX_LIMIT`)."""

PROGRESS_EVERY = 10
"""ticks measured between two :class:`~gcf_mesh.messages.Progress` messages of a lockstep
supervisor (well inside :data:`MEASURE_LEAD`, so the plant rarely waits for one)."""

JITTER_SPAN = 4.0
"""A link's worst delay counts ``latency + JITTER_SPAN * jitter`` for normal jitter (its
standard deviation; ``jitter`` is the half-width of uniform jitter)."""


def in_window(tick: int, now_tick: int, behind: int, ahead: int) -> bool:
    """Whether ``tick`` is within ``[now_tick - behind, now_tick + ahead]`` (all in control
    ticks): the one rule every node applies to the ticks and stamps it receives."""
    return now_tick - behind <= tick <= now_tick + ahead


def worst_delay(network: NetworkSpec) -> float:
    """The longest delay [s] any link of ``network`` emulates (its default or an override),
    counting ``JITTER_SPAN`` standard deviations of normal jitter."""
    configs = [network.default, *network.overrides.values()]
    return max(
        c.latency + (JITTER_SPAN if c.jitter_dist == "normal" else 1.0) * c.jitter for c in configs
    )


@dataclass(frozen=True)
class Window:
    """How far [ticks] a received message may be behind and ahead of the receiver's tick;
    ``dt`` [s] converts stamps."""

    behind: int
    ahead: int
    dt: float

    def tick(self, tick: int, now_tick: int) -> bool:
        """Whether a message of ``tick`` is in the window at the receiver's ``now_tick``."""
        return in_window(tick, now_tick, self.behind, self.ahead)

    def stamp(self, stamp: float, now: float, oldest: bool = True) -> bool:
        """Whether a stamp [s] is in the window at the receiver's simulation time ``now``
        [s], give or take half a tick (stamps are ``tick * dt`` in floating point);
        ``oldest=False`` bounds only the future (a state's stamp may be old)."""
        if stamp > now + (self.ahead + 0.5) * self.dt:
            return False
        return not oldest or stamp >= now - (self.behind + 0.5) * self.dt


def message_window(spec: RunSpec) -> Window:
    """The window a node of ``spec``'s run holds poses, commands and states to (see the
    module docstring for why these sizes)."""
    dt = spec.dt
    behind = math.ceil((spec.max_age + worst_delay(spec.network)) / dt) + WINDOW_MARGIN
    if spec.clock.mode == "lockstep":
        return Window(behind, LOCKSTEP_AHEAD, dt)
    return Window(behind, math.ceil(spec.max_age / dt) + WINDOW_MARGIN, dt)


ROSTER_LEAD_TICKS = 10
"""ticks: a membership change applies at least this many ticks after it is decided ..."""

ROSTER_LEAD = 0.5
"""s wall: ... and at least this long (the supervisor's ``JOIN_LEAD``)."""

ROSTER_SLACK = 2.0
"""s wall a roster's effective tick may be further ahead than its lead (the supervisor's own
clock may run ahead of the run's by its message window, changes queue behind each other)."""

ROSTER_FORGET = 3.5
"""s wall: a roster version not re-sent for this long (the supervisor re-sends its current
one every second) gives way to a lower version that keeps arriving."""

ROSTER_PENDING = 16
"""Most membership changes a node holds waiting for their tick (each is a whole scenario)."""


def roster_lead(spec: RunSpec) -> int:
    """Ticks between deciding a membership change and applying it:
    ``max(ROSTER_LEAD_TICKS, ceil(ROSTER_LEAD * time_scale / dt))``."""
    return max(ROSTER_LEAD_TICKS, math.ceil(ROSTER_LEAD * spec.clock.time_scale / spec.dt))
