"""What every node process shares: stopping on signals, an inbox for transport callbacks,
the gate that runs a lockstep tick where its last input arrives, the run's clock, the window
of ticks a node accepts, link emulation on what a node receives, and its counters.

Nothing here imports zenoh: nodes are written against :class:`~gcf_mesh.transport.Transport`.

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
data repeats its last estimate with that estimate's stamp): only its future is bounded.
"""

from __future__ import annotations

import heapq
import itertools
import math
import os
import signal
import sys
import threading
import time
from collections import deque
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from typing import Any, Generic, Protocol, TypeVar

from gcf_mesh.keys import parse_robot_id
from gcf_mesh.membership import decode_members, decode_suspended
from gcf_mesh.messages import LinkReport, Message, Roster, WireError, decode, encode
from gcf_mesh.netem import (
    TICK_EPSILON,
    DelayLine,
    LinkConfig,
    LinkModel,
    LinkStats,
    ReceiverConfig,
    ReceiverQueue,
    link_seed,
)
from gcf_mesh.netem.queue import tie_rank
from gcf_mesh.scenario import NetworkSpec, RunSpec, Scenario
from gcf_mesh.transport.base import Publisher

__all__ = [
    "JITTER_SPAN",
    "LOCKSTEP_AHEAD",
    "MEASURE_LEAD",
    "PARENT_ENV",
    "PROGRESS_EVERY",
    "RETIRED_LINKS",
    "ROSTER_FORGET",
    "ROSTER_LEAD",
    "ROSTER_LEAD_TICKS",
    "ROSTER_PENDING",
    "ROSTER_SLACK",
    "STOP_SIGNALS",
    "WINDOW_MARGIN",
    "Counters",
    "Inbox",
    "LinkIn",
    "LockstepGate",
    "LockstepNode",
    "LostRobots",
    "Receiver",
    "Reporter",
    "RosterFollower",
    "RunClock",
    "StopFlag",
    "Window",
    "die_with_parent",
    "emit",
    "in_window",
    "launched",
    "message_window",
    "roster_lead",
    "worst_delay",
]

M = TypeVar("M", bound=Message)


STOP_SIGNALS = frozenset({signal.SIGTERM, signal.SIGINT})
"""What stops a node. ``gcf-mesh up`` starts its children with these blocked (held pending,
inherited through exec) and :class:`StopFlag` unblocks them once its handlers are in place:
a Ctrl-C or a SIGTERM that comes while a child still imports Python is then neither a
``KeyboardInterrupt`` in its site import (a Python fatal error) nor a death before it wrote
anything, but a stop it acts on once ready."""


class StopFlag:
    """Set by SIGTERM or SIGINT (or by the node itself); loops wait on it instead of sleeping,
    so a signal ends them at once and the node closes its session on the way out.

    A node that ``gcf-mesh up`` started (:func:`launched`) ignores SIGINT: a terminal's
    Ctrl-C reaches the whole process group, and it is the launcher that turns it into a stop
    in order (SIGTERM to the supervisor first, which stops the run and writes its summary and
    recording, then to the nodes, the router last). A Ctrl-C that ended every process at
    once would leave the supervisor without the router or the nodes it reports on."""

    def __init__(self, install: bool = True) -> None:
        self._event = threading.Event()
        self.signalled = False  # stopped by SIGTERM or SIGINT (not by the run's end)
        if install and threading.current_thread() is threading.main_thread():
            signal.signal(signal.SIGTERM, self._on_signal)
            signal.signal(signal.SIGINT, signal.SIG_IGN if launched() else self._on_signal)
            # Now what the launcher held while this process started is delivered (above).
            signal.pthread_sigmask(signal.SIG_UNBLOCK, STOP_SIGNALS)

    def _on_signal(self, signum: int, frame: object) -> None:
        self.signalled = True
        self._event.set()

    def set(self) -> None:
        self._event.set()

    def is_set(self) -> bool:
        return self._event.is_set()

    def wait(self, seconds: float) -> bool:
        """Sleep up to ``seconds``; True if stopping."""
        return self._event.wait(max(0.0, seconds))


@dataclass
class Counters:
    """A node's message and deadline counters (reported to the supervisor)."""

    malformed: int = 0
    ticks: int = 0  # ticks computed (a robot publishes one command and one state per tick)
    missed: int = 0  # ticks that came due and were skipped or finished late
    skipped: int = 0  # ticks that came due while the node was still late: not computed
    out_of_window: int = 0  # messages whose tick or stamp was outside the window (in_window)
    held: int = 0  # plant: physics steps that kept a pose instead of leaving the bounds
    overflow: int = 0  # messages dropped (the oldest) from a full inbox: the node fell behind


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


