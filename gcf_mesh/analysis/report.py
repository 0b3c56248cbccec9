"""What ``sim``, ``up``, ``analyze`` and ``sweep`` print, as lines (the command line echoes
them). The per-robot result table is one printer for every law's summary
(:class:`~gcf_mesh.laws.base.Run` and the live meter give the same keys,
:func:`gcf_mesh.measurement.robot_summary`)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

__all__ = [
    "analysis_lines",
    "compare_lines",
    "converged_line",
    "failover_lines",
    "fmt_time",
    "robot_table",
    "sim_lines",
    "study_lines",
    "switch_table",
]


def fmt_time(t: object) -> str:
    """A time [s] as ``"7.05 s"``, None as ``"never"``."""
    return "never" if t is None else f"{float(t):.2f} s"  # type: ignore[arg-type]


def _num(value: float | None, spec: str) -> str:
    return "-" if value is None else format(value, spec)


def robot_table(robots: Mapping[str, Mapping[str, Any]]) -> list[str]:
    """Lines of a table: robot, convergence time, final error, peak ``|error|`` [m] and how
    often ``V`` grew. (The error of a formation law is the signed ``e_f`` of Eq. 32, PFC's
    is a distance.)"""
    lines = [
        f"{'robot':>6} {'converged at':>13} {'final error [m]':>16} {'peak |error| [m]':>17} "
        f"{'V increases':>12}"
    ]
    for rid, r in robots.items():
        lines.append(
            f"{rid:>6} {fmt_time(r['convergence_time']):>13} {_num(r['error'], '.4f'):>16} "
            f"{_num(r['peak_error'], '.3f'):>17} {r['lyapunov_increases']:>12}"
        )
    return lines


def converged_line(t: float | None) -> str:
    """The last word on a run's formation."""
    if t is None:
        return "formation did NOT converge within the run"
    return f"formation converged at {fmt_time(t)}"


def _formation_text(f: Mapping[str, Any]) -> str:
    if "shape" in f:
        return f"{f['shape']} {float(f.get('spacing', 0)):g} m"
    return "parts" if "parts" in f else "slots"


def switch_table(switches: Sequence[Mapping[str, Any]]) -> list[str]:
    """Lines of a table of formation switches (a summary's or report's ``switches``): when,
    which group, to what, and how long until the robots it moved were in formation again
    (``never`` when not before the next switch or the run's end)."""
    if not switches:
        return []
    lines = [f"{'switch at':>10} {'group':>10} {'to':>16} {'source':>9} {'re-formed in':>13}"]
    for sw in switches:
        lines.append(
            f"{fmt_time(sw['t']):>10} {sw['group']:>10} {_formation_text(sw['formation']):>16} "
            f"{sw['source']:>9} {fmt_time(sw['reform_time']):>13}"
        )
    return lines


def failover_lines(failovers: list[Mapping[str, Any]]) -> list[str]:
    """One line per path-leader failover (:mod:`gcf_mesh.analysis.failover`)."""
    lines = []
    for f in failovers:
        if f["elected"] is None:
            lines.append(f"path leader {f['lost']} lost at tick {f['loss_tick']}: {f['why']}")
            continue
        conv = f["loss_to_converged_wall_s"]
        lines.append(
            f"path leader {f['lost']} lost at tick {f['loss_tick']}: robot {f['elected']} "
            f"leads from tick {f['elected_tick']} ({_num(f['loss_to_leader_wall_s'], '.2f')} s "
            f"wall after the loss), formation converged again "
            + ("never" if conv is None else f"{conv:.2f} s wall after it")
            + f" ({f['why']})"
        )
    return lines


