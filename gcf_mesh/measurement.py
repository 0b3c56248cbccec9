"""Measuring a formation from a stream of poses and the path leader's commands.

:class:`TickMeter` does everything but the law's own error: each law's meter subclasses it
(its ``meter`` in :mod:`gcf_mesh.laws`) and says what is measured in ``_configure`` and
``_evaluate``. It is its own module because the supervisor, the recorder and ``analyze`` all
use it.

The supervisor feeds it live; ``gcf-mesh analyze`` feeds it the poses and commands recorded
in an MCAP file. Both therefore compute ``e_f`` (Eq. 32), the Lyapunov function (Eq. 29) and
the convergence time with the same code, from the same data, in the same order, and a
recorded run's convergence time equals the live figure.

Tick ``k`` is measured once every robot's pose for ``k`` is in and the leader's command for
``k`` is (or the leader is gone, or a tick ``WAIT_TICKS`` later is complete: a command that
never came). The command used is the leader's for ``k``, else the last one used before (a
command that arrives after its tick was measured is ignored, live and offline alike, so the
two agree unless a command arrived more than ``WAIT_TICKS`` late). A tick that
misses a pose (realtime poses are telemetry: Zenoh drops them under load rather than slow
the plant) is skipped, and counted, once a tick ``WAIT_TICKS`` later is complete (or, in
realtime, should no tick ever complete again, once poses ``STALL_TICKS`` later exist: a member
whose poses the plant never sends; lockstep loses no pose and its membership is fixed). A
single pose cannot make the meter skip real ticks. PFC has no
leader: a PFC tick is measured as soon as its poses are in.
"""

from __future__ import annotations

import hashlib
import struct
from abc import ABC, abstractmethod
from array import array
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from gcf_mesh.scenario import RunSpec
from gcf_mesh.summary import robot_summary

__all__ = [
    "STALL_TICKS",
    "WAIT_TICKS",
    "TickMeter",
    "TickRow",
]

FloatArray = NDArray[np.float64]

WAIT_TICKS = 10
"""Complete ticks after which a tick is measured without its leader command, or skipped."""

REPLAY_KEPT = 100_000
"""Skipped and command-less ticks a meter lists for a replay (8 bytes each), of each kind."""

STALL_TICKS = 10 * WAIT_TICKS
"""Ticks of poses after which an incomplete tick is skipped even though none completes."""


@dataclass(frozen=True)
class TickRow:
    """One measured tick: ``e_f`` and ``V`` ``(M,)`` of ``followers``, poses ``(3, N)`` of
    ``ids`` and where each robot should be, ``targets`` ``(2, N)`` [m], in index order.

    ``spec`` is the membership the tick was measured with (robots join and leave: it is the
    scenario's only until the first change), ``leader`` its path leader (None for PFC)."""

    tick: int
    t: float
    ids: tuple[int, ...]
    followers: tuple[int, ...]
    e_f: FloatArray
    lyapunov: FloatArray
    poses: FloatArray
    targets: FloatArray
    leader_inputs: tuple[float, float]
    leader: int | None
    spec: RunSpec