INBOX_LIMIT = 20_000
"""Decoded messages an inbox holds at most (seconds of a 50-robot run's traffic): a node
whose loop falls behind drops the oldest, counted as ``overflow``, instead of growing."""


class Inbox:
    """Decoded messages from transport callbacks, for the node's main loop.

    The callbacks only decode and append (never block), so a slow main loop cannot freeze
    the session. A malformed payload is dropped and counted, never raised. At most
    ``limit`` messages wait: beyond, the oldest go (a late node wants the newest), counted in
    ``overflow``. What the node pushes itself (liveliness changes) is never dropped.
    """

    def __init__(self, counters: Counters, limit: int = INBOX_LIMIT) -> None:
        self._queue: deque[tuple[str, Any, float]] = deque(maxlen=limit)
        self._own: deque[tuple[str, Any, float]] = deque()  # pushed: few, never dropped
        self._event = threading.Event()
        self._counters = counters
        self._lock = threading.Lock()

    def callback(
        self,
        expected: type[Message] | None = None,
        seen: Callable[[Any, float], None] | None = None,
    ) -> Callable[[str, bytes], None]:
        """A transport callback that decodes payloads (of class ``expected``) into the inbox;
        ``seen(message, arrival wall time)`` is called first, on the transport's thread (it
        must be quick and must not block), for what must be known before the loop gets to
        it (the supervisor's pace)."""

        def on_sample(key: str, payload: bytes) -> None:
            try:
                msg = decode(payload, expected)
            except WireError:
                with self._lock:
                    self._counters.malformed += 1
                return
            wall = time.time()
            if seen is not None:
                seen(msg, wall)
            if len(self._queue) == self._queue.maxlen:
                with self._lock:
                    self._counters.overflow += 1
            self._queue.append((key, msg, wall))
            if not self._event.is_set():  # under a burst, no lock taken for every message
                self._event.set()

        return on_sample

    def count_malformed(self) -> None:
        """Count one malformed message found by the main loop (the callbacks count theirs)."""
        with self._lock:
            self._counters.malformed += 1

    def count_out_of_window(self) -> None:
        """Count one message dropped for its tick or stamp (see :func:`in_window`)."""
        with self._lock:
            self._counters.out_of_window += 1

    def push(self, key: str, item: object) -> None:
        """Queue something other than a decoded message (e.g. a liveliness change)."""
        self._own.append((key, item, time.time()))
        self._event.set()

    def drain(self) -> Iterator[tuple[str, Any, float]]:
        """What was received when called: ``(key, message, wall time of arrival)``, the
        node's own items first. Only that many: under a flood, the loop gets back to its
        clock and its stop flag between drains instead of draining for ever."""
        self._event.clear()
        for queue in (self._own, self._queue):
            for _ in range(len(queue)):
                try:
                    yield queue.popleft()
                except IndexError:  # dropped by overflow meanwhile
                    return

    def wait(self, seconds: float) -> bool:
        """Wait up to ``seconds`` for something new; True if something arrived."""
        return self._event.wait(max(0.0, seconds))


LOCKSTEP_POLL = 0.05
"""s wall between a lockstep gate's checks of its stop flag and its timeout."""


class LockstepNode(Protocol):
    """What a node (plant, robot) gives its :class:`LockstepGate`: its inbox and counters,
    how it receives a message (no clock: lockstep), whether its tick is ready, the tick, and
    what a timeout counts."""

    @property
    def inbox(self) -> Inbox: ...

    @property
    def counters(self) -> Counters: ...

    def _receive(self, key: str, msg: Any, wall: float, clock: RunClock | None) -> None: ...

    def _lockstep_ready(self) -> bool: ...

    def _lockstep_tick(self) -> None: ...

    def _lockstep_timed_out(self) -> None: ...