def analysis_lines(r: dict[str, Any]) -> list[str]:
    """What ``analyze`` prints of one report
    (:meth:`~gcf_mesh.analysis.analyze.Analysis.report`), line by line."""
    from gcf_mesh.analysis.pace import pace_line

    lines: list[str] = []
    torn = " (torn file: read up to the tear)" if r["torn"] else ""
    lines.append(
        f"{r['file']}{torn}: scenario {r['scenario']}, {r['ticks']} ticks, "
        f"t_end {r['t_end']:.2f} s, tolerance {r['tolerance']} m"
    )
    for line in robot_table(r["robots"]):
        lines.append(line)
    for line in switch_table(r.get("switches", [])):
        lines.append(line)
    queue_dropped = sum(x.get("queue_dropped", 0) for x in r["links"].values())
    queued = sum(x.get("queued", 0) for x in r["links"].values())
    if queued or queue_dropped:
        lines.append(f"receivers' queues: {queued} states waited, {queue_dropped} dropped")
    if r["links"]:
        lines.append(
            f"{'link':>22} {'latency cfg/meas [ms]':>22} {'loss cfg/meas':>15} {'sent':>7}"
        )
        for name, x in r["links"].items():
            lines.append(
                f"{name:>22} {1e3 * x['configured_latency']:>10.1f} / "
                f"{1e3 * x['measured_latency']:<9.1f} {x['configured_loss']:>6.3f} / "
                f"{x['measured_loss']:<6.3f} {x['sent']:>7}"
            )
    for name, x in r["nodes"].items():
        lines.append(
            f"node {name}: {x['ticks']} ticks, {x['missed']} deadlines missed, "
            f"{x['malformed']} malformed dropped"
        )
    counts = ", ".join(f"{t} {n}" for t, n in r["message_counts"].items())
    lines.append(f"messages: {counts}")
    lines.append(
        "dV/dt <= 0 held along the run"
        if r["lyapunov_nonincreasing"]
        else "dV/dt <= 0 did NOT hold (see V increases)"
    )
    live = r["live_convergence_time"]
    lines.append(
        f"formation converged at {fmt_time(r['convergence_time'])}"
        + ("" if live is None else f" (live: {fmt_time(live)})")
    )
    for line in failover_lines(r["failovers"]):
        lines.append(line)
    pace = pace_line(r)
    lines.append(pace if pace is not None else "real time: not recorded (no node reports)")
    return lines


def compare_lines(reports: list[dict[str, Any]]) -> list[str]:
    """What ``analyze --compare`` prints: one row a report."""
    lines: list[str] = []
    lines.append(
        f"{'file':>32} {'scenario':>24} {'ticks':>6} {'converged at':>13} "
        f"{'loss meas':>10} {'missed':>7} {'V incr.':>8}"
    )
    for r in reports:
        sent = sum(x["sent"] for x in r["links"].values())
        dropped = sum(x["dropped"] for x in r["links"].values())
        missed = sum(x["missed"] for x in r["nodes"].values())
        v_up = sum(x["lyapunov_increases"] for x in r["robots"].values())
        loss = f"{dropped / sent:.3f}" if sent else "-"
        lines.append(
            f"{Path(r['file']).name[-32:]:>32} {r['scenario'][-24:]:>24} {r['ticks']:>6} "
            f"{fmt_time(r['convergence_time']):>13} {loss:>10} {missed:>7} {v_up:>8}"
        )
    return lines


def study_lines(points: list[dict[str, Any]]) -> list[str]:
    """What ``sweep`` prints of its points (:func:`gcf_mesh.sweep.summarise`): one row a point."""
    lines: list[str] = []

    def s(v: float | None) -> str:
        return "-" if v is None else f"{v:.2f}"

    lines.append(
        f"{'law':>8} {'topology':>12} {'robots':>6} {'lat [s]':>7} {'loss':>5} {'starts':>6} "
        f"{'runtime':>7} {'runs':>5} {'conv.':>6} {'mean [s]':>8} {'median':>7} "
        f"{'95 % CI [s]':>15}"
    )
    for p in points:
        share = "-" if p["share_converged"] is None else f"{100 * p['share_converged']:.0f} %"
        ci = "-" if p["ci95_low_s"] is None else f"{s(p['ci95_low_s'])}-{s(p['ci95_high_s'])}"
        lines.append(
            f"{p['law']:>8} {p['topology']:>12} {p['robots'] or '-':>6} "
            f"{float(p['latency_s']):>7g} {float(p['loss']):>5g} {p['starts']:>6} "
            f"{p['runtime']:>7} {p['runs']:>5} {share:>6} {s(p['mean_s']):>8} "
            f"{s(p['median_s']):>7} {ci:>15}" + (f"  ({p['failed']} failed)" if p["failed"] else "")
        )
    return lines


def sim_lines(summary: dict[str, Any]) -> list[str]:
    """What ``sim`` prints of a simulator's summary (:meth:`~gcf_mesh.laws.base.Run.summary`)."""
    lines: list[str] = []
    topology = f", topology {summary['topology']}" if "topology" in summary else ""
    lines.append(
        f"scenario {summary['scenario']}: law {summary['law']}{topology}, tolerance "
        f"{summary['tolerance']} m, {summary['duration']:.1f} s simulated"
    )
    for line in robot_table(summary["robots"]):
        lines.append(line)
    for line in switch_table(summary.get("switches", [])):
        lines.append(line)
    load = summary.get("receiver_load")
    if load is not None:
        lines.append(
            f"receivers: {load['arrived']} states reached them, {load['queued']} waited in a "
            f"queue ({load['late']} past their tick), {load['dropped']} dropped by a full one"
        )
    lines.append(converged_line(summary["convergence_time"]))
    return lines
