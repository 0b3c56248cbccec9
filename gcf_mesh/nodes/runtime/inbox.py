"""The inbox a node's transport callbacks fill and its main loop drains, and the
counters a node reports.
"""

from __future__ import annotations

import threading
import time
from collections import deque
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import Any, TypeVar

from gcf_mesh.messages import Message, WireError, decode

M = TypeVar("M", bound=Message)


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
