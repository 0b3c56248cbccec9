"""Which clock a recording's log times are on: the wall clock, or the run's simulated time.

A realtime run is recorded on the wall clock: its log time is when the supervisor received
(or computed) a message, Unix time. A lockstep run (and ``gcf-mesh sim --record``) runs as
fast as it can, so its wall clock says nothing about the run: Foxglove played a 30 s run in
4.8 s. It is recorded on the **simulated** clock instead: tick ``k`` is logged at
``origin + k * dt``, where ``origin`` is the wall time the recording was opened, floored to a
whole second (so Foxglove shows the date the run was made, and tick 0 falls on a whole
second); a robot's state from before the start (tick -1) at ``origin``. A message with no
tick of its own (a link report, a log line, the summary) is logged
at the newest tick the recording has seen; an event at its simulation time ``t`` when it
has one.

The metadata record ``gcf_mesh`` says which: ``log_time`` is ``wall`` or ``simulated`` and,
when simulated, ``log_time_origin`` is ``origin`` [ns since the Unix epoch]. A file recorded
before these entries existed (no ``log_time`` entry) is on the wall clock, whatever its
``clock``: :func:`log_clock_of` reads both.
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Literal

from gcf_mesh.scenario import RunSpec

__all__ = ["LogClock", "LogTime", "RecordedClock", "log_clock_of"]

LogTime = Literal["wall", "simulated"]

_NS = 1_000_000_000


class LogClock:
    """Stamps one recording's messages (``log time`` and their ``timestamp`` fields) [ns].

    Parameters
    ----------
    kind : {"wall", "simulated"}
        The clock (see the module docstring).
    dt : float
        The control period [s] (simulated: tick ``k`` is at ``origin + k * dt``).
    origin_ns : int
        Simulated: the log time of tick 0 [ns since the Unix epoch]; ignored for wall.
    """

    def __init__(self, kind: LogTime, dt: float, origin_ns: int = 0) -> None:
        if kind not in ("wall", "simulated"):
            raise ValueError(f"kind: expected 'wall' or 'simulated', got {kind!r}")
        if not (math.isfinite(dt) and dt > 0):
            raise ValueError(f"dt: expected a positive period [s], got {dt!r}")
        if origin_ns < 0:
            raise ValueError(f"origin_ns: expected a time since the epoch, got {origin_ns}")
        self.kind: LogTime = kind
        self.dt = dt
        self.origin_ns = origin_ns if kind == "simulated" else 0
        self._now = self.origin_ns  # simulated: the newest tick's log time so far

    @classmethod
    def wall(cls, dt: float = 1.0) -> LogClock:
        """The wall clock (a realtime run, a live view of a running mesh)."""
        return cls("wall", dt)

    @classmethod
    def simulated(cls, dt: float, origin: float | None = None) -> LogClock:
        """The simulated clock from ``origin`` [s since the epoch, default now], floored to
        a whole second."""
        start = time.time() if origin is None else origin
        return cls("simulated", dt, math.floor(start) * _NS)

    @classmethod
    def for_run(cls, spec: RunSpec) -> LogClock:
        """What ``gcf-mesh up`` records ``spec`` on: wall for realtime, simulated for
        lockstep."""
        if spec.clock.mode == "lockstep":
            return cls.simulated(spec.dt)
        return cls.wall(spec.dt)

    def of_tick(self, wall: float, tick: int) -> int:
        """The log time of a message of control tick ``tick`` received at ``wall`` [s]; it
        moves the simulated clock's "now" forward."""
        if self.kind == "wall":
            return _wall_ns(wall)
        # A robot's state from before the start (tick -1) is logged at the start: the
        # recording begins at its origin.
        ns = self.origin_ns + round(max(tick, 0) * self.dt * _NS)
        self._now = max(self._now, ns)
        return ns

    def at(self, wall: float, t: float | None = None) -> int:
        """The log time of a message at simulation time ``t`` [s] (None: now, the newest
        tick's) received at ``wall`` [s]; "now" stays where it is (a switch scheduled for
        later is logged at its tick, and the run's clock does not jump there)."""
        if self.kind == "wall":
            return _wall_ns(wall)
        if t is None or not math.isfinite(t) or t < 0:
            return self._now
        return self.origin_ns + round(t * _NS)

    def metadata(self) -> dict[str, str]:
        """The entries of the ``gcf_mesh`` metadata record that name this clock."""
        if self.kind == "wall":
            return {"log_time": "wall"}
        return {"log_time": "simulated", "log_time_origin": str(self.origin_ns)}


@dataclass(frozen=True)
class RecordedClock:
    """What a recording says of its log times (:func:`log_clock_of`)."""

    kind: LogTime
    origin_ns: int | None  # simulated: the log time of tick 0 [ns]; wall: None

    def run_time(self, log_ns: int) -> float | None:
        """Simulation time [s] of log time ``log_ns`` (simulated), None for wall."""
        return None if self.origin_ns is None else (log_ns - self.origin_ns) / _NS


def log_clock_of(metadata: Mapping[str, str] | None) -> RecordedClock:
    """The clock of a recording whose ``gcf_mesh`` metadata is ``metadata`` (None or
    without a ``log_time`` entry: a file from before the entry, on the wall clock).

    Raises
    ------
    ValueError
        If the entry names another clock, or a simulated clock has no valid origin.
    """
    kind = (metadata or {}).get("log_time", "wall")
    if kind == "wall":
        return RecordedClock("wall", None)
    if kind != "simulated":
        raise ValueError(f"log_time: expected 'wall' or 'simulated', got {kind!r}")
    text = (metadata or {}).get("log_time_origin", "")
    try:
        origin = int(text)
    except ValueError:
        raise ValueError(f"log_time_origin: expected integer ns, got {text!r}") from None
    return RecordedClock("simulated", origin)


def _wall_ns(wall: float) -> int:
    return int(wall * _NS)
