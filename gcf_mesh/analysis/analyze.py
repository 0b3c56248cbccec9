"""``gcf-mesh analyze``: a recorded run's report, recomputed from what was recorded.

The scenario comes from the file's attachment; ``e_f``, ``V`` and the convergence times are
recomputed from the recorded plant poses and the path leader's commands with the
supervisor's own meter (the law's, :attr:`gcf_mesh.laws.base.Law.meter`), over the ticks the
supervisor measured (all complete ticks of a torn file), so they equal the live figures.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from gcf_mesh.analysis.failover import Failovers
from gcf_mesh.analysis.pace import deadlines_met, overload_reasons
from gcf_mesh.laws import formation, law_of, parse_recorded
from gcf_mesh.measurement import TickMeter, TickRow
from gcf_mesh.membership import decode_members
from gcf_mesh.recording.reader import Recording, read_recording
from gcf_mesh.scenario import PLANT, RunSpec, moved_by

__all__ = ["Analysis", "analyze_file"]


class Analysis:
    """The recomputed measurement of one recording, and its report."""

    def __init__(
        self,
        rec: Recording,
        scenario: RunSpec,
        meter: TickMeter,
        switches: list[dict[str, Any]] | None = None,
        failovers: Failovers | None = None,
    ) -> None:
        self.rec, self.s, self.meter = rec, scenario, meter
        self.switches = switches or []  # the recorded formation switches, robots moved
        self.failovers = failovers or Failovers(scenario.dt, scenario.clock.time_scale)

    def switch_report(self) -> list[dict[str, Any]]:
        """Per recorded formation switch, the re-forming time
        (:func:`gcf_mesh.laws.slots.switch_report`, the measurement ``sim`` reports)."""
        if not self.switches:
            return []
        from gcf_mesh.laws.slots import switch_report

        m = self.meter
        return switch_report(
            self.switches, list(m.ticks), m.error_matrix(), m.robots, self.s.tolerance, self.s.dt
        )

    @property
    def live_summary(self) -> dict[str, Any] | None:
        msgs = self.rec.messages.get("/gcf/summary", [])
        return dict(msgs[-1]["summary"]) if msgs else None

    def report(self) -> dict[str, Any]:
        m = self.meter
        _, overall = m.convergence()
        live = self.live_summary
        robots = m.robot_report()
        return {
            "file": str(self.rec.path),
            "torn": self.rec.torn,
            "scenario": self.s.name,
            "metadata": self.rec.metadata.get("gcf_mesh", {}),
            "ticks": len(m.times),
            "t_end": m.last_t,
            "tolerance": self.s.tolerance,
            "converged": overall is not None,
            "convergence_time": overall,
            "live_convergence_time": None if live is None else live.get("convergence_time"),
            "matches_live": None if live is None else live.get("convergence_time") == overall,
            "lyapunov_nonincreasing": all(r["lyapunov_increases"] == 0 for r in robots.values()),
            "robots": robots,
            "links": self._links(),
            "nodes": self._nodes(),
            "failovers": self.failovers.report(self._start_wall(live)),
            "message_counts": self.rec.counts,
            **self._pace(live),
            **({"switches": self.switch_report()} if self.switches else {}),
            # What the recorded scenario breaks of this version's checks (parse_recorded).
            **({"warnings": list(self.s.warnings)} if self.s.warnings else {}),
        }

    def _start_wall(self, live: dict[str, Any] | None) -> float | None:
        """The run's time zero (wall): the summary's, else the ``started`` event's."""
        if live is not None and live.get("start_wall") is not None:
            return float(live["start_wall"])
        for ev in self.rec.messages.get("/events", []):
            if ev.get("event") == "started" and "start_wall" in (ev.get("detail") or {}):
                return float(ev["detail"]["start_wall"])
        return None

    def _pace(self, live: dict[str, Any] | None) -> dict[str, Any]:
        """Whether the run kept real time (:mod:`gcf_mesh.analysis.pace`): the deadlines from
        the recorded node counters, the factor and the lag as the supervisor measured them
        live (they are wall-clock figures no recording can recompute); None where the file
        has no summary (torn) or predates these fields."""
        live = live or {}
        realtime = self.s.clock.mode == "realtime"
        factor = live.get("realtime_factor")
        deadlines = deadlines_met(self._nodes())
        dropped = int((live.get("recorder") or {}).get("dropped", 0))
        reasons = overload_reasons(
            realtime, factor, deadlines, int(live.get("overflow", 0)), dropped
        )
        return {
            "mode": self.s.clock.mode,
            "realtime_factor": factor,
            "deadlines_met": deadlines,
            "lag_p99_ticks": live.get("lag_p99_ticks"),
            "overloaded": bool(reasons) if factor is not None or deadlines is not None else None,
            "overload_reasons": reasons,
        }

    def _links(self) -> dict[str, dict[str, Any]]:
        last: dict[str, dict[str, Any]] = {}
        for msg in self.rec.messages.get("/links", []):
            last[msg["link"]] = msg
        out = {}
        for name, msg in sorted(last.items()):
            src, dst = name.split("->")
            cfg = self.s.network.link(_end(src), _end(dst))
            out[name] = {
                "configured_latency": cfg.latency,
                "configured_jitter": cfg.jitter,
                "configured_loss": cfg.expected_loss,
                "measured_latency": msg["mean_delay"],
                "measured_loss": msg["loss_rate"],
                "sent": msg["sent"],
                "dropped": msg["dropped"],
                # The receiver's queue (a receive capacity); absent from older recordings.
                "queued": msg.get("queued", 0),
                "queue_dropped": msg.get("queue_dropped", 0),
            }
        return out

    def _nodes(self) -> dict[str, dict[str, int]]:
        last: dict[str, dict[str, int]] = {}
        for msg in self.rec.messages.get("/nodes", []):
            last[msg["node"]] = {
                "ticks": msg["ticks"],
                "missed": msg["missed"],
                "skipped": msg["skipped"],
                "malformed": msg["malformed"],
                # Absent in recordings made before these counters were recorded.
                **{k: msg[k] for k in ("out_of_window", "overflow") if k in msg},
            }
        return dict(sorted(last.items()))


