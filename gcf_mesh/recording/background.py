"""The supervisor's recorder on its own thread, behind a bounded queue.

The supervisor's loop hands each message to :class:`BackgroundRecorder` (an append, about
a microsecond) and goes on measuring; a writer thread formats and writes them with a
:class:`~gcf_mesh.recording.recorder.Recorder`, which only that thread touches. At 100 robots
the recorder writes some 8,000 messages a second: a slow disk or a burst must delay the
file, never the measurement.

The queue is bounded (:data:`QUEUE_LIMIT` messages). When it is full the high-rate records
(poses, states, commands, measured ticks, link reports) are dropped and counted by kind,
never blocked on and never silent: :meth:`BackgroundRecorder.stats` goes into the run's
summary. The rare records (events, membership, logs, the summary) always get in. A writer
that fails (a full disk) stops writing, keeps the error for the summary, and counts what
it could not write as dropped; the run goes on.
"""

from __future__ import annotations

import threading
from collections import Counter, deque
from pathlib import Path
from typing import Any

from gcf_mesh.measurement import TickRow
from gcf_mesh.messages import LinkReport, PlantPose, RobotState, VelocityCommand
from gcf_mesh.recording.recorder import Recorder

__all__ = ["QUEUE_LIMIT", "BackgroundRecorder"]

QUEUE_LIMIT = 20_000
"""Records waiting for the writer at most (seconds of a 100-robot run's traffic)."""
IDLE_WAIT = 0.02  # s the writer sleeps when the queue is empty
CLOSE_TIMEOUT = 10.0  # s close() waits for the writer to empty the queue


class BackgroundRecorder:
    """The methods of :class:`~gcf_mesh.recording.recorder.Recorder` that the supervisor
    calls, queued for a writer thread; :meth:`close` writes what is queued, then the index."""

    def __init__(self, recorder: Recorder, limit: int = QUEUE_LIMIT) -> None:
        self.recorder = recorder
        self.path: Path | None = recorder.path
        self.live = recorder.live
        self.limit = limit
        self._queue: deque[tuple[str, tuple[Any, ...], dict[str, Any]]] = deque()
        self._closing = threading.Event()
        self.queued = 0
        self.written = 0
        self.peak = 0
        self.dropped: Counter[str] = Counter()
        self.error: str | None = None
        self._thread = threading.Thread(target=self._run, name="recorder", daemon=True)
        self._thread.start()

    # --- what the supervisor calls (its thread) ---------------------------------------------

    def pose(self, msg: PlantPose, wall: float) -> None:
        self._put("pose", True, msg, wall)

    def state(self, msg: RobotState, wall: float) -> None:
        self._put("state", True, msg, wall)

    def cmd(self, msg: VelocityCommand, wall: float) -> None:
        self._put("cmd", True, msg, wall)

    def tick(self, row: TickRow, wall: float) -> None:
        self._put("tick", True, row, wall)

    def link_report(self, report: LinkReport, wall: float) -> None:
        self._put("link_report", True, report, wall)

    def event(
        self,
        kind: str,
        wall: float,
        t: float | None = None,
        robot_id: int | None = None,
        detail: dict[str, Any] | None = None,
    ) -> None:
        self._put("event", False, kind, wall, t, robot_id, detail)

    def membership(self, *args: Any, **kwargs: Any) -> None:
        self._put("membership", False, *args, **kwargs)

    def formation_switch(self, *args: Any, **kwargs: Any) -> None:
        self._put("formation_switch", False, *args, **kwargs)

    def log(self, level: str, message: str, wall: float) -> None:
        self._put("log", False, level, message, wall)

    def summary(self, summary: dict[str, Any], wall: float) -> None:
        self._put("summary", False, summary, wall)

    def stats(self) -> dict[str, Any]:
        """What was queued, written so far and dropped (by kind), the deepest the queue
        was, and the writer's error if it failed. Everything queued is written by
        :meth:`close` (unless the writer fails): asked before, ``written`` may lag."""
        return {
            "queued": self.queued,
            "written": self.written,
            "dropped": sum(self.dropped.values()),
            "dropped_by_kind": dict(self.dropped),
            "queue_peak": self.peak,
            "queue_limit": self.limit,
            "error": self.error,
            **({"live": self.live.stats()} if self.live is not None else {}),
        }

    def close(self) -> None:
        """Write what is queued and the file's index, then stop the writer; idempotent.
        Waits at most :data:`CLOSE_TIMEOUT` (the file is then torn, and recoverable)."""
        self._closing.set()
        self._thread.join(CLOSE_TIMEOUT)

    def _put(self, kind: str, droppable: bool, *args: Any, **kwargs: Any) -> None:
        if self._closing.is_set() or self.error is not None:
            self.dropped[kind] += 1
            return
        if droppable and len(self._queue) >= self.limit:
            self.dropped[kind] += 1
            return
        self._queue.append((kind, args, kwargs))
        self.queued += 1
        self.peak = max(self.peak, len(self._queue))

    # --- the writer thread ------------------------------------------------------------------

    def _run(self) -> None:
        kind = ""
        try:
            while True:
                closing = self._closing.is_set()  # read first: then the queue is complete
                while self._queue:
                    kind, args, kwargs = self._queue.popleft()
                    getattr(self.recorder, kind)(*args, **kwargs)
                    self.written += 1
                if closing:
                    break
                kind = "flush"
                self.recorder.flush_if_due()
                self._closing.wait(IDLE_WAIT)
        except Exception as exc:  # kept for the summary; the run goes on
            self.error = f"{type(exc).__name__}: {exc}"
            if kind != "flush":
                self.dropped[kind] += 1  # the record it failed on
            while self._queue:
                self.dropped[self._queue.popleft()[0]] += 1
        finally:
            try:
                self.recorder.close()
            except Exception as exc:
                self.error = self.error or f"{type(exc).__name__}: {exc}"
