"""The per-robot result table that ``sim``, ``up`` and ``analyze`` print: one printer for
every law's summary (:class:`~gcf_mesh.laws.base.Run` and the live meter give the same
keys, :func:`gcf_mesh.measurement.robot_summary`)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

__all__ = ["converged_line", "failover_lines", "fmt_time", "robot_table", "switch_table"]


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
