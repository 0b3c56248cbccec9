"""Whether a run kept real time, measured by the supervisor and said in words.

A realtime run that the machine cannot carry does not stop: robots miss their control
deadlines and skip ticks, the plant falls behind its clock, the supervisor measures late.
Its figures are then not those of a real-time system, and the user must be told. Three
measures, each against a floor:

* **realtime factor**: simulated seconds the plant published per wall second, divided by
  the run's ``time_scale`` (1.0: the plant kept its clock). From the newest plant pose the
  supervisor has received and when it arrived. Floor :data:`REALTIME_FACTOR_FLOOR`.
* **deadlines met**: the share of robot control ticks that came due and ran on time (the
  robots' own ``ticks``, ``skipped`` and ``missed`` counters, from their link reports).
  Floor :data:`DEADLINES_FLOOR`.
* **supervisor lag**: for every measured tick, the newest tick the plant has published (as
  it arrived at the supervisor, before its loop got to it; never beyond the run's clock, or
  in lockstep its last tick, so a forged pose cannot inflate it) minus that tick. Reported
  as p99 and max [ticks]. Up to :data:`LAG_LIMIT` it only delays the live figures.

A run is **overloaded** when a floor is not met, when the supervisor's lag (p99) exceeds
:data:`LAG_LIMIT` seconds of ticks, when the supervisor measured less of the run than it
lasted, or when data was lost for want of time (the supervisor's inbox or its recorder
dropped messages). In lockstep nothing has a deadline: the factor is simulated seconds per
wall second, and a run is never overloaded.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import Any

__all__ = [
    "DEADLINES_FLOOR",
    "REALTIME_FACTOR_FLOOR",
    "Pace",
    "deadlines_met",
    "overload_reasons",
    "pace_line",
]

REALTIME_FACTOR_FLOOR = 0.95
DEADLINES_FLOOR = 0.99
LAG_LIMIT = 1.0  # s of simulation the supervisor's measurement may trail the plant (p99)


def deadlines_met(nodes: Mapping[str, Mapping[str, Any]]) -> float | None:
    """The share of robot control ticks met, from node counters (``ticks``, ``skipped``,
    ``missed`` per node name; only ``robot-*`` nodes count); None before any tick."""
    due = missed = 0
    for name, n in nodes.items():
        if name.startswith("robot-"):
            due += int(n.get("ticks", 0)) + int(n.get("skipped", 0))
            missed += int(n.get("missed", 0))
    return None if due == 0 else max(0.0, 1.0 - missed / due)


def overload_reasons(
    realtime: bool,
    factor: float | None,
    deadlines: float | None,
    overflow: int = 0,
    recorder_dropped: int = 0,
    lag_p99: int | None = None,
    lag_limit: int | None = None,
    measured: tuple[float, float] | None = None,
) -> list[str]:
    """Why a run was not real time, in words (empty: it was, or it is lockstep).
    ``lag_p99`` and ``lag_limit`` are ticks; ``measured`` is ``(seconds the supervisor
    measured, seconds the run lasted)``."""
    if not realtime:
        return []
    reasons = []
    if factor is not None and factor < REALTIME_FACTOR_FLOOR:
        reasons.append(
            f"the plant ran at {factor:.2f} x real time (floor {REALTIME_FACTOR_FLOOR:g})"
        )
    if deadlines is not None and deadlines < DEADLINES_FLOOR:
        reasons.append(
            f"robots met {100 * deadlines:.1f} % of their control deadlines "
            f"(floor {100 * DEADLINES_FLOOR:g} %)"
        )
    if lag_p99 is not None and lag_limit is not None and lag_p99 > lag_limit:
        reasons.append(
            f"the supervisor measured {lag_p99} ticks behind the plant (p99; limit {lag_limit})"
        )
    if measured is not None and measured[0] < measured[1] - 1e-9:
        reasons.append(
            f"the supervisor measured {measured[0]:.2f} s of the run's {measured[1]:.2f} s"
        )
    if overflow:
        reasons.append(f"the supervisor dropped {overflow} messages it had no time for")
    if recorder_dropped:
        reasons.append(f"the recorder dropped {recorder_dropped} records it had no time for")
    return reasons


@dataclass
class _Mark:
    tick: int
    wall: float


class Pace:
    """The supervisor's bookkeeping of the run's pace (see the module docstring), fed by
    its loop: the poses it handles (with their arrival times, stamped by the transport
    callback) and the ticks it measures. ``dt`` [s] is the control step, ``time_scale``
    the run's (1.0 in lockstep)."""

    def __init__(self, dt: float, time_scale: float, realtime: bool) -> None:
        self.dt, self.time_scale, self.realtime = dt, time_scale, realtime
        self.start_wall: float | None = None
        self.newest = _Mark(-1, 0.0)  # the newest plant tick received, and when
        self._window = _Mark(-1, 0.0)  # where the last status window began
        self.lags: Counter[int] = Counter()  # measured ticks per lag [ticks]

    def start(self, start_wall: float) -> None:
        self.start_wall = start_wall
        self._window = _Mark(0, start_wall)

    def saw_pose(self, tick: int, wall: float, limit: int) -> None:
        """A plant pose of ``tick`` arrived at ``wall``; ``limit`` is the latest tick the
        plant can have published (the run's clock tick + 1 in realtime, its last tick in
        lockstep). Called from the transport's thread: one assignment, no lock."""
        tick = min(tick, limit)
        if tick > self.newest.tick:
            self.newest = _Mark(tick, wall)

    def measured(self, tick: int) -> None:
        """The supervisor measured ``tick``: one lag sample."""
        self.lags[max(0, self.newest.tick - tick)] += 1

    def _factor(self, ticks: int, seconds: float) -> float | None:
        if ticks <= 0 or seconds <= 0:
            return None
        return ticks * self.dt / (seconds * self.time_scale)

    def factor(self) -> float | None:
        """The realtime factor over the run so far (None before two poses)."""
        if self.start_wall is None:
            return None
        return self._factor(self.newest.tick, self.newest.wall - self.start_wall)

    def window_factor(self) -> float | None:
        """The factor since the previous call (the live table's), then a new window."""
        mark, self._window = self._window, self.newest
        return self._factor(self.newest.tick - mark.tick, self.newest.wall - mark.wall)

    def lag_quantile(self, q: float) -> int | None:
        """The ``q`` quantile of the lag [ticks] over the measured ticks (None if none)."""
        return _quantile(self.lags.items(), q)

    @property
    def lag_limit(self) -> int:
        """:data:`LAG_LIMIT` in ticks."""
        return math.ceil(LAG_LIMIT / self.dt - 1e-9)

    def report(
        self,
        nodes: Mapping[str, Mapping[str, Any]],
        overflow: int,
        recorder_dropped: int,
        measured: tuple[float, float] | None = None,
    ) -> dict[str, Any]:
        """The summary's fields: ``realtime_factor``, ``deadlines_met``, ``lag_p99_ticks``,
        ``lag_max_ticks``, ``overloaded`` and ``overload_reasons`` (``measured``: seconds
        measured and seconds the run lasted, at its end)."""
        factor, deadlines, lag = self.factor(), deadlines_met(nodes), self.lag_quantile(0.99)
        reasons = overload_reasons(
            self.realtime,
            factor,
            deadlines,
            overflow,
            recorder_dropped,
            lag,
            self.lag_limit,
            measured,
        )
        return {
            "realtime_factor": factor,
            "deadlines_met": deadlines,
            "lag_p99_ticks": lag,
            "lag_max_ticks": max(self.lags) if self.lags else None,
            "overloaded": bool(reasons),
            "overload_reasons": reasons,
        }


