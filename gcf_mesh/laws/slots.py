"""How every law of the formation task is measured: each follower's ``e_f`` (Eq. 32)
against its *true* slot, live (:class:`SlotMeter`, the supervisor and ``analyze``) and over a
whole in-process run (:func:`measure_slots`, ``sim``), with each law's own Lyapunov
candidate ``V`` (a :data:`Value`). The same functions live and in process, so their figures
agree.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from gcf_mesh.core.formations import slots_to_world
from gcf_mesh.core.metrics import formation_error, reform_time, slot_errors, true_reference
from gcf_mesh.laws.formation import leader_of
from gcf_mesh.measurement import TickMeter
from gcf_mesh.scenario import RunSpec, Scenario, switch_moves
from gcf_mesh.summary import sample_time

__all__ = [
    "SlotMeter",
    "Value",
    "followers_of",
    "leader_indices",
    "measure_phases",
    "measure_slots",
    "schedule_switches",
    "switch_extras",
    "switch_report",
]

FloatArray = NDArray[np.float64]

Value = Callable[[FloatArray, FloatArray, FloatArray, FloatArray, NDArray[np.intp]], FloatArray]
"""``value(errors (3, K), t (K,), followers (3, K), leaders (3, K), which (K,)) -> V (K,)``:
a law's Lyapunov candidate for ``K`` follower samples, given their slot errors (Eq. 24
against the true slot), the sample times [s], the followers' poses, the poses of their own
leaders (:func:`leader_indices`) and which follower (``0..M-1``) each sample is."""


def followers_of(scenario: Scenario) -> NDArray[np.intp]:
    """Indices of every robot but the path leader, in index order."""
    lead = scenario.index(scenario.path_leader)
    return np.array([i for i in range(len(scenario.robots)) if i != lead], dtype=np.intp)


def leader_indices(scenario: Scenario, followers: NDArray[np.intp]) -> NDArray[np.intp]:
    """The index of each follower's own leader (:func:`~gcf_mesh.laws.formation.leader_of`)."""
    ids = scenario.ids
    out = [scenario.index(leader_of(scenario, ids[int(i)])) for i in followers]
    return np.array(out, dtype=np.intp)


class SlotMeter(TickMeter):
    """Every follower's ``e_f`` (Eq. 32) against its *true* slot, the virtual leader built
    from the path leader's own pose and command (:func:`gcf_mesh.core.metrics.slot_errors`):
    the yardstick of every law of the formation task; ``V`` is the law's, ``value_for``
    builds it for a membership (``SlotMeter(spec, history, value_for=...)``, or a
    :func:`functools.partial` of it as a law's ``meter``)."""

    def __init__(
        self, scenario: RunSpec, history: bool = True, *, value_for: Callable[[Scenario], Value]
    ) -> None:
        self._value_for = value_for
        super().__init__(scenario, history)

    def _configure(self, scenario: RunSpec) -> tuple[tuple[int, ...], int | None]:
        if not isinstance(scenario, Scenario):
            raise TypeError("a formation law's meter measures formation scenarios")
        self._formation = scenario
        self._value = self._value_for(scenario)
        self._lead = scenario.index(scenario.path_leader)
        self._fol = followers_of(scenario)
        self._leaders = leader_indices(scenario, self._fol)
        self._which = np.arange(self._fol.size, dtype=np.intp)
        self._all_slots = scenario.slot_array()
        self._slots = self._all_slots[self._fol]
        return tuple(scenario.ids[int(i)] for i in self._fol), scenario.path_leader

    def _leader_of(self, scenario: RunSpec) -> int | None:
        return scenario.path_leader if isinstance(scenario, Scenario) else None

    def _evaluate(self, poses: FloatArray, t: float) -> tuple[FloatArray, FloatArray, FloatArray]:
        s, m = self._formation, len(self.followers)
        lead = poses[:, self._lead]
        followers = poses[:, self._fol]
        err = slot_errors(
            np.tile(lead[:, None], (1, m)),
            np.tile(np.array(self._cmd)[:, None], (1, m)),
            followers,
            self._slots,
            s.d,
        )
        value = self._value(err, np.full(m, t), followers, poses[:, self._leaders], self._which)
        targets = slots_to_world(lead, self._all_slots).T
        return formation_error(err), value, targets


MEASURE_CHUNK = 20_000
"""Follower-ticks measured at once: the error functions make a dozen temporaries per
sample, so whole runs at once would triple sim's memory (scenarios allow
:data:`~gcf_mesh.limits.MAX_ROBOT_TICKS` robot-ticks)."""