def _changes(rec: Recording) -> list[dict[str, Any]]:
    return list(rec.messages.get("/membership", []))


def _end(name: str) -> int | str:
    return PLANT if name == PLANT else int(name.split("/")[1])


def analyze_file(
    path: str | Path,
    progress: Callable[[int], None] | None = None,
    on_row: Callable[[TickRow], None] | None = None,
) -> Analysis:
    """Read and recompute one recording. Raises ``ValueError`` if it holds no scenario.
    ``progress`` is told the file position as reading goes (:func:`read_recording`);
    ``on_row`` gets every measured tick, in order (what ``analyze --rosbag2`` writes)."""
    rec = read_recording(
        path,
        topics={
            "/robot_*/pose",
            "/robot_*/cmd",
            "/links",
            "/nodes",
            "/events",
            "/membership",
            "/formation",
            "/gcf/summary",
        },
        progress=progress,
    )
    texts = [
        (name, data) for name, data in rec.attachments.items() if name.endswith((".yaml", ".yml"))
    ]
    if not texts:
        raise ValueError(f"{path}: no scenario attachment: not a gcf-mesh recording")
    name, data = texts[0]
    # A run recorded before validation checked slots against limits still analyzes.
    scenario = parse_recorded(data.decode(), f"{path}:{name}")
    meter = law_of(scenario).meter(scenario, True)
    planned = formation(scenario)
    switches: list[dict[str, Any]] = []
    if planned is not None:
        # Robots that joined or left, formations that switched: the membership from each
        # change's tick on, as live (in the order the supervisor made them).
        changes = sorted(
            [(m, False) for m in rec.messages.get("/membership", [])]
            + [(m, True) for m in rec.messages.get("/formation", [])],
            key=lambda c: (int(c[0]["tick"]), int(c[0]["version"])),
        )
        before = planned
        for msg, is_switch in changes:
            after = decode_members(planned, msg["members"])
            meter.change(int(msg["tick"]), after)
            if is_switch:
                switches.append(
                    {
                        "tick": int(msg["tick"]),
                        "group": msg["group"],
                        "formation": msg["formation"],
                        "robots": list(moved_by(before, after)),
                        "source": msg["source"],
                    }
                )
            before = after
    live = rec.messages.get("/gcf/summary", [])
    limit = int(live[-1]["summary"]["last_tick"]) + 1 if live else math.inf
    # The recording holds messages that came too late for the live meter: its summary
    # lists the ticks it skipped and those it measured without their leader command, and
    # the replay does the same, so that its figures are the live ones exactly.
    replay = live[-1]["summary"].get("replay", {}) if live else {}
    meter.skip(replay.get("skipped", ()))
    cmdless = set(replay.get("without_leader_command", ()))
    for topic, msgs in rec.messages.items():
        if topic.endswith("/pose") and topic.startswith("/robot_"):
            for msg in msgs:
                if msg["tick"] < limit:
                    meter.add_pose(msg["tick"], msg["robot_id"], (msg["x"], msg["y"], msg["theta"]))
    # Each tick's leader's commands (a path-leader failover changes the leader).
    leads = {meter.leader_at(int(m["tick"])) for m in _changes(rec)} | {meter.leader}
    for lead in sorted(i for i in leads if i is not None):
        for msg in rec.messages.get(f"/robot_{lead}/cmd", []):
            if meter.leader_at(msg["tick"]) == lead and msg["tick"] not in cmdless:
                meter.add_leader_cmd(msg["tick"], msg["v"], msg["omega"])
    # Tick by tick, as live: the failovers' convergence is the meter's at each tick.
    failovers = Failovers(scenario.dt, scenario.clock.time_scale)
    failovers.replay(rec.messages.get("/events", []))
    for alive in (True, False):  # the ready ticks, then (a stream's end) every complete one
        while (row := meter.pop_next(leader_alive=alive)) is not None:
            failovers.measured(row.tick, meter.convergence()[1])
            if on_row is not None:
                on_row(row)
    return Analysis(rec, scenario, meter, switches, failovers)


