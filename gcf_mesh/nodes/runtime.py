"""What every node process shares: stopping on signals, an inbox for transport callbacks,
the run's clock, link emulation on what a node receives, and its counters.

Nothing here imports zenoh: nodes are written against :class:`~gcf_mesh.transport.Transport`.
"""

from __future__ import annotations

import math
import signal
import sys
import threading
import time
from collections import deque
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from typing import Any, Generic, TypeVar

from gcf_mesh.keys import parse_robot_id
from gcf_mesh.membership import decode_members
from gcf_mesh.messages import LinkReport, Message, Roster, WireError, decode, encode
from gcf_mesh.netem import DelayLine, LinkConfig, LinkModel
from gcf_mesh.scenario import Scenario
from gcf_mesh.transport.base import Publisher

__all__ = [
    "PARENT_ENV",
    "Counters",
    "Inbox",
    "LinkIn",
    "LostRobots",
    "Reporter",
    "RunClock",
    "StopFlag",
    "die_with_parent",
    "emit",
]

M = TypeVar("M", bound=Message)


class StopFlag:
    """Set by SIGTERM or SIGINT (or by the node itself); loops wait on it instead of sleeping,
    so a signal ends them at once and the node closes its session on the way out."""

    def __init__(self, install: bool = True) -> None:
        self._event = threading.Event()
        self.signalled = False  # stopped by SIGTERM or SIGINT (not by the run's end)
        if install and threading.current_thread() is threading.main_thread():
            for sig in (signal.SIGTERM, signal.SIGINT):
                signal.signal(sig, self._on_signal)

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


class Inbox:
    """Decoded messages from transport callbacks, for the node's main loop.

    The callbacks only decode and append (never block), so a slow main loop cannot freeze
    the session. A malformed payload is dropped and counted, never raised.
    """

    def __init__(self, counters: Counters) -> None:
        self._queue: deque[tuple[str, Any, float]] = deque()
        self._event = threading.Event()
        self._counters = counters
        self._lock = threading.Lock()

    def callback(self, expected: type[Message] | None = None) -> Callable[[str, bytes], None]:
        """A transport callback that decodes payloads (of class ``expected``) into the inbox."""

        def on_sample(key: str, payload: bytes) -> None:
            try:
                msg = decode(payload, expected)
            except WireError:
                with self._lock:
                    self._counters.malformed += 1
                return
            self._queue.append((key, msg, time.time()))
            self._event.set()

        return on_sample

    def count_malformed(self) -> None:
        """Count one malformed message found by the main loop (the callbacks count theirs)."""
        with self._lock:
            self._counters.malformed += 1

    def push(self, key: str, item: object) -> None:
        """Queue something other than a decoded message (e.g. a liveliness change)."""
        self._queue.append((key, item, time.time()))
        self._event.set()

    def drain(self) -> Iterator[tuple[str, Any, float]]:
        """Everything received so far: ``(key, message, wall time of arrival)``."""
        self._event.clear()
        while self._queue:
            yield self._queue.popleft()

    def wait(self, seconds: float) -> bool:
        """Wait up to ``seconds`` for something new; True if something arrived."""
        return self._event.wait(max(0.0, seconds))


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
            # from rounding up through float noise.
            lag = max(min_ticks, math.ceil(decision.delay / self.dt - 1e-9))
            self.line.push(item, float(tick + lag))
        return decision.delivered

    def due(self, now: float) -> list[T]:
        """Items due at ``now`` (simulation seconds, or the tick number in lockstep)."""
        return self.line.pop_due(now)


class Reporter:
    """Publishes a node's statistics (:class:`LinkReport`) at most once per ``period`` [s
    wall], and whenever forced (on the way out)."""

    def __init__(
        self,
        publisher: Publisher,
        node: str,
        links: Sequence[LinkIn[Any]],
        counters: Counters,
        period: float = 1.0,
    ) -> None:
        self._pub, self._node, self._links = publisher, node, list(links)
        self._counters, self._period, self._last = counters, period, 0.0

    def add(self, link: LinkIn[Any]) -> None:
        """Report ``link`` too (a link to a robot that joined)."""
        self._links.append(link)

    def report(self) -> LinkReport:
        c = self._counters
        return LinkReport(
            node=self._node,
            wall=time.time(),
            links={ln.name: ln.model.stats.as_dict() for ln in self._links},
            malformed=c.malformed,
            ticks=c.ticks,
            skipped=c.skipped,
            missed=c.missed,
        )

    def tick(self, force: bool = False) -> None:
        if force or time.time() - self._last >= self._period:
            self._pub.put(encode(self.report()))
            self._last = time.time()


class RosterFollower:
    """Follows the supervisor's :class:`~gcf_mesh.messages.Roster`: keeps the newest
    membership and hands it out once its effective tick comes.

    ``offer`` a roster as it arrives; ``due(tick)`` returns the scenario to switch to at
    ``tick`` (the newest of those whose tick has come, once), else None. Rosters wait in
    version order, so a change that follows another before the first applied takes effect
    after it, as at the supervisor. A roster that does not decode counts as malformed.
    """

    def __init__(self, base: Scenario, counters: Counters) -> None:
        self.base, self._counters = base, counters
        self.version = 0
        self._pending: list[tuple[int, Scenario]] = []

    def offer(self, msg: Roster) -> None:
        if msg.version <= self.version or not msg.members:
            return
        try:
            scenario = decode_members(self.base, msg.members)
        except ValueError:
            self._counters.malformed += 1
            return
        self.version = msg.version
        self._pending.append((msg.effective_tick, scenario))

    def due(self, tick: int) -> Scenario | None:
        ready = [s for at, s in self._pending if at <= tick]
        if not ready:
            return None
        self._pending = [(at, s) for at, s in self._pending if at > tick]
        return ready[-1]


PARENT_ENV = "GCF_MESH_PARENT_PID"
"""Set by the launcher to its pid; a node started with it dies with the launcher."""


def die_with_parent() -> None:
    """If started by ``gcf-mesh up``, get SIGTERM when the launcher dies (Linux
    ``PR_SET_PDEATHSIG``), and exit now if it already has. A no-op elsewhere."""
    import os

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
