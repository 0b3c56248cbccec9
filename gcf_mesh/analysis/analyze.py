"""``gcf-mesh analyze``: a recorded run's report, recomputed from what was recorded.

The scenario comes from the file's attachment; ``e_f``, ``V`` and the convergence times are
recomputed from the recorded plant poses and the path leader's commands with the
supervisor's own meter (:func:`~gcf_mesh.analysis.meter.meter_for`), over the ticks the
supervisor measured (all complete ticks of a torn file), so they equal the live figures.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from gcf_mesh.analysis.meter import TickMeter, meter_for
from gcf_mesh.core.metrics import lyapunov_increases
from gcf_mesh.pfc_scenario import parse_any_scenario
from gcf_mesh.recording.reader import Recording, read_recording
from gcf_mesh.scenario import PLANT, RunSpec

__all__ = ["Analysis", "analyze_file"]


class Analysis:
    """The recomputed measurement of one recording, and its report."""

    def __init__(self, rec: Recording, scenario: RunSpec, meter: TickMeter) -> None:
        self.rec, self.s, self.meter = rec, scenario, meter

    @property
    def live_summary(self) -> dict[str, Any] | None:
        msgs = self.rec.messages.get("/gcf/summary", [])
        return dict(msgs[-1]["summary"]) if msgs else None

    def report(self) -> dict[str, Any]:
        m = self.meter
        per, overall = m.convergence()
        errors = np.array(m.errors) if m.errors else np.zeros((0, len(m.followers)))
        values = np.array(m.values) if m.values else np.zeros((0, len(m.followers)))
        increases = (
            lyapunov_increases(values) if len(values) > 1 else np.zeros(len(m.followers), dtype=int)
        )
        live = self.live_summary
        robots = {
            str(rid): {
                "convergence_time": per[rid],
                "final_abs_e_f": float(abs(errors[-1, k])) if len(errors) else None,
                "peak_abs_e_f": float(np.abs(errors[:, k]).max()) if len(errors) else None,
                "lyapunov_increases": int(increases[k]),
            }
            for k, rid in enumerate(m.followers)
        }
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
            "lyapunov_nonincreasing": bool(np.all(increases == 0)),
            "robots": robots,
            "links": self._links(),
            "nodes": self._nodes(),
            "message_counts": self.rec.counts,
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
            }
        return dict(sorted(last.items()))


def _end(name: str) -> int | str:
    return PLANT if name == PLANT else int(name.split("/")[1])


def analyze_file(path: str | Path) -> Analysis:
    """Read and recompute one recording. Raises ``ValueError`` if it holds no scenario."""
    rec = read_recording(
        path,
        topics={"/robot_*/pose", "/robot_*/cmd", "/links", "/nodes", "/events", "/gcf/summary"},
    )
    texts = [
        (name, data) for name, data in rec.attachments.items() if name.endswith((".yaml", ".yml"))
    ]
    if not texts:
        raise ValueError(f"{path}: no scenario attachment: not a gcf-mesh recording")
    name, data = texts[0]
    scenario = parse_any_scenario(data.decode(), f"{path}:{name}")
    meter = meter_for(scenario)
    live = rec.messages.get("/gcf/summary", [])
    limit = int(live[-1]["summary"]["last_tick"]) + 1 if live else math.inf
    for topic, msgs in rec.messages.items():
        if topic.endswith("/pose") and topic.startswith("/robot_"):
            for msg in msgs:
                if msg["tick"] < limit:
                    meter.add_pose(msg["tick"], msg["robot_id"], (msg["x"], msg["y"], msg["theta"]))
    if meter.leader is not None:
        for msg in rec.messages.get(f"/robot_{meter.leader}/cmd", []):
            meter.add_leader_cmd(msg["tick"], msg["v"], msg["omega"])
    meter.pop_ready(leader_alive=True)
    meter.flush()
    return Analysis(rec, scenario, meter)


def pose_history(analysis: Analysis) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``times (T,)``, ``poses (T, 3, N)``, ``e_f (T, M)``, ``V (T, M)`` for plotting, from the
    recorded poses (re-read in tick order)."""
    rec, s = analysis.rec, analysis.s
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
    poses = np.array([[ticks[k][i] for i in s.ids] for k in measured]).transpose(0, 2, 1)
    return (
        np.array(analysis.meter.times),
        poses,
        np.array(analysis.meter.errors),
        np.array(analysis.meter.values),
    )
