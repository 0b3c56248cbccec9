"""Measuring a formation from a stream of poses and the path leader's commands.

:class:`FormationMeter` measures GCF (and Kanayama) runs, :class:`RingMeter` PFC runs;
:func:`meter_for` picks the one for a scenario.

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
the plant) is skipped, and counted, once a tick ``WAIT_TICKS`` later is complete. PFC has no
leader: a PFC tick is measured as soon as its poses are in.
"""

from __future__ import annotations

import hashlib
import struct
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from gcf_mesh.core.formations import slots_to_world
from gcf_mesh.core.metrics import formation_error, lyapunov, slot_errors
from gcf_mesh.core.pfc import alpha_errors, pfc_error, polar
from gcf_mesh.pfc_scenario import PfcScenario
from gcf_mesh.scenario import RunSpec, Scenario

__all__ = ["WAIT_TICKS", "FormationMeter", "RingMeter", "TickMeter", "TickRow", "meter_for"]

FloatArray = NDArray[np.float64]

WAIT_TICKS = 10
"""Complete ticks after which a tick is measured without its leader command."""


@dataclass(frozen=True)
class TickRow:
    """One measured tick: ``e_f`` and ``V`` ``(M,)`` in follower order, poses ``(3, N)``
    and where each robot should be, ``targets`` ``(2, N)`` [m], in index order."""

    tick: int
    t: float
    e_f: FloatArray
    lyapunov: FloatArray
    poses: FloatArray
    targets: FloatArray
    leader_inputs: tuple[float, float]


class TickMeter:
    """Turns poses (and leader commands) into measured ticks, in tick order; subclasses
    say what is measured in :meth:`_evaluate`.

    ``followers`` are the ids of the robots whose error is measured, ``leader`` the id of
    the robot the formation is built on (None if there is none).
    """

    def __init__(self, scenario: RunSpec, followers: tuple[int, ...], leader: int | None) -> None:
        self.s = scenario
        self.ids = scenario.ids
        self.followers = followers
        self.leader = leader
        self._poses: dict[int, dict[int, tuple[float, float, float]]] = {}
        self._cmds: dict[int, tuple[float, float]] = {}
        self._cmd = (0.0, 0.0)
        self.next_tick = 0
        self.ticks: list[int] = []  # the ticks measured, in order (skipped ones missing)
        self.times: list[float] = []
        self.errors: list[NDArray[np.float64]] = []
        self.values: list[NDArray[np.float64]] = []
        self.final: dict[int, tuple[float, float, float]] = {}
        self.skipped = 0  # ticks never complete (a pose lost on the way)
        self._last_outside = np.full(len(self.followers), -1, dtype=np.intp)
        self._max_complete = -1
        self._digest = hashlib.sha256()

    def add_pose(self, tick: int, robot_id: int, pose: tuple[float, float, float]) -> None:
        if tick >= self.next_tick and robot_id in self.ids:
            poses = self._poses.setdefault(tick, {})
            poses[robot_id] = pose
            if len(poses) == len(self.ids):
                self._max_complete = max(self._max_complete, tick)

    def add_leader_cmd(self, tick: int, v: float, omega: float) -> None:
        # A command for a tick already measured changes nothing (it came too late).
        if tick >= self.next_tick:
            self._cmds[tick] = (v, omega)

    def _complete(self, tick: int) -> bool:
        poses = self._poses.get(tick)
        return poses is not None and len(poses) == len(self.ids)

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
            if self._ready(k, leader_alive):
                self.next_tick += 1
                return self._measure(k)
            if not self._complete(k) and self._max_complete >= k + WAIT_TICKS:
                self._poses.pop(k, None)
                self._cmds.pop(k, None)
                self.skipped += 1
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

    def _measure(self, k: int) -> TickRow:
        poses = self._poses.pop(k)
        if k in self._cmds:  # else the leader's previous command still holds
            self._cmd = self._cmds.pop(k)
        arr = np.array([poses[i] for i in self.ids], dtype=float).T
        for i in self.ids:
            self._digest.update(struct.pack("<iddd", i, *poses[i]))
        self.final = poses
        t = k * self.s.dt
        e_f, v, targets = self._evaluate(arr, t)
        self.ticks.append(k)
        self.times.append(t)
        self.errors.append(e_f)
        self.values.append(v)
        # Convergence kept incrementally (O(M) a tick, not O(T M)): the index of each
        # follower's latest sample outside the tolerance.
        outside = np.abs(e_f) >= self.s.tolerance
        self._last_outside[outside] = len(self.times) - 1
        return TickRow(k, t, e_f, v, arr, targets, self._cmd)

    def _evaluate(self, poses: FloatArray, t: float) -> tuple[FloatArray, FloatArray, FloatArray]:
        """``e_f`` ``(M,)``, ``V`` ``(M,)`` and targets ``(2, N)`` from poses ``(3, N)``."""
        raise NotImplementedError

    @property
    def digest(self) -> str:
        """SHA-256 of every measured pose, in tick then robot order."""
        return self._digest.hexdigest()

    @property
    def last_t(self) -> float:
        return self.times[-1] if self.times else 0.0

    def convergence(self) -> tuple[dict[int, float | None], float | None]:
        """Per-follower and formation convergence time [s] over the ticks measured so far."""
        if not self.times:
            return dict.fromkeys(self.followers), None
        # The definition of core.metrics.convergence_times (a test checks they agree):
        # the sample after the last one outside, None if that was the latest.
        last = len(self.times) - 1
        per: list[float | None] = [
            None if i == last else self.times[i + 1] for i in self._last_outside.tolist()
        ]
        overall = (
            None
            if any(t is None for t in per)
            else max((t for t in per if t is not None), default=0.0)
        )
        return dict(zip(self.followers, per, strict=True)), overall


