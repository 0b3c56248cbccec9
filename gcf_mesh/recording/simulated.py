"""A simulation recorded as ``gcf-mesh up`` records a run (``gcf-mesh sim --record``).

The in-process simulator's run (:class:`~gcf_mesh.laws.base.Run`) goes through the
supervisor's own :class:`~gcf_mesh.recording.recorder.Recorder` and the law's own meter, tick by
tick: the plant's poses, every robot's commands, the measured ``e_f`` and ``V``, ``/tf``,
``/scene``, the scheduled formation switches, the events and the summary, with the same
schemas, on a simulated log clock (tick ``k`` at ``origin + k * dt``). So Foxglove opens a
simulation as it opens a lockstep run, and ``gcf-mesh analyze`` of the file recomputes the
simulator's convergence time.

What a simulation has not, the file has not: no ``/robot_<id>/state`` (no robot process
published one), no ``/links`` or ``/nodes`` (no emulated link or node counted anything).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from gcf_mesh.laws import formation, law_of
from gcf_mesh.laws.base import Run
from gcf_mesh.measurement import TickMeter
from gcf_mesh.membership import encode_members
from gcf_mesh.messages import PlantPose, VelocityCommand
from gcf_mesh.recording.logclock import LogClock
from gcf_mesh.recording.recorder import Recorder
from gcf_mesh.scenario import RunSpec, switch_formation

__all__ = ["RUN_NAME", "record_simulation"]

RUN_NAME = "sim"
"""The run name a simulation's recording carries (metadata ``run``, the summary's ``run``)."""


def record_simulation(
    run: Run, path: Path, name: str = RUN_NAME, origin: float | None = None
) -> dict[str, Any]:
    """Record ``run`` to ``path`` (an MCAP file, replaced if there); return its summary.

    Parameters
    ----------
    run : Run
        A finished simulation (``law_of(spec).simulate(spec)``).
    path : Path
        Where the recording goes (its folder is made).
    name : str
        The run's name in the recording.
    origin : float, optional
        The log time of tick 0 [s since the Unix epoch], floored to a whole second; default
        now (:class:`~gcf_mesh.recording.logclock.LogClock`).

    Returns
    -------
    dict
        The summary written on ``/gcf/summary``: the simulator's (:meth:`Run.summary`) with
        the meter's figures of the recording (``convergence_time``, ``ticks``,
        ``last_tick``, ``replay``), as ``gcf-mesh up`` writes them.
    """
    spec = run.spec
    clock = LogClock.simulated(spec.dt, origin)
    start = clock.origin_ns / 1e9  # the "wall" every message is handed: unused on this clock
    meter = law_of(spec).meter(spec, False)
    rec = Recorder(path, spec, name, clock=clock)
    try:
        _schedule(rec, meter, spec, start)
        rec.event("started", start, 0.0, detail={"source": "sim"})
        summary = _ticks(rec, meter, run, name, start)
        rec.summary(summary, start + float(run.times[-1]))
    finally:
        rec.close()
    return summary


def _schedule(rec: Recorder, meter: TickMeter, spec: RunSpec, wall: float) -> None:
    """The scheduled formation switches, as a lockstep supervisor records them at the
    start (each at its tick on the log clock), and measured from their ticks on."""
    current = formation(spec)
    if current is None:
        return
    for sw in current.schedule:
        after = switch_formation(current, sw.group, sw.formation, sw.where)
        meter.change(sw.tick, after)
        rec.formation_switch(
            sw.tick, sw.group, "schedule", 0, dict(sw.formation), encode_members(after), wall
        )
        current = after


def _ticks(rec: Recorder, meter: TickMeter, run: Run, name: str, start: float) -> dict[str, Any]:
    """Every tick's poses and commands to the recording and the meter; every measured tick
    to the recording; the events the supervisor would say; the summary."""
    spec = run.spec
    converged_at: float | None = None
    for k, t in enumerate(run.times.tolist()):
        wall = start + t
        leader = meter.leader_at(k)
        for n, rid in enumerate(spec.ids):
            x, y, th = (float(v) for v in run.poses[k, :, n])
            pose = PlantPose(robot_id=rid, seq=k, tick=k, stamp=t, wall=wall, pose=(x, y, th))
            rec.pose(pose, wall)
            meter.add_pose(k, rid, pose.pose)
            v, w = (float(u) for u in run.inputs[k, :, n])
            rec.cmd(
                VelocityCommand(robot_id=rid, seq=k, tick=k, stamp=t, wall=wall, v=v, omega=w),
                wall,
            )
            if rid == leader:
                meter.add_leader_cmd(k, v, w)
        for row in meter.pop_ready():
            rec.tick(row, wall)
            _, overall = meter.convergence()
            if overall != converged_at:  # as the supervisor says it, once per change
                converged_at = overall
                kind = "converged" if overall is not None else "formation_lost"
                rec.event(kind, wall, row.t, detail={"convergence_time": overall})
    for row in meter.flush():  # ticks a missing leader command held back (none, normally)
        rec.tick(row, start + row.t)
    _, overall = meter.convergence()
    return {
        **run.summary(),
        "type": "summary",
        "run": name,
        "source": "sim",
        "converged": overall is not None,
        "convergence_time": overall,
        "ticks": len(meter.times),
        "last_tick": meter.next_tick - 1,
        "skipped_ticks": meter.skipped,
        "replay": meter.replay_notes(),
        "t_end": float(run.times[-1]),
        "robots": meter.robot_report(),
        "members": list(spec.ids),
    }