class LockstepGate:
    """Runs a lockstep node's ticks in the thread that brings the last input a tick needs.

    Waking the node's main thread for every tick (callback, inbox, ``threading.Event``, main
    loop) costs a thread hand-off on the critical path of every tick, in every node: about
    0.1 ms of a robot's pose -> command loop on this machine, when a bare Zenoh ping-pong
    takes 0.2-0.4 ms. So while the gate is open (:meth:`run`), a sample is decoded in the
    transport's callback thread, then received (``receive(key, message, arrival wall
    time)``) and, while ``ready()`` says the node's current tick has everything it needs,
    ticked (``tick()``) there and then, all under one lock: receiving and ticking are
    serialised as they were in one loop, so the outcome depends only on what was received
    before each tick, never on which thread ran it (lockstep stays deterministic).

    Before the gate opens (a node waiting for the start) and after it closes, its callbacks
    queue decoded messages in ``inbox`` as before; opening drains them first, under the
    lock, so nothing is received out of order. The thread in :meth:`run` only watches: it
    ends the run when ``stop`` is set, and when no tick came for ``timeout`` seconds it calls
    ``on_timeout()`` and ticks anyway (a node that went silent must not freeze the others).
    A malformed payload is dropped and counted, never raised; an exception in a tick (a bug,
    a transport that failed) stops the node and is raised again by :meth:`run`, in the
    node's main thread, rather than lost in a transport thread.
    """

    def __init__(
        self,
        inbox: Inbox,
        counters: Counters,
        stop: StopFlag,
        receive: Callable[[str, Any, float], None],
        ready: Callable[[], bool],
        tick: Callable[[], None],
        timeout: float,
        on_timeout: Callable[[], None],
    ) -> None:
        self._inbox, self._counters, self._stop = inbox, counters, stop
        self._receive, self._ready, self._tick = receive, ready, tick
        self._timeout, self._on_timeout = timeout, on_timeout
        self._lock = threading.Lock()
        self._open = False
        self._progress = time.time()  # wall time of the last tick (or of the opening)
        self._error: BaseException | None = None
        self.ticked_in: set[int] = set()  # idents of the threads that ran ticks (for tests)

    @classmethod
    def of(cls, node: LockstepNode, stop: StopFlag, timeout: float) -> LockstepGate:
        """The gate of ``node``, ticking on when no tick came for ``timeout`` s wall."""
        return cls(
            node.inbox,
            node.counters,
            stop,
            lambda key, msg, wall: node._receive(key, msg, wall, None),
            node._lockstep_ready,
            node._lockstep_tick,
            timeout,
            node._lockstep_timed_out,
        )

    def callback(self, expected: type[Message] | None = None) -> Callable[[str, bytes], None]:
        """A transport callback for samples of class ``expected``: queued in the inbox while
        the gate is shut, received and ticked on while it is open."""
        queue = self._inbox.callback(expected)

        def on_sample(key: str, payload: bytes) -> None:
            wall = time.time()  # the arrival: before decoding, as a bare client would see it
            try:
                msg = decode(payload, expected)
            except WireError:
                with self._lock:
                    self._counters.malformed += 1
                return
            with self._lock:
                if not self._open:
                    queue(key, payload)
                    return
                self._guarded(lambda: self._receive(key, msg, wall))

        return on_sample

    def poke(self) -> None:
        """Tick if the node is now ready (something it waits for changed outside a sample,
        e.g. a neighbour's liveliness token vanished)."""
        with self._lock:
            if self._open:
                self._guarded(lambda: None)

    def _guarded(self, receive: Callable[[], None]) -> None:
        """Under the lock: ``receive()``, then every tick that is ready; an exception stops
        the node and is kept for :meth:`run`."""
        try:
            receive()
            self._advance()
        except BaseException as exc:  # raised again in the main thread, by run()
            if self._error is None:
                self._error = exc
            self._open = False
            self._stop.set()

    def _advance(self) -> None:
        while self._open and not self._stop.is_set() and self._ready():
            self._run_tick()

    def _run_tick(self) -> None:
        self.ticked_in.add(threading.get_ident())
        self._tick()
        self._progress = time.time()

    def run(self, first: Callable[[], None] | None = None) -> None:
        """Open the gate (after ``first()``, e.g. publishing the first poses, and what
        queued so far), tick until ``stop`` is set, then shut it; raises what a tick raised."""
        with self._lock:
            self._progress = time.time()
            self._open = True
            self._guarded(lambda: self._open_with(first))
        try:
            while not self._stop.wait(LOCKSTEP_POLL):
                with self._lock:
                    if not self._open:
                        break
                    if time.time() - self._progress > self._timeout:
                        self._guarded(self._timed_out)
                    else:
                        self._guarded(lambda: None)  # e.g. a lost token not poked
        finally:
            with self._lock:
                self._open = False
        if self._error is not None:
            raise self._error

    def _open_with(self, first: Callable[[], None] | None) -> None:
        if first is not None:
            first()
        for key, msg, wall in self._inbox.drain():
            self._receive(key, msg, wall)

    def _timed_out(self) -> None:
        if not self._stop.is_set():
            self._on_timeout()
            self._run_tick()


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


T = TypeVar("T")