def _quantile(counts: Iterable[tuple[int, int]], q: float) -> int | None:
    """The ``q`` quantile (nearest rank) of values given as ``(value, count)`` pairs."""
    items = sorted(counts)
    total = sum(n for _, n in items)
    if total == 0:
        return None
    rank = max(1, math.ceil(q * total))
    seen = 0
    for value, n in items:
        seen += n
        if seen >= rank:
            return value
    return items[-1][0]


def pace_line(summary: Mapping[str, Any]) -> str | None:
    """The run's pace in one sentence (``gcf-mesh up``'s last line, and ``analyze``'s), from
    a summary with :meth:`Pace.report`'s fields; None for one without them (a recording
    older than these fields, or torn before any node reported)."""
    if summary.get("overloaded") is None:
        return None
    factor, deadlines = summary.get("realtime_factor"), summary.get("deadlines_met")
    lag = summary.get("lag_p99_ticks")
    if summary.get("mode") == "lockstep":
        rate = "-" if factor is None else f"{factor:.2f}"
        return f"lockstep: {rate} simulated s per wall s (lockstep has no deadlines to miss)"
    if summary["overloaded"]:
        return (
            "NOT real time: "
            + "; ".join(summary.get("overload_reasons", []))
            + ". This run's figures are not those of a real-time system: run fewer robots, "
            "a slower rate (time.dt, clock.time_scale), or on more cores"
        )
    parts = []
    if factor is not None:
        parts.append(f"{factor:.2f} x real time")
    if deadlines is not None:
        parts.append(f"{100 * deadlines:.1f} % of control deadlines met")
    if lag is not None:
        parts.append(f"supervisor lag p99 {lag} ticks")
    return "real time kept: " + ", ".join(parts) if parts else "real time kept"