class TickMeter(ABC):
    """Turns poses (and leader commands) into measured ticks, in tick order; subclasses
    say what is measured in :meth:`_configure` and :meth:`_evaluate`.

    ``followers`` are the ids of the robots whose error is measured, ``leader`` the id of
    the robot the formation is built on (None if there is none). Robots may join and leave:
    :meth:`change` gives the membership from some tick on. ``robots`` lists every follower
    ever measured, the columns of :meth:`error_matrix` (NaN while a robot is not a member).

    Everything the summary reports (convergence, final and peak ``|e_f|``, Lyapunov
    increases) is kept incrementally, in memory that does not grow with the run (but for
    8 bytes a tick for its time); ``history=False`` (the live supervisor) also keeps no
    per-tick rows of ``e_f`` and ``V``, which only the plots of ``analyze`` need.
    """

    RTOL, ATOL = 1e-6, 1e-9
    """What counts as an increase of ``V``: those of
    :func:`gcf_mesh.core.metrics.lyapunov_increases` (a test checks they agree)."""

    def __init__(self, scenario: RunSpec, history: bool = True) -> None:
        self.s = scenario
        self.ids = scenario.ids
        self.followers: tuple[int, ...] = ()
        self.leader: int | None = None
        self.leaders: list[int] = []  # every leader ever measured against, in order
        self.robots: list[int] = []
        self._column: dict[int, int] = {}
        self._changes: list[tuple[int, RunSpec]] = []
        self._poses: dict[int, dict[int, tuple[float, float, float]]] = {}
        self._cmds: dict[int, tuple[float, float]] = {}
        self._cmd = (0.0, 0.0)
        self.next_tick = 0
        self.history = history
        self.ticks = array("q")  # the ticks measured, in order (skipped ones missing)
        self.times = array("d")
        self.errors: list[FloatArray] = []  # rows as long as ``robots`` was (history only)
        self.values: list[FloatArray] = []
        self.last_errors: dict[int, float] = {}  # e_f of each follower at the latest tick
        self._final: dict[int, float] = {}  # per robot over its own samples
        self._peak: dict[int, float] = {}
        self._increases: dict[int, int] = {}
        self._prev_v: dict[int, float] = {}  # V at the previous sample, within a membership
        self.final: dict[int, tuple[float, float, float]] = {}
        self.skipped = 0  # ticks never complete (a pose lost on the way)
        # What a replay of the recording must know to measure as live did, since the
        # recording holds every message, also those that came too late for the live meter:
        # the ticks skipped (a pose came after WAIT_TICKS later ticks were complete) and
        # those measured without their leader command (it came later, or never). The first
        # REPLAY_KEPT of each: a replay of a run with more is not exact (replay_exact).
        self.skipped_ticks = array("q")
        self.cmdless_ticks = array("q")
        self.replay_exact = True
        self._skip: set[int] = set()  # ticks to skip when they come up (skip)
        # Convergence, kept incrementally (O(M) a tick): per robot, the sample index of its
        # first and latest samples and of its latest one outside the tolerance.
        self._first: dict[int, int] = {}
        self._seen: dict[int, int] = {}
        self._outside: dict[int, int] = {}
        self._changes_at: list[int] = []  # samples where the membership changed
        self._floor = 0  # the formation's convergence is no earlier than sample _floor
        self._max_complete = -1
        self._max_seen = -1
        self._stalls = scenario.clock.mode == "realtime"  # see the module docstring
        self._digest = hashlib.sha256()
        self._apply(scenario)

    # --- membership -------------------------------------------------------------------------

    def change(self, tick: int, scenario: RunSpec) -> None:
        """Measure ``scenario``'s members from ``tick`` on (ticks already measured stay)."""
        self._changes.append((max(tick, self.next_tick), scenario))
        self._changes.sort(key=lambda c: c[0])

    def _apply(self, scenario: RunSpec) -> None:
        before = set(self.followers)
        self.s, self.ids = scenario, scenario.ids
        self.followers, self.leader = self._configure(scenario)
        if self.leader is not None and self.leader not in self.leaders:
            self.leaders.append(self.leader)
        sample = len(self.times)  # the first sample of the new membership
        if sample:
            self._changes_at.append(sample)
        # V jumps where the membership changes (slots re-planned): not an increase of Eq. 31.
        self._prev_v.clear()
        for rid in before - set(self.followers):
            # It left: the formation cannot have converged before it was inside for good,
            # or before it left if it never was.
            if rid in self._first:
                self._floor = max(self._floor, self._entered(rid))
        for rid in self.followers:
            if rid not in self._column:
                self._column[rid] = len(self.robots)
                self.robots.append(rid)
            elif rid not in before:  # back with its old id: its record starts again
                for record in (self._first, self._seen, self._outside):
                    record.pop(rid, None)

    def expects(self, robot_id: int) -> bool:
        """Whether ``robot_id`` is measured now or from a change still to come."""
        return robot_id in self.ids or any(robot_id in s.ids for _, s in self._changes)

    def leader_at(self, tick: int) -> int | None:
        """The leader whose commands tick ``tick`` is measured with: the current one, or
        that of a change still to come by then (a path-leader failover changes it)."""
        leader = self.leader
        for at, scenario in self._changes:
            if at <= tick:
                leader = self._leader_of(scenario)
        return leader

    def _leader_of(self, scenario: RunSpec) -> int | None:
        """The leader a membership is measured against (None: no leader, as PFC)."""
        return None

    def _ids_at(self, tick: int) -> tuple[int, ...]:
        ids = self.ids
        for at, scenario in self._changes:
            if at <= tick:
                ids = scenario.ids
        return ids

    # --- input ------------------------------------------------------------------------------

    def add_pose(self, tick: int, robot_id: int, pose: tuple[float, float, float]) -> None:
        if tick >= self.next_tick:
            poses = self._poses.setdefault(tick, {})
            poses[robot_id] = pose
            self._max_seen = max(self._max_seen, tick)
            if self._complete(tick):
                self._max_complete = max(self._max_complete, tick)

    def add_leader_cmd(self, tick: int, v: float, omega: float) -> None:
        # A command for a tick already measured changes nothing (it came too late).
        if tick >= self.next_tick:
            self._cmds[tick] = (v, omega)

    def _complete(self, tick: int) -> bool:
        poses = self._poses.get(tick)
        if poses is None:
            return False
        ids = self._ids_at(tick)
        # Counting first: asked at every pose, the full check runs about once a tick.
        return len(poses) >= len(ids) and all(i in poses for i in ids)

    def _ready(self, tick: int, leader_alive: bool) -> bool:
        if not self._complete(tick):
            return False
        if self.leader is None:
            return True
        return tick in self._cmds or not leader_alive or self._max_complete >= tick + WAIT_TICKS

    def pop_next(self, leader_alive: bool = True) -> TickRow | None:
        """Measure the next tick if it is ready (skipping ticks that lost a pose), else None.

        One tick at a time, so that a caller that stops at some tick (the supervisor at the
        run's end) stops at the same tick whatever batch the messages arrived in.
        """
        while True:
            k = self.next_tick
            replay_skips = k in self._skip  # a replay: the live meter skipped it (see skip)
            if not replay_skips and self._ready(k, leader_alive):
                self.next_tick += 1
                return self._measure(k)
            # A tick WAIT_TICKS later is complete and this one still lacks a pose: it never
            # will. (Any pose seen later would do too, but then a single forged pose of a
            # later tick would make the meter skip every real tick up to it.)
            if replay_skips or (
                not self._complete(k)
                and (
                    self._max_complete >= k + WAIT_TICKS
                    or (self._stalls and self._max_seen >= k + STALL_TICKS)
                )
            ):
                self._poses.pop(k, None)
                self._cmds.pop(k, None)
                self.skipped += 1
                self._keep(self.skipped_ticks, k)
                self.next_tick += 1
                continue
            return None

    def pop_ready(self, leader_alive: bool = True) -> list[TickRow]:
        """Measure every tick that is ready, in order."""
        rows = []
        while (row := self.pop_next(leader_alive)) is not None:
            rows.append(row)
        return rows

    def flush(self) -> list[TickRow]:
        """At the end of a stream: measure every complete tick left, commands or not."""
        return self.pop_ready(leader_alive=False)

    def skip(self, ticks: Iterable[int]) -> None:
        """Skip ``ticks`` as they come up: a replay of a recording skips what the live meter
        did, even a tick near the end whose later ticks (those that made live skip it) lie
        past the run's last tick and are not replayed."""
        self._skip.update(int(k) for k in ticks)

    def _keep(self, ticks: array[int], k: int) -> None:
        if len(ticks) < REPLAY_KEPT:
            ticks.append(k)
        else:
            self.replay_exact = False

    def replay_notes(self) -> dict[str, Any]:
        """What a replay of the recording needs to measure it as this meter did
        (:func:`gcf_mesh.analysis.analyze.analyze_file`, from the run's summary)."""
        return {
            "skipped": list(self.skipped_ticks),
            "without_leader_command": list(self.cmdless_ticks),
            "exact": self.replay_exact,
        }

    # --- measuring --------------------------------------------------------------------------

    def _measure(self, k: int) -> TickRow:
        while self._changes and self._changes[0][0] <= k:
            self._apply(self._changes.pop(0)[1])
        poses = self._poses.pop(k)
        if k in self._cmds:  # else the leader's previous command still holds
            self._cmd = self._cmds.pop(k)
        elif self.leader is not None:
            self._keep(self.cmdless_ticks, k)
        arr = np.array([poses[i] for i in self.ids], dtype=float).T
        for i in self.ids:
            self._digest.update(struct.pack("<iddd", i, *poses[i]))
        self.final = {i: poses[i] for i in self.ids}
        t = k * self.s.dt
        e_f, v, targets = self._evaluate(arr, t)
        sample = len(self.times)
        self.ticks.append(k)
        self.times.append(t)
        self.last_errors = {}
        for m, rid in enumerate(self.followers):
            e, val = float(e_f[m]), float(v[m])
            self.last_errors[rid] = e
            self._first.setdefault(rid, sample)
            self._seen[rid] = sample
            if abs(e) >= self.s.tolerance:
                self._outside[rid] = sample
            self._final[rid] = e
            self._peak[rid] = max(self._peak.get(rid, 0.0), abs(e))
            prev = self._prev_v.get(rid)
            if prev is not None and val - prev > self.RTOL * abs(prev) + self.ATOL:
                self._increases[rid] = self._increases.get(rid, 0) + 1
            self._prev_v[rid] = val
        if self.history:
            err_row = np.full(len(self.robots), np.nan)
            val_row = np.full(len(self.robots), np.nan)
            for m, rid in enumerate(self.followers):
                col = self._column[rid]
                err_row[col], val_row[col] = e_f[m], v[m]
            self.errors.append(err_row)
            self.values.append(val_row)
        return TickRow(
            k, t, self.ids, self.followers, e_f, v, arr, targets, self._cmd, self.leader, self.s
        )

    @abstractmethod
    def _configure(self, scenario: RunSpec) -> tuple[tuple[int, ...], int | None]:
        """Prepare to measure ``scenario``; return its followers and leader."""

    @abstractmethod
    def _evaluate(self, poses: FloatArray, t: float) -> tuple[FloatArray, FloatArray, FloatArray]:
        """``e_f`` ``(M,)``, ``V`` ``(M,)`` and targets ``(2, N)`` from poses ``(3, N)``."""

    # --- results ----------------------------------------------------------------------------

    def _matrix(self, rows: list[FloatArray]) -> FloatArray:
        if not self.history:
            raise ValueError("this meter keeps no history (history=False)")
        out = np.full((len(rows), len(self.robots)), np.nan)
        for n, row in enumerate(rows):
            out[n, : len(row)] = row
        return out

    def error_matrix(self) -> FloatArray:
        """``e_f`` ``(T, R)`` of every tick measured and every robot in :attr:`robots`."""
        return self._matrix(self.errors)

    def value_matrix(self) -> FloatArray:
        """``V`` ``(T, R)``, like :meth:`error_matrix`."""
        return self._matrix(self.values)

    @property
    def digest(self) -> str:
        """SHA-256 of every measured pose, in tick then robot order."""
        return self._digest.hexdigest()

    @property
    def last_t(self) -> float:
        return self.times[-1] if self.times else 0.0

    def robot_convergence(self, robot_id: int) -> float | None:
        """When robot ``robot_id`` entered the tolerance for good [s] (the definition of
        :func:`gcf_mesh.core.metrics.convergence_times` over its own samples; a test checks
        they agree), None if its latest sample is outside or it was never measured."""
        if robot_id not in self._first:
            return None
        outside = self._outside.get(robot_id, -1)
        if outside == self._seen[robot_id]:
            return None
        return self.times[self._entered(robot_id)]

    def _entered(self, robot_id: int) -> int:
        """The sample after robot ``robot_id``'s last one outside the tolerance (its first,
        if none was): where it entered for good, or the first sample after it left."""
        return max(self._outside.get(robot_id, -1) + 1, self._first[robot_id])

    def robot_report(self) -> dict[str, dict[str, Any]]:
        """Per robot of :attr:`robots` (:func:`gcf_mesh.summary.robot_summary`): its
        convergence time, final error and peak ``|error|`` [m] over its own samples, and how
        often its ``V`` grew."""
        per, _ = self.convergence()
        return {
            str(rid): robot_summary(
                per[rid], self._final.get(rid), self._peak.get(rid), self._increases.get(rid, 0)
            )
            for rid in self.robots
        }

    def convergence(self) -> tuple[dict[int, float | None], float | None]:
        """Per-robot convergence time [s] of every robot in :attr:`robots`, and the
        formation's: the latest of its current followers', None if one has not converged."""
        per = {rid: self.robot_convergence(rid) for rid in self.robots}
        if not self.times:
            return per, None
        now = [per[rid] for rid in self.followers]
        if any(t is None for t in now) or self._floor >= len(self.times):
            return per, None
        floor = self.times[self._floor] if self._floor else 0.0
        return per, max([floor, *(t for t in now if t is not None)])
