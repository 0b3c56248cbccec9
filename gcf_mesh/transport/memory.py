"""An in-memory transport for unit tests (and for a supervisor stopped before it connected,
whose run never started: see its main): synchronous delivery on one shared bus, or (with
``MemoryBus(threaded=True)``) delivery in order on one thread of the bus's own, as Zenoh
delivers: for nodes that publish from their callbacks (a lockstep node ticks where its last
input arrives), which with synchronous delivery would run each other's callbacks inside
their own, under their own locks."""

from __future__ import annotations

import queue
import threading
import traceback
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from gcf_mesh.transport.base import LivelinessCallback, SampleCallback, TransportError

__all__ = ["MemoryBus", "MemoryTransport", "key_matches"]


def key_matches(expr: str, key: str) -> bool:
    """Zenoh key-expression matching for ``*`` (one chunk) and ``**`` (any chunks)."""
    return _match(expr.split("/"), key.split("/"))


def _match(pat: list[str], parts: list[str]) -> bool:
    if not pat:
        return not parts
    if pat[0] == "**":
        return any(_match(pat[1:], parts[i:]) for i in range(len(parts) + 1))
    if not parts:
        return False
    return (pat[0] == "*" or pat[0] == parts[0]) and _match(pat[1:], parts[1:])


@dataclass
class MemoryBus:
    """Everything the in-memory transports attached to it share."""

    subscribers: list[tuple[str, SampleCallback]] = field(default_factory=list)
    watchers: list[tuple[str, LivelinessCallback]] = field(default_factory=list)
    tokens: list[str] = field(default_factory=list)
    lock: threading.RLock = field(default_factory=threading.RLock)
    threaded: bool = False  # deliver on the bus's thread (see the module), not in put
    _queue: queue.SimpleQueue[tuple[Callable[..., Any], tuple[Any, ...]] | None] = field(
        default_factory=queue.SimpleQueue
    )
    _thread: threading.Thread | None = None

    def deliver(self, callback: Callable[..., Any], *args: Any) -> None:
        """Call ``callback(*args)``: now, or in order on the bus's thread if threaded."""
        if not self.threaded:
            callback(*args)
            return
        with self.lock:
            if self._thread is None:
                self._thread = threading.Thread(target=self._run, daemon=True)
                self._thread.start()
        self._queue.put((callback, args))

    def _run(self) -> None:
        while (item := self._queue.get()) is not None:
            callback, args = item
            try:
                callback(*args)
            except Exception:  # as a Zenoh callback thread would: reported, delivery goes on
                traceback.print_exc()

    def stop(self) -> None:
        """End the bus's delivery thread (threaded), after what is queued; idempotent."""
        with self.lock:
            thread, self._thread = self._thread, None
        if thread is not None:
            self._queue.put(None)
            thread.join(10.0)


class _MemoryPublisher:
    def __init__(self, transport: MemoryTransport, key: str) -> None:
        self._transport, self._key = transport, key
        self._closed = False

    def put(self, payload: bytes) -> None:
        if self._closed:
            raise TransportError("put on a closed publisher")
        self._transport.put(self._key, payload)

    def close(self) -> None:
        self._closed = True


class _MemorySubscription:
    def __init__(self, transport: MemoryTransport, entry: object) -> None:
        self._transport, self._entry = transport, entry

    def close(self) -> None:
        self._transport._release(self._entry)


class MemoryTransport:
    """A :class:`~gcf_mesh.transport.Transport` whose samples go straight to callbacks."""

    def __init__(self, bus: MemoryBus) -> None:
        self._bus = bus
        self._mine: list[object] = []
        self._closed = False

    def _check(self) -> None:
        if self._closed:
            raise TransportError("transport closed")

    def put(self, key: str, payload: bytes) -> None:
        self._check()
        with self._bus.lock:
            targets = [cb for expr, cb in self._bus.subscribers if key_matches(expr, key)]
        for cb in targets:
            self._bus.deliver(cb, key, bytes(payload))

    def publisher(self, key: str, *, command: bool = False) -> _MemoryPublisher:
        self._check()
        return _MemoryPublisher(self, key)

    def subscribe(self, key: str, callback: SampleCallback) -> _MemorySubscription:
        self._check()
        entry = (key, callback)
        with self._bus.lock:
            self._bus.subscribers.append(entry)
        self._mine.append(entry)
        return _MemorySubscription(self, entry)

    def declare_token(self, key: str) -> None:
        self._check()
        with self._bus.lock:
            self._bus.tokens.append(key)
            watchers = [cb for expr, cb in self._bus.watchers if key_matches(expr, key)]
        self._mine.append(("token", key))
        for cb in watchers:
            self._bus.deliver(cb, key, True)

    def watch_liveliness(self, key: str, callback: LivelinessCallback) -> _MemorySubscription:
        self._check()
        entry = (key, callback)
        with self._bus.lock:
            self._bus.watchers.append(entry)
            current = [t for t in self._bus.tokens if key_matches(key, t)]
        watch = ("watch", entry)
        self._mine.append(watch)
        for token in current:
            self._bus.deliver(callback, token, True)
        return _MemorySubscription(self, watch)

    def _release(self, item: object) -> None:
        with self._bus.lock:
            if item in self._mine:
                self._mine.remove(item)
            if isinstance(item, tuple) and item[0] == "watch":
                if item[1] in self._bus.watchers:
                    self._bus.watchers.remove(item[1])
            elif item in self._bus.subscribers:
                self._bus.subscribers.remove(item)

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        vanished: list[str] = []
        with self._bus.lock:
            for item in self._mine:
                if isinstance(item, tuple) and item[0] == "token":
                    self._bus.tokens.remove(item[1])
                    vanished.append(item[1])
                elif isinstance(item, tuple) and item[0] == "watch":
                    self._bus.watchers.remove(item[1])
                elif item in self._bus.subscribers:
                    self._bus.subscribers.remove(item)
            watchers = list(self._bus.watchers)
        for key in vanished:
            for expr, cb in watchers:
                if key_matches(expr, key):
                    self._bus.deliver(cb, key, False)