def measure_slots(
    scenario: Scenario, times: FloatArray, poses: FloatArray, inputs: FloatArray, value: Value
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """``e_f`` ``(T, M)``, ``V`` ``(T, M)`` and true slot points ``(T, M, 2)`` of a run
    given its ``poses`` ``(T, 3, N)`` and ``inputs`` ``(T, 2, N)``, in chunks of ticks."""
    lead = scenario.index(scenario.path_leader)
    fol = followers_of(scenario)
    leaders = leader_indices(scenario, fol)
    t_count, m = times.size, fol.size
    e_f = np.empty((t_count, m))
    v = np.empty((t_count, m))
    points = np.empty((t_count, m, 2))
    slots_m = scenario.slot_array()[fol]
    step = max(1, MEASURE_CHUNK // max(m, 1))
    for a in range(0, t_count, step):
        b = min(t_count, a + step)
        count = b - a
        chunk, chunk_in = poses[a:b], inputs[a:b]
        slots = np.tile(slots_m, (count, 1))
        leader_poses = np.repeat(chunk[:, :, lead].T, m, axis=1)
        leader_inputs = np.repeat(chunk_in[:, :, lead].T, m, axis=1)
        followers = chunk[:, :, fol].transpose(1, 0, 2).reshape(3, count * m)
        own_leaders = chunk[:, :, leaders].transpose(1, 0, 2).reshape(3, count * m)
        errors = slot_errors(leader_poses, leader_inputs, followers, slots, scenario.d)
        which = np.tile(np.arange(m, dtype=np.intp), count)
        v[a:b] = value(errors, np.repeat(times[a:b], m), followers, own_leaders, which).reshape(
            count, m
        )
        e_f[a:b] = formation_error(errors).reshape(count, m)
        points[a:b] = true_reference(leader_poses, leader_inputs, slots, scenario.d).points.reshape(
            count, m, 2
        )
    return e_f, v, points


Measure = Callable[[Scenario, FloatArray, FloatArray, FloatArray], tuple[FloatArray, ...]]
"""``measure(scenario, times, poses, inputs) -> (e_f, V, points)`` of the ticks given."""


def measure_phases(
    phases: Sequence[tuple[int, Scenario]],
    times: FloatArray,
    poses: FloatArray,
    inputs: FloatArray,
    measure: Measure,
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """``measure`` each stretch of ticks with the formation in force over it (``phases``:
    :func:`~gcf_mesh.scenario.formations_in_force`), joined: a run without a schedule is
    one stretch, measured as before."""
    parts: list[tuple[FloatArray, ...]] = []
    for n, (a, spec) in enumerate(phases):
        b = phases[n + 1][0] if n + 1 < len(phases) else times.size
        parts.append(measure(spec, times[a:b], poses[a:b], inputs[a:b]))
    if len(parts) == 1:
        e_f, v, points = parts[0]
        return e_f, v, points
    e_f, v, points = (np.concatenate([p[i] for p in parts]) for i in range(3))
    return e_f, v, points


def schedule_switches(s: Scenario) -> list[dict[str, Any]]:
    """The switches of ``s``'s schedule as :func:`switch_report` takes them."""
    return [
        {
            "tick": sw.tick,
            "group": sw.group,
            "formation": dict(sw.formation),
            "robots": list(moved),
            "source": "schedule",
        }
        for sw, moved in switch_moves(s)
    ]


def switch_report(
    switches: Sequence[Mapping[str, Any]],
    ticks: Sequence[int],
    e_f: FloatArray,
    columns: Sequence[int],
    tolerance: float,
    dt: float,
) -> list[dict[str, Any]]:
    """Per switch (``tick``, ``group``, ``formation``, ``robots`` it moved, ``source``), its
    re-forming: the time [s] from its tick until the robots it moved are all inside the
    tolerance for good (:func:`~gcf_mesh.core.metrics.reform_time`, the measurement of
    convergence), within the samples before the next switch's tick; None (``reformed``
    false) if they are not by then. ``ticks`` ``(T,)`` are the measured samples' ticks,
    ``e_f`` ``(T, R)`` their errors by robot ``columns``."""
    sample_ticks = np.asarray(ticks, dtype=np.int64)
    starts = sorted({int(sw["tick"]) for sw in switches})
    out = []
    for sw in switches:
        tick = int(sw["tick"])
        later = [k for k in starts if k > tick]
        a = int(np.searchsorted(sample_ticks, tick))
        b = int(np.searchsorted(sample_ticks, later[0])) if later else None
        cols = [columns.index(r) for r in sw["robots"] if r in columns]
        took = reform_time(sample_ticks * dt, e_f[:, cols], tolerance, a, b, tick * dt)
        out.append(
            {
                **sw,
                "t": sample_time(tick * dt),
                "reformed": took is not None,
                "reform_time": sample_time(took),
            }
        )
    return out


def switch_extras(
    s: Scenario, times: FloatArray, e_f: FloatArray, measured: Sequence[int]
) -> dict[str, Any]:
    """``{"switches": switch_report(...)}`` of an in-process run of ``s`` (nothing when it
    has no schedule, so a summary without one is as it was)."""
    if not s.schedule:
        return {}
    ticks = np.rint(times / s.dt).astype(np.int64)
    return {
        "switches": switch_report(
            schedule_switches(s), ticks.tolist(), e_f, list(measured), s.tolerance, s.dt
        )
    }