@dataclass
class LinkIn(Generic[T]):
    """Emulation of one incoming link, applied where the message is received.

    Realtime runs queue a delivered item until ``arrival + delay`` in simulation time.
    Lockstep runs work in ticks: an item sent at tick ``k`` becomes usable at tick
    ``k + max(min_ticks, ceil(delay / dt))``, so the outcome depends only on the seed, the
    link and the tick, never on wall-clock timing.
    """

    name: str
    model: LinkModel
    dt: float
    line: DelayLine[T] = field(default_factory=DelayLine)

    @classmethod
    def create(cls, name: str, config: LinkConfig, seed: int, dt: float) -> LinkIn[T]:
        return cls(name, LinkModel(config, seed, name), dt)

    def offer_at_time(self, item: T, arrival: float) -> bool:
        """Realtime: True if delivered (queued for ``arrival + delay``), False if dropped."""
        decision = self.model.decide()
        if decision.delivered:
            self.line.push(item, arrival + decision.delay)
        return decision.delivered

    def offer_at_tick(self, item: T, tick: int, min_ticks: int) -> bool:
        """Lockstep: True if delivered (queued for a later tick), False if dropped."""
        decision = self.model.decide()
        if decision.delivered:
            # Round the delay to whole ticks; the tiny epsilon keeps an exact multiple of dt
            # from rounding up through float noise (the simulator rounds with the same).
            lag = max(min_ticks, math.ceil(decision.delay / self.dt - TICK_EPSILON))
            self.line.push(item, float(tick + lag))
        return decision.delivered

    def due(self, now: float) -> list[T]:
        """Items due at ``now`` (simulation seconds, or the tick number in lockstep)."""
        return self.line.pop_due(now)


class Receiver(Generic[T]):
    """A robot's receive capacity (:class:`~gcf_mesh.netem.ReceiverQueue`) over its incoming
    robot -> robot links: what a link delivers waits here until the queue has served it.

    Each delivered message reaches the receiver at ``a = sent + delay`` (simulation seconds;
    in lockstep ``sent = tick * dt``) and is served in order:

    * **realtime**: by ``(a, sender id, arrival order)``; at ``now`` everything with
      ``a <= now`` is served (a message that arrives later reaches the receiver later still),
      and a served message is due at ``a + wait``.
    * **lockstep**: by ``(u, a, rank, sender id, tick)``, ``u`` the tick the link alone would
      make it usable (:meth:`LinkIn.offer_at_tick`'s rule), ``rank`` a seeded hash of the
      link and the tick (:func:`~gcf_mesh.netem.queue.tie_rank`: states that arrive at
      once, as over ideal links, in an order that changes every tick, not always the same
      senders first); at tick ``k`` everything with
      ``u <= k`` is served, all of it sent at ticks before ``k`` and so received whatever
      the timing. A served message is usable at ``tick + max(min_ticks, ceil((delay + wait)
      / dt))``, never before ``u``, so nothing still unserved can be usable yet. Ordering by
      ``u`` first departs from arrival order only for messages within ``TICK_EPSILON``
      ticks of a tick boundary. The simulator serves in the same order
      (:func:`gcf_mesh.laws.gcf.simulate._link_schedules`).

    Counted per link: ``queued`` (delayed by the queue), ``queue_dropped`` (dropped by a
    full one).
    """

    def __init__(self, config: ReceiverConfig, dt: float) -> None:
        self.queue = ReceiverQueue(config)
        self.dt = dt
        # (order key..., push count, item, link, sent tick, delay, min_ticks)
        self._pending: list[tuple[Any, ...]] = []
        self._count = itertools.count()
        self._keys: dict[str, int] = {}  # each link's link_seed, for tie_rank

    def offer_at_time(self, link: LinkIn[T], sender: int, item: T, arrival: float) -> bool:
        """Realtime: True if the link delivered (the item now waits to be served)."""
        decision = link.model.decide()
        if decision.delivered:
            heapq.heappush(
                self._pending,
                (arrival + decision.delay, sender, next(self._count), item, link, 0, 0.0, 0),
            )
        return decision.delivered

    def offer_at_tick(
        self, link: LinkIn[T], sender: int, item: T, tick: int, min_ticks: int
    ) -> bool:
        """Lockstep: True if the link delivered (the item now waits to be served)."""
        decision = link.model.decide()
        if decision.delivered:
            delay = decision.delay
            usable = tick + max(min_ticks, math.ceil(delay / self.dt - TICK_EPSILON))
            key = self._keys.get(link.name)
            if key is None:
                key = self._keys[link.name] = link_seed(link.model.seed, link.name)
            heapq.heappush(
                self._pending,
                (
                    usable,
                    tick * self.dt + delay,
                    tie_rank(key, tick),
                    sender,
                    tick,
                    next(self._count),
                    item,
                    link,
                    delay,
                    min_ticks,
                ),
            )
        return decision.delivered

    def serve(self, now: float, lockstep: bool) -> None:
        """Serve what has reached the receiver by ``now`` (simulation seconds; in lockstep
        the tick): each served item goes into its link's delay line, due when it is
        delivered."""
        pending, queue = self._pending, self.queue
        while pending and pending[0][0] <= now:
            entry = heapq.heappop(pending)
            if lockstep:
                _, arrival, _, _, tick, _, item, link, delay, min_ticks = entry
            else:
                arrival, _, _, item, link, *_ = entry
            wait = queue.offer(arrival)
            stats = link.model.stats
            if wait is None:
                stats.queue_dropped += 1
                continue
            if wait > 0.0:
                stats.queued += 1
            if lockstep:
                lag = max(min_ticks, math.ceil((delay + wait) / self.dt - TICK_EPSILON))
                link.line.push(item, float(tick + lag))
            else:
                link.line.push(item, arrival + wait)

    def __len__(self) -> int:
        return len(self._pending)