def pose_history(analysis: Analysis) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``times (T,)``, ``poses (T, 3, N)``, ``e_f (T, M)``, ``V (T, M)`` for plotting, from the
    recorded poses (re-read in tick order)."""
    rec = analysis.rec
    ticks: dict[int, dict[int, tuple[float, float, float]]] = {}
    for topic, msgs in rec.messages.items():
        if topic.endswith("/pose") and topic.startswith("/robot_"):
            for msg in msgs:
                ticks.setdefault(msg["tick"], {})[msg["robot_id"]] = (
                    msg["x"],
                    msg["y"],
                    msg["theta"],
                )
    measured = analysis.meter.ticks
    ids = robot_ids(analysis)
    missing = (math.nan, math.nan, math.nan)  # a robot that had not joined yet, or had left
    poses = np.array([[ticks[k].get(i, missing) for i in ids] for k in measured])
    return (
        np.array(analysis.meter.times),
        poses.reshape(len(measured), len(ids), 3).transpose(0, 2, 1),
        analysis.meter.error_matrix(),
        analysis.meter.value_matrix(),
    )


def robot_ids(analysis: Analysis) -> list[int]:
    """Every robot that was ever a member: the path leader, then in order of first
    measurement."""
    m = analysis.meter
    lead = [i for i in m.leaders if i not in m.robots]
    return lead + list(m.robots)
