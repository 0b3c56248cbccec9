"""Link emulation on what a node receives (its links in, its receiver queue) and the
reports of what they did.
"""

from __future__ import annotations

import heapq
import itertools
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, Generic, TypeVar

from gcf_mesh.messages import LinkReport, encode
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
from gcf_mesh.nodes.runtime.inbox import Counters
from gcf_mesh.transport.base import Publisher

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