RETIRED_LINKS = 256
"""Links of robots that left whose statistics a node keeps reporting (the newest); older
ones are forgotten, so robots coming and going cannot grow a node's memory or reports."""


class Reporter:
    """Publishes a node's statistics (:class:`LinkReport`) at most once per ``period`` [s
    wall], and its last one (``final``) on the way out.

    A link of a robot that left is :meth:`retire`-d: its statistics stay in the reports (at
    most :data:`RETIRED_LINKS` of them), and carry on if a link of that name is added again.
    """

    def __init__(
        self,
        publisher: Publisher,
        node: str,
        links: Sequence[LinkIn[Any]],
        counters: Counters,
        period: float = 1.0,
    ) -> None:
        self._pub, self._node = publisher, node
        self._links: dict[str, LinkIn[Any]] = {}
        self._retired: dict[str, LinkStats] = {}
        self._counters, self._period, self._last = counters, period, 0.0
        for link in links:
            self.add(link)

    def add(self, link: LinkIn[Any]) -> None:
        """Report ``link`` too (a link to a robot that joined)."""
        old = self._retired.pop(link.name, None)
        if old is not None:
            link.model.stats.merge(old)
        self._links[link.name] = link

    def retire(self, link: LinkIn[Any]) -> None:
        """Stop holding ``link`` (its robot left); its statistics stay reported."""
        if self._links.get(link.name) is link:
            del self._links[link.name]
            self._retired.pop(link.name, None)
            self._retired[link.name] = link.model.stats
            while len(self._retired) > RETIRED_LINKS:
                del self._retired[next(iter(self._retired))]  # the oldest (dicts keep order)

    @property
    def links(self) -> dict[str, LinkIn[Any]]:
        """The links reported live, by name."""
        return dict(self._links)

    def report(self, final: bool = False) -> LinkReport:
        c = self._counters
        links = {name: stats.as_dict() for name, stats in self._retired.items()}
        links.update((name, ln.model.stats.as_dict()) for name, ln in self._links.items())
        return LinkReport(
            node=self._node,
            wall=time.time(),
            links=links,
            malformed=c.malformed,
            ticks=c.ticks,
            skipped=c.skipped,
            missed=c.missed,
            out_of_window=c.out_of_window,
            overflow=c.overflow,
            final=final,
        )

    def tick(self) -> None:
        """Report, if ``period`` has passed since the last report."""
        if time.time() - self._last >= self._period:
            self._pub.put(encode(self.report()))
            self._last = time.time()

    def last(self) -> None:
        """Send the node's last report (``final``), as it stops."""
        self._pub.put(encode(self.report(final=True)))
        self._last = time.time()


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


PARENT_ENV = "GCF_MESH_PARENT_PID"
"""Set by the launcher to its pid; a node started with it dies with the launcher."""


def launched() -> bool:
    """Whether ``gcf-mesh up`` started this process (it sets :data:`PARENT_ENV`)."""
    return bool(os.environ.get(PARENT_ENV))


def die_with_parent() -> None:
    """If started by ``gcf-mesh up``, get SIGTERM when the launcher dies (Linux
    ``PR_SET_PDEATHSIG``), and exit now if it already has. A no-op elsewhere."""
    parent = os.environ.get(PARENT_ENV)
    if not parent:
        return
    try:
        import ctypes

        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        return
    if os.getppid() != int(parent):
        raise SystemExit(0)


def emit(line: str) -> None:
    """One line to stdout, flushed (the launcher reads the supervisor's stdout)."""
    sys.stdout.write(line + "\n")
    sys.stdout.flush()
