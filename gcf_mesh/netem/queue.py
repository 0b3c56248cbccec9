"""A receiver's message load: a radio that takes in at most ``capacity`` messages per second.

The messages that reach a receiver over all its incoming robot -> robot links (after each
link's own latency and loss) are served first come, first served: the receiver delivers at
most one message every ``1 / capacity`` seconds. A message that reaches it while it is
busy (within ``1 / capacity`` of the previous delivery, or behind others waiting) waits in
its queue, its delay growing by the wait; one that reaches it with ``queue`` messages
already waiting is dropped. A message that finds the receiver idle is delivered at once, so
a load that never bunches up changes nothing.

:class:`ReceiverQueue` is that server, online: :meth:`ReceiverQueue.offer` takes arrivals
in the order they are served and returns each one's wait (or None: dropped). The runtime's
robots feed it as messages come (:class:`gcf_mesh.nodes.runtime.Receiver`); the in-process
simulator feeds it every arrival of a run in the same order up front
(:func:`queue_waits`), so the two agree message for message.

Pure: no clock, no I/O; times are whatever clock the caller uses, in seconds.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Iterable
from dataclasses import dataclass

__all__ = [
    "MAX_CAPACITY",
    "MAX_QUEUE",
    "ReceiverConfig",
    "ReceiverQueue",
    "queue_waits",
    "tie_rank",
]

MAX_CAPACITY = 1e9
"""messages/s: the largest receive capacity a scenario may give (far above any radio)."""

MAX_QUEUE = 1_000_000
"""messages: the longest receive queue a scenario may give."""


@dataclass(frozen=True, slots=True)
class ReceiverConfig:
    """A robot's receive capacity.

    Parameters
    ----------
    capacity : float
        Messages per second the receiver takes in, over all its incoming robot -> robot
        links; finite, > 0.
    queue : int
        Messages that may wait for the receiver; an integer >= 0 (0: a message that finds
        it busy is dropped).
    """

    capacity: float
    queue: int

    def __post_init__(self) -> None:
        if not (math.isfinite(self.capacity) and self.capacity > 0.0):
            raise ValueError(
                f"capacity must be a finite number of messages/s > 0, got {self.capacity!r}"
            )
        if type(self.queue) is not int or self.queue < 0:
            raise ValueError(f"queue must be an integer >= 0, got {self.queue!r}")


class ReceiverQueue:
    """First-come first-served receiver of ``config.capacity`` messages/s with room for
    ``config.queue`` waiting messages.

    :meth:`offer` the arrivals in the order they are served (by arrival time; the caller
    breaks ties). A message arriving at ``a`` is delivered at ``max(a, previous delivery +
    1 / capacity)``; it is dropped instead if ``queue`` messages that arrived before it are
    still waiting at ``a`` (their delivery later than ``a``).
    """

    __slots__ = ("_gap", "_next_free", "_queue", "_waiting")

    def __init__(self, config: ReceiverConfig) -> None:
        self._gap = 1.0 / config.capacity
        self._queue = config.queue
        self._next_free = -math.inf  # the earliest time of the next delivery [s]
        self._waiting: deque[float] = deque()  # delivery times of waiting messages, rising

    def offer(self, arrival: float) -> float | None:
        """Serve one message that reaches the receiver at ``arrival`` [s].

        Returns
        -------
        float or None
            Its wait [s], >= 0 (exactly 0.0 when it found the receiver idle), or None if
            the queue was full and it was dropped.
        """
        waiting = self._waiting
        while waiting and waiting[0] <= arrival:
            waiting.popleft()
        if len(waiting) >= self._queue and self._next_free > arrival:
            return None
        start = max(arrival, self._next_free)
        self._next_free = start + self._gap
        if start > arrival:
            waiting.append(start)
            return start - arrival
        return 0.0


_MASK = (1 << 64) - 1
_GOLDEN = 0x9E3779B97F4A7C15


def tie_rank(key: int, n: int) -> int:
    """Where message ``n`` of a link stands among messages that reach its receiver at the
    same instant: a 64-bit hash (SplitMix64) of the link's ``key``
    (:func:`~gcf_mesh.netem.link.link_seed` of the run seed and the link's name) and ``n``.

    In lockstep every robot sends at the same instants, so over ideal links a receiver's
    states of a tick all arrive at once; which one its radio takes first is arbitrary, and
    ranking them by sender would drop the same senders every tick (the highest ids, never
    the path leader's). This ranks them in a seeded order that changes from tick to tick.
    The simulator computes the same ranks on arrays (a unit test holds them equal).
    """
    z = (key + (n + 1) * _GOLDEN) & _MASK
    z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & _MASK
    z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & _MASK
    return z ^ (z >> 31)


def queue_waits(config: ReceiverConfig, arrivals: Iterable[float]) -> list[float | None]:
    """Every message's wait [s] (None: dropped) when ``arrivals`` [s], in the order they
    are served, reach one receiver: :meth:`ReceiverQueue.offer` of each in turn."""
    server = ReceiverQueue(config)
    return [server.offer(a) for a in arrivals]
