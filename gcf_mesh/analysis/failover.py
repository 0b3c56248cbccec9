"""Path-leader failovers of a run, measured: from the loss of the path leader being seen to
its successor leading, and to the formation converged again. The supervisor feeds it live
and ``gcf-mesh analyze`` replays it from the recorded events (``leader_lost``,
``leader_elected``) and the recomputed ticks, so both report the same figures.

Per failover (``failovers`` in the summary and the report):

* ``lost``, ``elected`` (None: nobody was left to elect), ``why`` (the rule's words);
* ``loss_tick``: the run's tick when the loss was seen (its liveliness token went);
  ``loss_wall``: that wall time [s]; ``elected_tick``: the tick the successor leads from
  (the roster's effective tick, the same for every node); ``path_index``: the path state
  it took over;
* ``loss_to_leader_wall_s`` / ``loss_to_leader_run_s``: from the loss seen to the elected
  tick, in wall seconds and in run (simulation) seconds;
* ``converged_t``: the formation's convergence time [s, run] at the first measured tick
  from the elected tick on at which it counts as converged (every follower inside the
  tolerance since, the meter's definition); ``loss_to_converged_wall_s`` /
  ``loss_to_converged_run_s``: from the loss seen to then (None: not converged again);
  ``interrupted``: the next loss came first (its figures then cover both).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

__all__ = ["Failover", "Failovers"]


@dataclass
class Failover:
    """One loss of the path leader (see the module docstring for the fields)."""

    lost: int
    loss_tick: int
    loss_wall: float
    elected: int | None = None
    why: str = ""
    elected_tick: int | None = None
    path_index: int = 0
    converged_t: float | None = None


class Failovers:
    """The failovers of one run: ``lost``, then ``elected`` (or ``none``), then every
    measured tick's convergence (:meth:`measured`); :meth:`report` gives the figures."""

    def __init__(self, dt: float, time_scale: float) -> None:
        self.dt, self.time_scale = dt, time_scale
        self.items: list[Failover] = []

    def lost(self, robot: int, loss_tick: int, loss_wall: float) -> None:
        self.items.append(Failover(robot, loss_tick, loss_wall))

    def elected(self, lost: int, robot: int, tick: int, why: str, path_index: int) -> None:
        for f in reversed(self.items):
            if f.lost == lost and f.elected is None:
                f.elected, f.elected_tick, f.why, f.path_index = robot, tick, why, path_index
                return

    def none(self, lost: int, why: str) -> None:
        for f in reversed(self.items):
            if f.lost == lost and f.elected is None:
                f.why = why
                return

    def measured(self, tick: int, convergence_time: float | None) -> None:
        """Tick ``tick`` was measured; the formation's convergence time then (None: not
        converged)."""
        if convergence_time is None:
            return
        # Only the ticks before the next loss count (by tick, so that live, where the
        # loss may be seen before the meter reached it, and a replay agree).
        nexts: list[Failover | None] = [*self.items[1:], None]
        for f, after in zip(self.items, nexts[: len(self.items)], strict=True):
            if (
                f.converged_t is None
                and f.elected_tick is not None
                and tick >= f.elected_tick
                and (after is None or tick < after.loss_tick)
            ):
                f.converged_t = max(convergence_time, f.loss_tick * self.dt)

    def report(self, start_wall: float | None) -> list[dict[str, Any]]:
        out = []
        for n, f in enumerate(self.items):
            loss_t = f.loss_tick * self.dt
            leader_t = None if f.elected_tick is None else f.elected_tick * self.dt
            out.append(
                {
                    "lost": f.lost,
                    "elected": f.elected,
                    "why": f.why,
                    "loss_tick": f.loss_tick,
                    "loss_wall": f.loss_wall,
                    "elected_tick": f.elected_tick,
                    "path_index": f.path_index,
                    "loss_to_leader_wall_s": self._since(start_wall, leader_t, f.loss_wall),
                    "loss_to_leader_run_s": None if leader_t is None else leader_t - loss_t,
                    "converged_t": f.converged_t,
                    "loss_to_converged_wall_s": self._since(start_wall, f.converged_t, f.loss_wall),
                    "loss_to_converged_run_s": (
                        None if f.converged_t is None else f.converged_t - loss_t
                    ),
                    "interrupted": f.converged_t is None and n + 1 < len(self.items),
                }
            )
        return out

    def _since(self, start_wall: float | None, t: float | None, wall: float) -> float | None:
        """Wall seconds from ``wall`` to run time ``t`` on the run's clock."""
        if t is None or start_wall is None:
            return None
        return start_wall + t / self.time_scale - wall

    def replay(self, events: list[dict[str, Any]]) -> None:
        """Take the failovers from recorded ``/events`` (``leader_lost``,
        ``leader_elected``, ``no_successor``), in order."""
        for ev in events:
            kind, detail = ev.get("event"), ev.get("detail") or {}
            if kind == "leader_lost":
                self.lost(int(ev["robot_id"]), int(detail["loss_tick"]), float(detail["loss_wall"]))
            elif kind == "leader_elected":
                self.elected(
                    int(detail["lost"]),
                    int(ev["robot_id"]),
                    int(detail["tick"]),
                    str(detail.get("why", "")),
                    int(detail.get("path_index", 0)),
                )
            elif kind == "no_successor":
                self.none(int(ev["robot_id"]), str(detail.get("reason", "")))