class FormationMeter(TickMeter):
    """GCF: ``e_f`` (Eq. 32) and ``V`` (Eq. 29) of every follower against its true slot,
    built from the path leader's pose and command."""

    def __init__(self, scenario: Scenario) -> None:
        self._lead = scenario.index(scenario.path_leader)
        followers = tuple(i for n, i in enumerate(scenario.ids) if n != self._lead)
        super().__init__(scenario, followers, scenario.path_leader)
        self._gcf = scenario
        self._fol = np.array([scenario.index(i) for i in followers], dtype=np.intp)
        self._all_slots = scenario.slot_array()
        self._slots = self._all_slots[self._fol]

    def _evaluate(self, poses: FloatArray, t: float) -> tuple[FloatArray, FloatArray, FloatArray]:
        s, m = self._gcf, len(self.followers)
        lead = poses[:, self._lead]
        err = slot_errors(
            np.tile(lead[:, None], (1, m)),
            np.tile(np.array(self._cmd)[:, None], (1, m)),
            poses[:, self._fol],
            self._slots,
            s.d,
        )
        c = s.controller
        targets = slots_to_world(lead, self._all_slots).T
        return formation_error(err), lyapunov(err, t, c.k_theta, c.k_y, s.d), targets


class RingMeter(TickMeter):
    """PFC: every robot's error ``sqrt((r - R)^2 + (R Delta_alpha)^2)`` [m] (see
    :mod:`gcf_mesh.core.pfc`); ``V`` is ``e^2 / 2``. A robot's target is on its circle
    ``R_i`` at the angle its neighbours ask of it, ``theta_i - Delta_alpha_i``."""

    def __init__(self, scenario: PfcScenario) -> None:
        super().__init__(scenario, scenario.ids, None)
        self._pfc = scenario
        self._back = np.argsort(scenario.order)  # ring order -> index order

    def _evaluate(self, poses: FloatArray, t: float) -> tuple[FloatArray, FloatArray, FloatArray]:
        s = self._pfc
        centre = s.centre(t)
        ring = poses[:, s.order]
        r, theta = polar(ring[:2].T, centre)
        dalpha, _, _ = alpha_errors(theta, np.zeros_like(theta), s.gaps)
        e = pfc_error(r, s.radii, dalpha)
        goal = theta - dalpha
        targets = centre[:, None] + s.radii * np.vstack((np.cos(goal), np.sin(goal)))
        return e[self._back], 0.5 * e[self._back] ** 2, targets[:, self._back]


def meter_for(scenario: RunSpec) -> TickMeter:
    """The meter that measures ``scenario``'s formation law."""
    if isinstance(scenario, PfcScenario):
        return RingMeter(scenario)
    if isinstance(scenario, Scenario):
        return FormationMeter(scenario)
    raise TypeError(f"no meter for {type(scenario).__name__}")
