"""The gate that runs a lockstep tick on the thread where its last input arrives."""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from typing import Any, Protocol

from gcf_mesh.messages import Message, WireError, decode
from gcf_mesh.nodes.runtime.clock import RunClock
from gcf_mesh.nodes.runtime.inbox import Counters, Inbox
from gcf_mesh.nodes.runtime.lifecycle import StopFlag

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
