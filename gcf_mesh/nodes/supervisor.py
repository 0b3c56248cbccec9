"""The supervisor: starts the run when every robot is live, measures the formation from the
plant's poses, stops the run, and reports.

* Waits until the plant and every robot hold their liveliness tokens, then publishes the
  start command (the leader does not move before).
* Computes ``e_f`` (Eq. 32) against the true slots from every tick's poses and the path
  leader's command (PFC: each robot's radius and angle error), with the same functions as
  ``gcf-mesh sim``, and the convergence time.
* Stops the run at ``time.duration``, or ``convergence.hold`` seconds after convergence.
* Notices a robot whose liveliness token disappears and reports it at once.
* Writes JSON lines to stdout (``status`` twice a second, ``event``, and one ``summary``
  at the end), which ``gcf-mesh up`` reads; the summary also goes to ``--summary FILE``.

Run as ``python -m gcf_mesh.nodes.supervisor --scenario FILE --run NAME --connect EP``.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from gcf_mesh import keys
from gcf_mesh.analysis.meter import meter_for
from gcf_mesh.messages import (
    Control,
    LinkReport,
    PlantPose,
    RobotState,
    VelocityCommand,
    encode,
)
from gcf_mesh.netem import LinkStats
from gcf_mesh.nodes.runtime import Counters, Inbox, StopFlag, die_with_parent, emit
from gcf_mesh.recording.recorder import Recorder
from gcf_mesh.scenario import RunSpec
from gcf_mesh.transport import Transport

__all__ = ["Supervisor", "main"]

STATUS_PERIOD = 0.5  # s wall
START_LEAD = 0.3  # s wall between the start command and the run's time zero (realtime)


class Supervisor:
    """Measures and steers one run over any :class:`~gcf_mesh.transport.Transport`."""

    def __init__(
        self,
        scenario: RunSpec,
        transport: Transport,
        run: str,
        stop: StopFlag,
        out: Callable[[dict[str, Any]], None] = lambda line: emit(json.dumps(line)),
        startup_timeout: float = 60.0,
        recorder: Recorder | None = None,
    ) -> None:
        self.s, self.t, self.run, self.stop, self.out = scenario, transport, run, stop, out
        self.startup_timeout = startup_timeout
        self.counters = Counters()
        self.inbox = Inbox(self.counters)
        self.ids = scenario.ids
        self.meter = meter_for(scenario)
        self.recorder = recorder
        self.converged_at: float | None = None
        self.reports: dict[str, LinkReport] = {}
        self.rates = {"pose": 0, "state": 0, "cmd": 0}
        self.rate_window = dict(self.rates)
        self.stale = {i: 0 for i in self.ids}
        self.alive: set[str] = set()
        self.lost: list[int] = []
        self.events: list[dict[str, Any]] = []
        self.stopping = False  # once the stop is sent, vanishing tokens are expected

        transport.subscribe(keys.plant_all_poses(run), self.inbox.callback(PlantPose))
        transport.subscribe(keys.robot_all_cmds(run), self.inbox.callback(VelocityCommand))
        transport.subscribe(keys.robot_all_states(run), self.inbox.callback(RobotState))
        transport.subscribe(keys.link_stats_all(run), self.inbox.callback(LinkReport))
        transport.watch_liveliness(keys.alive_all(run), self._on_alive)
        self.control = transport.publisher(keys.control(run), command=True)
        transport.declare_token(keys.alive_supervisor(run))

    # --- liveliness -------------------------------------------------------------------------

    def _on_alive(self, key: str, alive: bool) -> None:
        # Runs on a transport thread: record, and let the main loop report.
        self.inbox.push(key, _Liveliness(alive))

    def _handle_alive(self, key: str, alive: bool, wall: float) -> None:
        name = key.split("/alive/", 1)[-1]
        if self.recorder is not None:
            self.recorder.event(
                "alive" if alive else "gone",
                wall,
                self.meter.last_t,
                keys.parse_robot_id(key),
                {"token": name},
            )
        if alive:
            self.alive.add(name)
            return
        self.alive.discard(name)
        if self.stopping:
            return
        rid = keys.parse_robot_id(key)
        if rid is not None and rid not in self.lost:
            self.lost.append(rid)
            self._event("robot_lost", robot=rid, detected_wall=wall)
        elif name == "plant":
            self._event("plant_lost", detected_wall=wall)

    def _event(self, kind: str, robot: int | None = None, **fields: Any) -> None:
        wall = time.time()
        ev = {"type": "event", "event": kind, "wall": wall, "t": self.meter.last_t, **fields}
        if robot is not None:
            ev["robot"] = robot
        self.events.append(ev)
        self.out(ev)
        if self.recorder is not None:
            detail = {k: v for k, v in fields.items() if isinstance(v, (int, float, str, list))}
            self.recorder.event(kind, wall, self.meter.last_t, robot, detail)

    @property
    def expected(self) -> set[str]:
        return {"plant"} | {f"robot/{i}" for i in self.ids}

    # --- measuring --------------------------------------------------------------------------

    def _handle(self, key: str, msg: object, wall: float) -> None:
        rec = self.recorder
        if isinstance(msg, _Liveliness):
            self._handle_alive(key, msg.alive, wall)
        elif isinstance(msg, PlantPose):
            self.rates["pose"] += 1
            self.meter.add_pose(msg.tick, msg.robot_id, msg.pose)
            if rec is not None:
                rec.pose(msg, wall)
        elif isinstance(msg, VelocityCommand):
            self.rates["cmd"] += 1
            if msg.robot_id == self.meter.leader:
                self.meter.add_leader_cmd(msg.tick, msg.v, msg.omega)
            if rec is not None:
                rec.cmd(msg, wall)
        elif isinstance(msg, RobotState):
            self.rates["state"] += 1
            if msg.robot_id in self.stale:
                self.stale[msg.robot_id] = msg.stale_neighbours
            if rec is not None:
                rec.state(msg, wall)
        elif isinstance(msg, LinkReport):
            self.reports[msg.node] = msg
            if rec is not None:
                rec.link_report(msg, wall)

    def _measure_ready_ticks(self) -> str | None:
        """Measure ready ticks one by one; stop at the first after which the run is done
        (so that the end does not depend on how messages were batched) and say why."""
        leader_alive = f"robot/{self.meter.leader}" in self.alive
        while (row := self.meter.pop_next(leader_alive)) is not None:
            if self.recorder is not None:
                self.recorder.tick(row, time.time())
            _, overall = self.meter.convergence()
            if overall != self.converged_at:
                self.converged_at = overall
                kind = "converged" if overall is not None else "formation_lost"
                self._event(kind, convergence_time=overall)
            done = self._done()
            if done:
                return done
        return None

    def convergence(self) -> tuple[dict[int, float | None], float | None]:
        """Per-follower and formation convergence time [s] over the ticks measured so far."""
        return self.meter.convergence()

    # --- the run ----------------------------------------------------------------------------

    def _wait_until_live(self) -> bool:
        began = time.time()
        while not self.stop.is_set():
            for key, msg, wall in self.inbox.drain():
                self._handle(key, msg, wall)
            if self.expected <= self.alive:
                self._event("all_live", seconds=time.time() - began)
                return True
            if time.time() - began > self.startup_timeout:
                missing = sorted(self.expected - self.alive)
                self._event("startup_timeout", missing=missing)
                return False
            self.inbox.wait(0.05)
        return False

    def run_loop(self) -> dict[str, Any]:
        """The whole run; returns the summary (also written to ``out``)."""
        stopped_by = "interrupt"
        if not self._wait_until_live():
            return self._finish("startup_timeout" if not self.stop.is_set() else stopped_by)
        # Declarations propagate asynchronously: give the last subscribers a moment.
        time.sleep(0.3)
        lead = START_LEAD if self.s.clock.mode == "realtime" else 0.0
        start_wall = time.time() + lead
        self.control.put(encode(Control(command="start", stamp=0.0, wall=start_wall)))
        self._event("started", start_wall=start_wall, mode=self.s.clock.mode)
        last_status = 0.0
        while not self.stop.is_set():
            for key, msg, wall in self.inbox.drain():
                self._handle(key, msg, wall)
            done = self._measure_ready_ticks()
            if time.time() - last_status >= STATUS_PERIOD:
                self.out(self._status(time.time() - last_status))
                last_status = time.time()
            if done:
                stopped_by = done
                break
            if "plant" not in self.alive:
                # A Ctrl-C reaches every process at once: the plant may go first.
                stopped_by = "interrupt" if self.stop.wait(0.2) else "plant_lost"
                break
            self.inbox.wait(0.02)
        self.stopping = True
        self.control.put(encode(Control(command="stop", stamp=self._t(), wall=time.time())))
        # Collect the last link reports the nodes send as they stop.
        until = time.time() + 0.5
        while time.time() < until:
            for key, msg, wall in self.inbox.drain():
                self._handle(key, msg, wall)
            self.inbox.wait(0.05)
        return self._finish(stopped_by)

    def _t(self) -> float:
        return self.meter.last_t

    def _done(self) -> str | None:
        if not self.meter.times:
            return None
        if self._t() >= self.s.duration - 1e-9:
            return "duration"
        if self.s.hold is not None:
            _, overall = self.convergence()
            if overall is not None and self._t() - overall >= self.s.hold:
                return "hold"
        return None

    def _status(self, window: float) -> dict[str, Any]:
        per, overall = self.convergence()
        m = self.meter
        last = m.errors[-1] if m.errors else np.full(len(m.robots), np.nan)
        rates = {k: (self.rates[k] - self.rate_window[k]) / max(window, 1e-9) for k in self.rates}
        self.rate_window = dict(self.rates)
        dropped = sum(
            int(st.get("dropped", 0)) for r in self.reports.values() for st in r.links.values()
        )
        return {
            "type": "status",
            "t": self._t(),
            "tick": self.meter.next_tick,
            "convergence_time": overall,
            "robots": {
                str(i): {
                    "e_f": None if np.isnan(e) else float(e),
                    "converged": per[i] is not None,
                    "stale": self.stale.get(i, 0),
                    "alive": f"robot/{i}" in self.alive,
                }
                for i, e in zip(m.robots, last, strict=False)
                if i in m.followers
            },
            "rates": rates,
            "dropped": dropped,
            "malformed": self._malformed(),
        }

    def _malformed(self) -> int:
        return self.counters.malformed + sum(r.malformed for r in self.reports.values())

    def _finish(self, stopped_by: str) -> dict[str, Any]:
        _, overall = self.convergence()
        m = self.meter
        links: dict[str, dict[str, float | int]] = {}
        for report in self.reports.values():
            for name, st in report.links.items():
                links[name] = LinkStats.from_dict(st).as_dict()
        summary = {
            "type": "summary",
            "run": self.run,
            "scenario": self.s.name,
            "mode": self.s.clock.mode,
            "seed": self.s.seed,
            "stopped_by": stopped_by,
            "converged": overall is not None,
            "convergence_time": overall,
            "ticks": len(m.times),
            "last_tick": m.next_tick - 1,
            "skipped_ticks": m.skipped,
            "t_end": self._t(),
            "tolerance": self.s.tolerance,
            "robots": m.robot_report(),
            "links": links,
            "nodes": {
                name: {
                    "ticks": r.ticks,
                    "missed": r.missed,
                    "skipped": r.skipped,
                    "malformed": r.malformed,
                }
                for name, r in sorted(self.reports.items())
            },
            "malformed": self._malformed(),
            "lost": self.lost,
            "events": self.events,
            "pose_digest": m.digest,
            "final_poses": {str(i): list(p) for i, p in m.final.items()},
        }
        if self.recorder is not None:
            summary["recording"] = str(self.recorder.path)
            self.recorder.summary(summary, time.time())
        self.out(summary)
        return summary


class _Liveliness:
    """A liveliness change queued for the main loop."""

    __slots__ = ("alive",)

    def __init__(self, alive: bool) -> None:
        self.alive = alive


def main(argv: Sequence[str] | None = None) -> int:
    """Process entry point: exit 0 converged, 1 not converged, 3 startup failed."""
    from gcf_mesh.nodes.cli_args import node_parser, open_transport, scenario_or_exit

    parser = node_parser("gcf-mesh supervisor", argparse.ArgumentParser)
    parser.add_argument("--summary", type=Path, default=None, help="write the summary here")
    parser.add_argument("--startup-timeout", type=float, default=60.0)
    parser.add_argument("--record", type=Path, default=None, help="MCAP file to record to")
    args = parser.parse_args(argv)
    scenario = scenario_or_exit(args.scenario)
    die_with_parent()
    stop = StopFlag()
    try:
        recorder = Recorder(args.record, scenario, args.run) if args.record else None
    except OSError as exc:
        print(f"gcf-mesh supervisor: error: cannot record to {args.record}: {exc}", file=sys.stderr)
        return 3
    try:
        transport = open_transport(args)
    except SystemExit:
        if recorder is not None:
            recorder.close()
        raise
    try:
        sup = Supervisor(
            scenario,
            transport,
            args.run,
            stop,
            startup_timeout=args.startup_timeout,
            recorder=recorder,
        )
        summary = sup.run_loop()
    finally:
        transport.close()
        if recorder is not None:
            recorder.close()
    if args.summary is not None:
        args.summary.parent.mkdir(parents=True, exist_ok=True)
        args.summary.write_text(json.dumps(summary, indent=2))
    if summary["stopped_by"] == "startup_timeout":
        return 3
    return 0 if summary["converged"] else 1


if __name__ == "__main__":
    sys.exit(main())
